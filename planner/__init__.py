"""Reconfiguration planning: rotation and transition primitives chained by a search."""
