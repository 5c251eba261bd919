"""Calibration files: the calibration.json document, its text, file reading and writing, and
the other formats (Kalibr, ROS, OpenCV)."""
