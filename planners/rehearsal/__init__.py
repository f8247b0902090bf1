"""Rehearsing a session in a physics engine (MuJoCo) before the robots move: the model, the drive, what happened, the recording."""
