"""The closed-form unified models the Spectacular AI calibrator writes: the Extended Unified
Camera Model (``eucm``, Khomutenko, Garcia, Martinet 2016) and the Double Sphere model
(``doublesphere``, Usenko, Demmel, Cremers 2018), in the equations of the Double Sphere paper.

Both project and unproject in closed form: no tables, no Newton steps. Their valid regions are
cones about the optical axis (the paper's ``z > -w d``), so the region is one angle.

The Double Sphere paper's cone ``z > -w2 d1``, ``w2 = (w1 + xi) / sqrt(2 w1 xi + xi^2 + 1)``, is
a little narrower than the lens for ``xi > 0`` but can be wider for ``xi < 0`` (the
calibrator's usual sign, xi about -0.2): at alpha = 0, xi = -0.5 it admits rays to 63.4 deg while
the denominator reaches 0 at 60 deg. The cone used here is the narrower of the paper's and the exact one (where
the second sphere's unified step ``z' > -w1 d2`` ends, or where the first sphere folds back,
``1 + xi z > 0`` for xi > 1), so every ray that projects unprojects to itself.
"""

from __future__ import annotations

import math

import numpy as np

from .base import CameraModel, ValidRegion


def _w1(alpha: float) -> float:
    """The unified model's cone, ``z > -w1 d``: alpha/(1-alpha) up to 0.5, (1-alpha)/alpha above."""
    return alpha / (1.0 - alpha) if alpha <= 0.5 else (1.0 - alpha) / alpha


class _ClosedFormModel(CameraModel):
    """What EUCM and Double Sphere share: the valid cone ``cos(angle) > cos_max`` and its image,
    the disc ``r < r_max`` of the normalised plane ``((u-cx)/fx, (v-cy)/fy)``."""

    def _set_region(self, cos_max: float, limit: str, r2_bound: float = math.inf, edge_at_infinity: bool = False):
        """``edge_at_infinity``: the cone ends where the denominator reaches 0 (an alpha of at
        most 0.5), so its image is the whole plane (rounding would make it a huge radius)."""
        cos_max = min(1.0, max(-1.0, cos_max))
        theta = math.acos(cos_max)
        # the image of the cone's edge; beyond the paper's r^2 bound the inverse is not defined
        infinite = edge_at_infinity or theta >= math.pi
        edge = math.inf if infinite else self._m_radius(math.sin(theta), cos_max)
        r_max = min(edge, math.sqrt(r2_bound))
        self.cos_max = cos_max
        self.r2_max = r_max * r_max
        self.valid_region = ValidRegion(theta, r_max, r_max, limit)

    def _m_radius(self, rho: float, z: float) -> float:
        """Normalised radius of the ray (rho, 0, z); inf where the denominator is not positive."""
        raise NotImplementedError

    def _unproject_block(self, u, v, out):
        mx, my = self._normalise_pixels(u, v)
        r2 = mx * mx
        r2 += my * my
        self._lift(mx, my, r2, out)
        bad = ~(r2 < self.r2_max) | ~np.isfinite(out[:, 2])
        if bad.any():
            out[bad] = np.nan
        return None

    @staticmethod
    def _write_rays(mx, my, mz, out):
        """out = (mx, my, mz) / |(mx, my, mz)|."""
        n = mx * mx
        n += my * my
        n += mz * mz
        np.sqrt(n, out=n)
        np.divide(1.0, n, out=n)
        np.multiply(mx, n, out=out[:, 0])
        np.multiply(my, n, out=out[:, 1])
        np.multiply(mz, n, out=out[:, 2])


class ExtendedUnified(_ClosedFormModel):
    """``eucm``: coefficients [alpha, beta], alpha in [0, 1], beta > 0.

    ``d = sqrt(beta (x^2 + y^2) + z^2)``, ``u = fx x / (alpha d + (1 - alpha) z) + cx`` (v the
    same with fy, cy); valid where ``z > -w d``, ``w = _w1(alpha)``. Unprojection:
    ``mz = (1 - beta alpha^2 r^2) / (alpha sqrt(1 - (2 alpha - 1) beta r^2) + 1 - alpha)``,
    ray ``(mx, my, mz)`` normalised, for ``r^2 < 1 / (beta (2 alpha - 1))`` when alpha > 0.5.
    """

    model = "eucm"

    def __init__(self, width, height, fx, fy, cx, cy, coefficients):
        super().__init__(width, height, fx, fy, cx, cy, coefficients)
        self.alpha, self.beta = self.coefficients
        alpha, beta = self.alpha, self.beta
        self.w = w = _w1(alpha)
        # z = -w d on the ray (rho, 0, z): z^2 (1 - w^2) = w^2 beta rho^2
        den = w * w * beta + 1.0 - w * w
        if not den > 0.0:  # alpha 0.5 (w = 1) and a beta lost beside 1: summed without the 1
            den = w * w * beta + (1.0 - w * w)
        cos_max = -w * math.sqrt(beta) / math.sqrt(den)
        bound = beta * (2.0 * alpha - 1.0)
        r2_bound = 1.0 / bound if alpha > 0.5 and bound > 0.0 else math.inf  # (underflow: beyond float64)
        limit = "the unified model's cone (z > -w d)"
        self._set_region(cos_max, limit, r2_bound, edge_at_infinity=alpha <= 0.5)

    def _m_radius(self, rho, z):
        den = self.alpha * math.sqrt(self.beta * rho * rho + z * z) + (1.0 - self.alpha) * z
        return rho / den if den > 0 else math.inf

    def _project_block(self, X, Y, Z, out):
        alpha = self.alpha
        d = X * X
        d += Y * Y
        d *= self.beta
        d += Z * Z
        np.sqrt(d, out=d)
        bad = ~(Z > -self.w * d)
        d *= alpha
        d += (1.0 - alpha) * Z
        np.divide(1.0, d, out=d)
        x = X * d
        y = np.multiply(Y, d, out=d)
        self._write_pixels(x, y, out)
        if bad.any():
            out[bad] = np.nan

    def _lift(self, mx, my, r2, out):
        alpha, beta = self.alpha, self.beta
        root = r2 * (-(2.0 * alpha - 1.0) * beta)
        root += 1.0
        np.sqrt(root, out=root)
        root *= alpha
        root += 1.0 - alpha
        mz = r2 * (-beta * alpha * alpha)
        mz += 1.0
        mz /= root
        self._write_rays(mx, my, mz, out)


