"""Planning a lab session: the pose list that best determines the calibration, its settings and files."""
