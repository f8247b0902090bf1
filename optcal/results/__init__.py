"""Results of a calibration: estimates with uncertainties, compliance, the calibrated model out, comparison, hold-out, outliers, the noise check."""
