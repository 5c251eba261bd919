"""Camera-IMU calibration core: no bpy here, only numpy (and OpenCV in tests)."""
