"""Clearance between the robots' bodies: capsule hulls and their distances."""
