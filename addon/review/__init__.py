"""Reviewing a calibration: stereo rectification, the stereo check, plots and the report."""
