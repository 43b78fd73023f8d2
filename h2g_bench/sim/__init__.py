"""Simulation: the R1 Lite model, scene composition, kinematics and plan execution."""
