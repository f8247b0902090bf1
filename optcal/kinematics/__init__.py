"""Kinematic models: serial chains from URDF, batched forward kinematics and Jacobians, rigid motions, markers."""
