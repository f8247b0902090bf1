"""The candidate pool: limb configurations near the limits, kept where the measurer follows (the shared workspace)."""
