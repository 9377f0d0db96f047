"""Camera model, camera files and calibration."""
