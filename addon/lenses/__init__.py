"""Lenses: camera models, remap tables, Blender intrinsics, model conversion, field of view."""
