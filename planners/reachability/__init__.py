"""Reachability of the measurer: closed-form IK of spherical-shoulder, spherical-wrist arms, numeric IK, the torch twin."""
