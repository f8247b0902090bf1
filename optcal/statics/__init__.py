"""Statics of the limb: joint torques of a tool wrench, gravity torques, effort limits."""
