"""The hardware bridge: protocol codec, serial links, control loop and simulated devices."""
