"""Rigid transforms, the manual's identities between frames, and the output frame."""
