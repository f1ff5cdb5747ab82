"""Kinematics of MODUR: one module, whole assemblies, and the plan replay simulator."""
