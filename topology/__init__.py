"""Structure of MODUR assemblies: modules, connectors, connections and docks (no geometry)."""
