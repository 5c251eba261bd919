"""What a lens really sees: the outline of a calibrated camera's field of view, from its own
camera model (no bpy).

The outline is the loop of rays through the image border, except where a border pixel has no
ray (outside a fisheye's image circle, past the fold-back of a radial polynomial): there the
ray of the last pixel that has one, on the way from the principal point. Rays are the model's
own ``unproject``, so the outline is right past 180 degrees, where a pinhole frustum (Blender's
camera display) means nothing.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import CalibrationError


def border_loop(width: int, height: int, count: int = 256) -> np.ndarray:
    """About ``count`` pixel centres around the image border, in order (clockwise from the
    top-left corner, OpenCV pixels), the corners included, no point twice."""
    perimeter = 2.0 * ((width - 1) + (height - 1))
    step = max(perimeter / max(count, 4), 1e-9)
    nu = max(1, int(math.ceil((width - 1) / step)))
    nv = max(1, int(math.ceil((height - 1) / step)))
    u = np.linspace(0.0, width - 1.0, nu + 1)[:-1]
    v = np.linspace(0.0, height - 1.0, nv + 1)[:-1]
    right, bottom = width - 1.0, height - 1.0
    return np.concatenate([
        np.column_stack([u, np.zeros(nu)]),                        # top, left to right
        np.column_stack([np.full(nv, right), v]),                  # right, top to bottom
        np.column_stack([right - u, np.full(nu, bottom)]),         # bottom, right to left
        np.column_stack([np.zeros(nv), bottom - v]),               # left, bottom to top
    ])


def pull_into_valid_region(model, pixels: np.ndarray, path: str) -> np.ndarray:
    """``pixels`` with each one that has no ray replaced by the last pixel that has one on the
    line from the principal point (clamped into the image), found by bisection to ~1e-14 of the
    distance."""
    pixels = np.array(pixels, dtype=np.float64)
    centre = np.array([[min(max(model.cx, 0.0), model.width - 1.0), min(max(model.cy, 0.0), model.height - 1.0)]])
    if not model.is_valid_pixel(centre)[0]:
        raise CalibrationError("the principal point has no ray: cannot find the valid image region", path)
    bad = ~model.is_valid_pixel(pixels)
    if bad.any():
        far = pixels[bad]
        lo = np.zeros(len(far))
        hi = np.ones(len(far))
        for _ in range(48):
            mid = 0.5 * (lo + hi)
            ok = model.is_valid_pixel(centre + mid[:, None] * (far - centre))
            lo = np.where(ok, mid, lo)
            hi = np.where(ok, hi, mid)
        pixels[bad] = centre + lo[:, None] * (far - centre)
    return pixels


def outline(model, count: int = 256, path: str = "camera") -> tuple[np.ndarray, np.ndarray]:
    """``(pixels, rays)``: the loop of pixels that bounds what ``model`` sees and their unit
    rays in the OpenCV camera frame (X right, Y down, Z forward)."""
    pixels = pull_into_valid_region(model, border_loop(model.width, model.height, count), path)
    rays = model.unproject(pixels)
    if not np.isfinite(rays).all():
        raise CalibrationError("a pixel of the field-of-view outline has no ray (camera model inconsistent)", path)
    return pixels, rays / np.linalg.norm(rays, axis=1, keepdims=True)


def cone_mesh(rays: np.ndarray, distance: float) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """A cone from the camera centre (vertex 0) to the outline's rays at ``distance``: vertices
    in the OpenCV camera frame, and triangles (0, i, i + 1) around the loop."""
    vertices = np.vstack([np.zeros((1, 3)), rays * float(distance)])
    n = len(rays)
    faces = [(0, 1 + i, 1 + (i + 1) % n) for i in range(n)]
    return vertices, faces


def widest_angle_deg(rays: np.ndarray) -> float:
    """The largest angle of the outline's rays from the optical axis, in degrees."""
    return float(np.degrees(np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2])).max())
