"""Mei's unified omnidirectional model, as ``cv2.omnidir``."""

from __future__ import annotations

import math

import numpy as np

from .base import CameraModel, ValidRegion
from .plane_distortion import _PlaneDistortion


# --------------------------------------------------------------------------------------------
# omnidir (Mei)


class Omnidir(CameraModel):
    """``omnidir``: Mei's unified model as cv2.omnidir; coefficients [k1, k2, s, xi, p1, p2].

    Unit ray (xs, ys, zs) -> m = (xs, ys) / (zs + xi) -> OpenCV radial-tangential (k1, k2, p1, p2)
    -> u = fx xd + s yd + cx, v = fy yd + cy.
    """

    model = "omnidir"

    def __init__(self, width, height, fx, fy, cx, cy, coefficients):
        super().__init__(width, height, fx, fy, cx, cy, coefficients)
        k1, k2, skew, xi, p1, p2 = self.coefficients
        self.skew = skew
        self.xi = xi
        self.dist = _PlaneDistortion(k1, k2, p1, p2, 0.0, rd_span_hint=self._corner_radius())
        d = self.dist
        # the sphere -> plane map is defined while zs + xi > 0 and monotone while 1 + xi zs > 0
        if xi > 1.0:
            m_geom = 1.0 / math.sqrt(xi * xi - 1.0)
        else:
            m_geom = math.inf
        if d.r_max < m_geom:
            m_max, limit = d.r_max, d.limit
        else:
            m_max, limit = m_geom, "the unit sphere model (1 + xi z > 0)" if xi > 1 else "the unit sphere model (z + xi > 0)"
        self.m_max = m_max
        self.m2_max = m_max * m_max
        if math.isfinite(m_max):
            z = self._lift_z(m_max * m_max)
            theta = math.acos(max(-1.0, min(1.0, z)))
        else:
            theta = math.acos(max(-1.0, -xi)) if xi <= 1 else math.pi
        self.cos_theta_max = math.cos(theta)
        rd_max = float(d.radial_f(np.array([m_max]))[0]) if math.isfinite(m_max) else math.inf
        self.valid_region = ValidRegion(theta, m_max, rd_max, limit)

    def _lift_z(self, r2):
        xi = self.xi
        lam = (xi + math.sqrt(max(0.0, 1.0 + (1.0 - xi * xi) * r2))) / (1.0 + r2)
        return lam - xi

    def _project_block(self, X, Y, Z, out):
        n = X * X
        n += Y * Y
        n += Z * Z
        np.sqrt(n, out=n)
        bad = Z <= n * self.cos_theta_max
        n *= self.xi
        n += Z
        np.divide(1.0, n, out=n)
        x = X * n
        y = np.multiply(Y, n, out=n)
        xd, yd, _ = self.dist.apply(x, y)
        self._write_pixels(xd, yd, out)
        if bad.any():
            out[bad] = np.nan

    def _unproject_block(self, u, v, out):
        xd, yd = self._normalise_pixels(u, v)
        x, y, ok, redo = self.dist.invert(xd, yd, self._tol)
        self._lift(x, y, ok, out)
        return redo

    def _unproject_slow(self, u, v):
        xd, yd = self._normalise_pixels(u, v)
        x, y, ok = self.dist.invert_slow(xd, yd, self._tol)
        out = np.empty((u.size, 3))
        self._lift(x, y, ok, out)
        return out

    def _lift(self, x, y, ok, out):
        """Undistorted plane point -> unit ray on the sphere:
        lambda = (xi + sqrt(1 + (1 - xi^2) r2)) / (1 + r2), ray = (lambda x, lambda y, lambda - xi)."""
        r2 = x * x
        r2 += y * y
        ok &= r2 < self.m2_max
        xi = self.xi
        lam = r2 * (1.0 - xi * xi)
        lam += 1.0
        np.sqrt(lam, out=lam)
        lam += xi
        r2 += 1.0
        lam /= r2
        np.multiply(x, lam, out=out[:, 0])
        np.multiply(y, lam, out=out[:, 1])
        lam -= xi
        out[:, 2] = lam
        if not ok.all():
            out[~ok] = np.nan
