"""The pinhole and Brown-Conrady models (OpenCV's ``projectPoints`` equations)."""

from __future__ import annotations

import math

import numpy as np

from .base import CameraModel, ValidRegion
from .plane_distortion import _PlaneDistortion, _homography, _plane_ray, _tilt_matrix


class BrownConrady(CameraModel):
    """``pinhole`` and ``brown-conrady``: OpenCV's ``projectPoints`` model."""

    def __init__(self, width, height, fx, fy, cx, cy, coefficients=(), model="brown-conrady"):
        super().__init__(width, height, fx, fy, cx, cy, coefficients)
        self.model = model
        c = list(self.coefficients)
        if model == "pinhole" and len(c) == 3:
            k = [c[0], c[1], 0.0, 0.0, c[2]]
        else:
            k = c
        k = (k + [0.0] * 14)[:14]
        self.opencv_coefficients = tuple(k)
        tau_x, tau_y = k[12], k[13]
        self.tilt = None
        if tau_x or tau_y:
            self.tilt = _tilt_matrix(tau_x, tau_y)
            self.tilt_inv = np.linalg.inv(self.tilt)
        self.dist = _PlaneDistortion(*k[:12], rd_span_hint=self._corner_radius())
        d = self.dist
        angle = math.atan(d.r_max) if math.isfinite(d.r_max) else math.pi / 2
        self.valid_region = ValidRegion(angle, d.r_max, d.rd_max, d.limit)

    def _untilt(self, xd, yd):
        if getattr(self, "tilt", None) is None:
            return xd, yd, None
        return _homography(self.tilt_inv, xd, yd)

    def _project_block(self, X, Y, Z, out):
        iz = 1.0 / Z
        x = X * iz
        y = np.multiply(Y, iz, out=iz)
        d = self.dist
        if d.identity:
            xd, yd = x, y
            r2 = None
        else:
            xd, yd, r2 = d.apply(x, y)
        if self.tilt is not None:
            xd, yd, _ = _homography(self.tilt, xd, yd)
        self._write_pixels(xd, yd, out)
        bad = Z <= 0.0
        if r2 is not None and math.isfinite(d.r2_max):
            bad |= r2 >= d.r2_max
        if bad.any():
            out[bad] = np.nan

    def _unproject_block(self, u, v, out):
        xd, yd = self._normalise_pixels(u, v)
        w = None
        if self.tilt is not None:
            xd, yd, w = _homography(self.tilt_inv, xd, yd)
        x, y, ok, redo = self.dist.invert(xd, yd, self._tol)
        if w is not None:
            ok &= w > 0
            if redo is not None:
                redo &= w > 0
        _plane_ray(x, y, ok, out)
        return redo

    def _unproject_slow(self, u, v):
        xd, yd = self._normalise_pixels(u, v)
        w = None
        if self.tilt is not None:
            xd, yd, w = _homography(self.tilt_inv, xd, yd)
        x, y, ok = self.dist.invert_slow(xd, yd, self._tol)
        if w is not None:
            ok &= w > 0
        out = np.empty((u.size, 3))
        _plane_ray(x, y, ok, out)
        return out


def pinhole(width, height, fx, fy, cx, cy) -> BrownConrady:
    """An undistorted pinhole model (e.g. the target of an undistortion / rectification)."""
    return BrownConrady(width, height, fx, fy, cx, cy, (), model="pinhole")
