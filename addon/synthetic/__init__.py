"""Synthetic images of a designed rig: distortion previews, occlusion masks, calibration
targets, trajectories and recordings (the maths; blender/ renders)."""
