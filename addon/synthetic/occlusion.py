"""The maths of an occlusion check (no Blender): which pixels are sampled, their rays, and the
mask and fraction from the scene's hits.

The scene's ray casts are in ``blender/occlusion.py``; here the rays of every ``step``-th pixel
of a calibrated camera (OpenCV pixel centres, the exact lens model) and what their hits mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..lenses.camera_models import CameraModel
from ..errors import CalibrationError

DEFAULT_STEP = 4
#: metres: what is nearer than this is the device's own parts
DEFAULT_MAX_DISTANCE = 0.5

#: the mask's values (8-bit grey)
FREE, NO_RAY, OCCLUDED = 0, 128, 255


def check_options(step, max_distance, max_fraction=None) -> tuple[int, float]:
    """``step`` (a whole number >= 1) and ``max_distance`` (metres, > 0, finite), or a
    CalibrationError naming the option."""
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 1:
        raise CalibrationError(f"must be a whole number of pixels, at least 1, not {step!r}", "step")
    try:
        distance = float(max_distance)
    except (TypeError, ValueError):
        distance = math.nan
    if not (math.isfinite(distance) and distance > 0.0):
        raise CalibrationError(f"must be a distance in metres above 0, not {max_distance!r}", "max_distance")
    if max_fraction is not None and not (0.0 <= float(max_fraction) <= 1.0):
        raise CalibrationError(f"must be from 0 to 1, not {max_fraction!r}", "max_fraction")
    return int(step), distance


def sample_pixels(model: CameraModel, step: int) -> np.ndarray:
    """(rows, cols, 2) OpenCV pixel centres of every ``step``-th pixel from (0, 0), row by row:
    ``ceil(height / step)`` rows of ``ceil(width / step)``."""
    u = np.arange(0, model.width, step, dtype=np.float64)
    v = np.arange(0, model.height, step, dtype=np.float64)
    grid = np.empty((v.size, u.size, 2))
    grid[:, :, 0] = u[None, :]
    grid[:, :, 1] = v[:, None]
    return grid


def sample_rays(model: CameraModel, step: int) -> np.ndarray:
    """(rows, cols, 3) unit rays in the OpenCV camera frame of the sampled pixels; NaN where a
    pixel has no ray."""
    grid = sample_pixels(model, step)
    return model.unproject(grid.reshape(-1, 2)).reshape(grid.shape[:2] + (3,))


def rays_to_world(rays: np.ndarray, camera_to_world: np.ndarray) -> np.ndarray:
    """Rays in the OpenCV camera frame -> unit directions in the world (``camera_to_world`` is
    the rigid pose of the OpenCV camera frame; NaN rays stay NaN)."""
    rotation = np.asarray(camera_to_world, dtype=np.float64)[:3, :3]
    directions = rays @ rotation.T
    with np.errstate(invalid="ignore"):
        return directions / np.linalg.norm(directions, axis=-1, keepdims=True)


@dataclass
class Occlusion:
    """What the sampled rays met: ``valid`` (the pixel has a ray) and ``hit`` (within the
    distance), both (rows, cols)."""

    valid: np.ndarray
    hit: np.ndarray
    step: int
    max_distance: float

    @property
    def pixels(self) -> int:
        """The sampled pixels that have a ray (the fraction's denominator)."""
        return int(np.count_nonzero(self.valid))

    @property
    def occluded(self) -> int:
        return int(np.count_nonzero(self.hit & self.valid))

    @property
    def fraction(self) -> float:
        return self.occluded / self.pixels if self.pixels else 0.0

    def mask(self) -> np.ndarray:
        """uint8 (rows, cols): OCCLUDED (white), NO_RAY (grey) or FREE (black)."""
        out = np.full(self.valid.shape, FREE, dtype=np.uint8)
        out[~self.valid] = NO_RAY
        out[self.hit & self.valid] = OCCLUDED
        return out

    def report(self) -> dict:
        return {"occluded_fraction": self.fraction, "pixels": self.pixels, "occluded": self.occluded,
                "step": self.step, "max_distance": self.max_distance}