class DoubleSphere(_ClosedFormModel):
    """``doublesphere``: coefficients [xi, alpha], alpha in [0, 1], xi > -1.

    ``d1 = |(x, y, z)|``, ``d2 = |(x, y, xi d1 + z)|``,
    ``u = fx x / (alpha d2 + (1 - alpha) (xi d1 + z)) + cx``; valid where ``z > -w2 d1`` (see the
    module's note on w2). Unprojection:
    ``mz = (1 - alpha^2 r^2) / (alpha sqrt(1 - (2 alpha - 1) r^2) + 1 - alpha)``,
    ray ``(mz xi + sqrt(mz^2 + (1 - xi^2) r^2)) / (mz^2 + r^2) (mx, my, mz) - (0, 0, xi)``, for
    ``r^2 < 1 / (2 alpha - 1)`` when alpha > 0.5.
    """

    model = "doublesphere"

    def __init__(self, width, height, fx, fy, cx, cy, coefficients):
        super().__init__(width, height, fx, fy, cx, cy, coefficients)
        self.xi, self.alpha = self.coefficients
        xi, alpha = self.xi, self.alpha
        w1 = _w1(alpha)
        den = 2.0 * w1 * xi + xi * xi + 1.0
        if not den > 0.0:  # (xi + w1)^2 + 1 - w1^2 cancelled to 0 near xi = -1, alpha 0.5: summed as that
            den = (xi + w1) ** 2 + (1.0 - w1 * w1)
        w2 = (w1 + xi) / math.sqrt(den)
        paper = (-w2, "the double sphere cone (z > -w2 d1)")
        bounds = [paper]
        # exact: the second step's cone z' > -w1 d2 with z' = xi + z on the unit sphere, solved
        # for z (the root with z' < 0), and the first sphere's fold-back 1 + xi z > 0
        disc = 1.0 - xi * xi * (1.0 - w1 * w1)
        if disc >= 0.0:
            bounds.append((-xi * (1.0 - w1 * w1) - w1 * math.sqrt(disc),
                           "the second sphere's cone (xi d1 + z > -w1 d2)"))
        if xi > 1.0:
            bounds.append((-1.0 / xi, "the first sphere's fold-back (1 + xi z > 0)"))
        cos_max, limit = max(bounds)
        r2_bound = 1.0 / (2.0 * alpha - 1.0) if alpha > 0.5 else math.inf
        second_sphere = len(bounds) > 1 and (cos_max, limit) == bounds[1] and cos_max > paper[0]
        self._set_region(cos_max, limit, r2_bound, edge_at_infinity=second_sphere and alpha <= 0.5)

    def _m_radius(self, rho, z):
        zs = self.xi * math.hypot(rho, z) + z
        den = self.alpha * math.hypot(rho, zs) + (1.0 - self.alpha) * zs
        return rho / den if den > 0 else math.inf

    def _project_block(self, X, Y, Z, out):
        xi, alpha = self.xi, self.alpha
        rho2 = X * X
        rho2 += Y * Y
        d1 = rho2 + Z * Z
        np.sqrt(d1, out=d1)
        bad = ~(Z > self.cos_max * d1)
        zs = np.multiply(d1, xi, out=d1)
        zs += Z
        d2 = zs * zs
        d2 += rho2
        np.sqrt(d2, out=d2)
        d2 *= alpha
        zs *= 1.0 - alpha
        d2 += zs
        np.divide(1.0, d2, out=d2)
        x = X * d2
        y = np.multiply(Y, d2, out=d2)
        self._write_pixels(x, y, out)
        if bad.any():
            out[bad] = np.nan

    def _lift(self, mx, my, r2, out):
        xi, alpha = self.xi, self.alpha
        root = r2 * (-(2.0 * alpha - 1.0))
        root += 1.0
        np.sqrt(root, out=root)
        root *= alpha
        root += 1.0 - alpha
        mz = r2 * (-alpha * alpha)
        mz += 1.0
        mz /= root
        m2 = mz * mz
        m2 += r2
        # k = (mz xi + sqrt(mz^2 + (1 - xi^2) r^2)) / (mz^2 + r^2); the ray (k mx, k my, k mz - xi)
        k = r2 * (1.0 - xi * xi)
        k += mz * mz
        np.sqrt(k, out=k)
        k += xi * mz
        k /= m2
        mx, my = mx * k, my * k
        mz *= k
        mz -= xi
        self._write_rays(mx, my, mz, out)
