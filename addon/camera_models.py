"""Camera models of calibration.json: rays <-> pixels, vectorised, float64, no bpy, no OpenCV.

Conventions (as OpenCV and the calibration manual):

* Rays are in the OpenCV camera frame: X right, Y down, Z forward. ``project`` accepts rays of any
  non-zero length (every model is invariant to positive scaling); ``unproject`` returns unit rays.
* Pixel coordinates put the centre of pixel (0, 0) at (0, 0).
* Where a model is undefined or not invertible (behind a pinhole camera, beyond a fisheye's valid
  angle, where a radial polynomial folds back) the result row is NaN, never a wrong value.

Models, by the calibration.json ``model`` field:

* ``pinhole``: no coefficients, or ``[k1, k2, k3]`` (radial only);
* ``brown-conrady``: 4, 5, 8, 12 or 14 coefficients in OpenCV's order
  ``[k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tauX, tauY]`` and OpenCV's equations
  (rational radial, tangential, thin prism, tilted sensor), as ``cv2.projectPoints``;
* ``kannala-brandt4``: ``[k0, k1, k2, k3]``, OpenCV's fisheye model with ``theta = atan2(r, z)``
  so that lenses wider than 180 degrees work;
* ``kannala-brandt18``: the manual's full Kannala-Brandt model,
  ``[k0..k3, l1..l3, i1..i4, m1..m3, j1..j4]``;
* ``omnidir``: Mei's unified model as ``cv2.omnidir``, ``[k1, k2, s, xi, p1, p2]`` where ``s`` is
  the skew in ``u = fx*x + s*y + cx``.

Unprojection inverts the radially symmetric part with a lookup table of the inverse (nearest node
plus its exact slope), then takes Newton steps with the analytic Jacobian, and polishes only the
few points that have not converged. The invertible region is bounded by the first radius where
the radial function stops increasing (fold-back); outside it the result is NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

from .errors import CalibrationError, join_path
from .transforms import rotate_rows

__all__ = [
    "CameraModel",
    "BrownConrady",
    "KannalaBrandt4",
    "KannalaBrandt18",
    "Omnidir",
    "ValidRegion",
    "MODEL_COEFFICIENT_COUNTS",
    "camera_model_from_json",
    "pinhole",
    "remap_table",
]

#: Accepted ``distortionCoefficients`` lengths per model name.
MODEL_COEFFICIENT_COUNTS = {
    "pinhole": (0, 3),
    "brown-conrady": (4, 5, 8, 12, 14),
    "kannala-brandt4": (4,),
    "kannala-brandt18": (18,),
    "omnidir": (6,),
}

# Points per block: the block's temporaries stay in the CPU cache, which is worth ~2x over
# whole-array numpy expressions on 1M points.
_CHUNK = 1 << 14
# Nodes of the radial inverse lookup tables.
_TABLE_NODES = 4096
# Target reprojection residual of unproject, in pixels.
_TOL_PX = 1e-9
# Extra Newton iterations for the few points the fast path leaves unconverged.
_POLISH_ITERATIONS = 60



def _map_blocks(fn, n: int):
    """[fn(start) for start in range(0, n, _CHUNK)], ignoring floating-point warnings (NaN and
    inf are handled explicitly). Threads were tried: with blocks small enough to stay in cache the
    GIL hand-over costs more than the second core gains."""
    with np.errstate(all="ignore"):
        return [fn(s) for s in range(0, n, _CHUNK)]


@dataclass(frozen=True)
class ValidRegion:
    """Where a model is defined and invertible.

    ``max_ray_angle``: rays up to this angle (radians) from the optical axis project (strictly
    below it). ``max_radius``: the same bound in the model's radial variable (normalised radius
    ``sqrt(x^2+y^2)`` of the undistorted plane for Brown-Conrady and omnidir, the angle theta for
    Kannala-Brandt). ``max_distorted_radius``: its image in distorted normalised coordinates
    ``((u-cx)/fx, (v-cy)/fy)`` (exact for the radially symmetric part). ``limit``: what sets it.
    """

    max_ray_angle: float
    max_radius: float
    max_distorted_radius: float
    limit: str

    def describe(self) -> str:
        deg = math.degrees(self.max_ray_angle)
        return (
            f"rays below {deg:.2f} deg from the optical axis ({min(2 * deg, 360.0):.1f} deg field of "
            f"view), distorted normalised radius below {self.max_distorted_radius:.6g}; "
            f"limited by {self.limit}"
        )


# --------------------------------------------------------------------------------------------
# small helpers


def _rows(a, k: int, what: str):
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != k:
        raise ValueError(f"{what} must have shape (N, {k}), got {arr.shape}")
    lead = arr.shape[:-1]
    return np.ascontiguousarray(arr.reshape(-1, k)), lead


def _horner(t, coeffs, out=None):
    """sum(coeffs[i] * t**i) by Horner's rule; coeffs[0] is added last. ``out`` must not be ``t``."""
    n = len(coeffs)
    if n == 1:
        if out is None:
            out = np.empty_like(t)
        out.fill(coeffs[0])
        return out
    out = np.multiply(t, coeffs[-1], out=out)
    for c in coeffs[-2:0:-1]:
        out += c
        out *= t
    out += coeffs[0]
    return out


def _trim(coeffs):
    """Drop trailing zero coefficients (keeps at least one)."""
    c = list(coeffs)
    while len(c) > 1 and c[-1] == 0.0:
        c.pop()
    return tuple(float(v) for v in c)


def _smallest_positive_root(poly: Polynomial, upper: float = math.inf) -> float:
    """The smallest real root in (0, upper) of a polynomial, or ``upper``."""
    p = poly.trim()
    if p.degree() < 1:
        return upper
    best = upper
    for z in p.roots():
        if abs(z.imag) <= 1e-7 * max(1.0, abs(z)) and 0.0 < z.real < best:
            best = float(z.real)
    return best


class _RadialInverse:
    """Inverse of an increasing radial function ``f`` on ``[0, rho_max)`` with f(0) = 0.

    Nodes are uniform in the distorted radius; a lookup takes the nearest node and steps along the
    exact slope ``1/f'`` there, so the initial guess is off by ``|g''| h^2 / 8`` only.
    """

    def __init__(self, f, df, rho_max: float, rd_span: float, nodes: int = _TABLE_NODES):
        self.f, self.df = f, df
        self.rho_max = rho_max
        self.rd_span = rd_span
        # dense monotone sampling of f, then Newton/bisection polishing of every node
        rho_hi = rho_max if math.isfinite(rho_max) else self._rho_for(rd_span)
        dense = np.linspace(0.0, rho_hi, 16 * nodes + 1)
        fd = np.nan_to_num(f(dense), nan=1e300, posinf=1e300)
        fd = np.maximum.accumulate(fd)
        rd_nodes = np.linspace(0.0, rd_span, nodes + 1)
        rho = np.interp(rd_nodes, fd, dense)
        rho = self.solve(rd_nodes, rho, lo=np.zeros_like(rho), hi=np.full_like(rho, rho_hi))
        if math.isfinite(rho_max) and rd_span >= f(np.array([rho_max]))[0]:
            rho[-1] = rho_max  # the fold-back node itself, where Newton converges only linearly
        slope = 1.0 / np.maximum(df(rho), 1e-12)
        self.h = rd_span / nodes
        self.inv_h = 1.0 / self.h
        self.n = nodes
        self.rho_nodes = rho
        self.slope_nodes = slope

    def _rho_for(self, rd: float) -> float:
        hi = 1.0
        while self.f(np.array([hi]))[0] < rd and hi < 1e6:
            hi *= 2.0
        return hi

    def initial(self, rd):
        """Initial guess of ``f^-1(rd)`` for an array ``rd`` (clamped to the table)."""
        fi = rd * self.inv_h
        np.rint(fi, out=fi)
        # beyond the table, take() clamps to the last node and the guess is poor: such points
        # fail the convergence test and go to the careful path
        idx = fi.astype(np.intp)
        fi *= -self.h
        fi += rd  # rd - node
        rho = self.rho_nodes.take(idx, mode="clip")
        fi *= self.slope_nodes.take(idx, mode="clip")
        rho += fi
        return rho

    def solve(self, rd, rho, lo=None, hi=None, tol=1e-15, iterations=200):
        """Safeguarded Newton (bisection fallback) for ``f(rho) = rd`` on a small set of points."""
        rd = np.asarray(rd, dtype=np.float64)
        rho = np.array(rho, dtype=np.float64)
        lo = np.zeros_like(rho) if lo is None else lo.copy()
        hi = np.full_like(rho, self.rho_max if math.isfinite(self.rho_max) else 1e6) if hi is None else hi.copy()
        rho = np.clip(rho, lo, hi)
        act = np.arange(rho.size)
        for _ in range(iterations):
            r_, lo_, hi_, rd_ = rho[act], lo[act], hi[act], rd[act]
            fr = self.f(r_) - rd_
            below = fr < 0
            lo_ = np.where(below, r_, lo_)
            hi_ = np.where(below, hi_, r_)
            d = self.df(r_)
            with np.errstate(all="ignore"):
                step = fr / d
            new = r_ - step
            bad = ~((new >= lo_) & (new <= hi_)) | ~(d > 0)
            new = np.where(bad, 0.5 * (lo_ + hi_), new)
            done = (~bad & (np.abs(step) <= tol * np.maximum(1.0, np.abs(r_)))) | (fr == 0)
            rho[act], lo[act], hi[act] = new, lo_, hi_
            act = act[~done]
            if act.size == 0:
                break
        return rho


# --------------------------------------------------------------------------------------------
# the model interface


class CameraModel:
    """Base class: intrinsics, the chunked drivers, and the valid region.

    Subclasses implement ``_project_block(X, Y, Z, out)`` and ``_unproject_block(u, v, out)``.
    """

    model: str = ""

    def __init__(self, width, height, fx, fy, cx, cy, coefficients=()):
        self.width = int(width)
        self.height = int(height)
        self.fx = float(fx)
        self.fy = float(fy)
        self.cx = float(cx)
        self.cy = float(cy)
        self.coefficients = tuple(float(c) for c in coefficients)
        self.skew = 0.0
        self.valid_region: ValidRegion = ValidRegion(math.pi / 2, math.inf, math.inf, "field of view")
        # pixel residual -> distorted normalised coordinate residual
        self._tol = _TOL_PX / max(abs(self.fx), abs(self.fy))

    # ---- public API

    @property
    def max_ray_angle(self) -> float:
        """Largest angle (radians) between a projectable ray and the optical axis (half FOV)."""
        return self.valid_region.max_ray_angle

    @property
    def camera_matrix(self) -> np.ndarray:
        """The 3x3 intrinsic matrix K (with the skew for omnidir)."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points) -> np.ndarray:
        """(N, 3) rays in the camera frame -> (N, 2) pixels; NaN rows where undefined."""
        pts, lead = _rows(points, 3, "points")
        n = pts.shape[0]
        out = np.empty((n, 2))

        def block(s):
            blk = pts[s : s + _CHUNK]
            self._project_block(blk[:, 0], blk[:, 1], blk[:, 2], out[s : s + _CHUNK])

        _map_blocks(block, n)
        return out.reshape(lead + (2,))

    def unproject(self, pixels) -> np.ndarray:
        """(N, 2) pixels -> (N, 3) unit rays; NaN rows outside the invertible region."""
        pix, lead = _rows(pixels, 2, "pixels")
        n = pix.shape[0]
        out = np.empty((n, 3))

        def block(s):
            blk = pix[s : s + _CHUNK]
            redo = self._unproject_block(blk[:, 0], blk[:, 1], out[s : s + _CHUNK])
            if redo is None:
                return None
            idx = np.flatnonzero(redo)
            return idx + s if idx.size else None

        slow = [i for i in _map_blocks(block, n) if i is not None]
        # the few points the fast path did not settle (near the edge of the valid region),
        # solved together so that the careful iteration runs once, not per block
        if slow:
            idx = np.concatenate(slow)
            with np.errstate(all="ignore"):
                out[idx] = self._unproject_slow(pix[idx, 0], pix[idx, 1])
        return out.reshape(lead + (3,))

    def is_valid_pixel(self, pixels, within_image: bool = False) -> np.ndarray:
        """True where ``unproject`` gives a ray; with ``within_image`` also inside the image
        (pixel centres from 0 to width-1, so edges from -0.5 to width-0.5)."""
        pix, lead = _rows(pixels, 2, "pixels")
        ok = np.isfinite(self.unproject(pix)[:, 0])
        if within_image:
            u, v = pix[:, 0], pix[:, 1]
            ok &= (u >= -0.5) & (u <= self.width - 0.5) & (v >= -0.5) & (v <= self.height - 0.5)
        return ok.reshape(lead)

    def pixel_grid(self) -> np.ndarray:
        """(height*width, 2) centres of every pixel, row by row (as cv2 maps are laid out)."""
        u = np.arange(self.width, dtype=np.float64)
        v = np.arange(self.height, dtype=np.float64)
        grid = np.empty((self.height, self.width, 2))
        grid[:, :, 0] = u[None, :]
        grid[:, :, 1] = v[:, None]
        return grid.reshape(-1, 2)

    def describe_valid_region(self) -> str:
        return self.valid_region.describe()

    def __repr__(self):
        return (
            f"{type(self).__name__}(model={self.model!r}, {self.width}x{self.height}, fx={self.fx:g}, "
            f"fy={self.fy:g}, cx={self.cx:g}, cy={self.cy:g}, coefficients={list(self.coefficients)})"
        )

    # ---- shared pieces for subclasses

    def _normalise_pixels(self, u, v):
        """Pixels -> distorted normalised coordinates (inverse of the affine K)."""
        yd = v - self.cy
        yd *= 1.0 / self.fy
        xd = u - self.cx
        if self.skew:
            xd -= self.skew * yd
        xd *= 1.0 / self.fx
        return xd, yd

    def _write_pixels(self, xd, yd, out):
        ou, ov = out[:, 0], out[:, 1]
        np.multiply(xd, self.fx, out=ou)
        if self.skew:
            ou += self.skew * yd
        ou += self.cx
        np.multiply(yd, self.fy, out=ov)
        ov += self.cy

    def _corner_radius(self) -> float:
        """Largest distorted normalised radius over the image border (sizes the lookup tables)."""
        w, h = max(self.width, 1), max(self.height, 1)
        u = np.concatenate([np.linspace(-0.5, w - 0.5, 64), np.linspace(-0.5, w - 0.5, 64),
                            np.full(64, -0.5), np.full(64, w - 0.5)])
        v = np.concatenate([np.full(64, -0.5), np.full(64, h - 0.5),
                            np.linspace(-0.5, h - 0.5, 64), np.linspace(-0.5, h - 0.5, 64)])
        xd, yd = self._normalise_pixels(u, v)
        xd, yd, _ = self._untilt(xd, yd)
        return float(np.nanmax(np.sqrt(xd * xd + yd * yd)))

    def _untilt(self, xd, yd):
        return xd, yd, None


# --------------------------------------------------------------------------------------------
# OpenCV's plane distortion (rational radial + tangential + thin prism), shared by
# Brown-Conrady and omnidir


class _PlaneDistortion:
    """(x, y) on the undistorted normalised plane -> (xd, yd), OpenCV's equations:

    xd = x C + 2 p1 x y + p2 (r2 + 2 x^2) + s1 r2 + s2 r2^2
    yd = y C + p1 (r2 + 2 y^2) + 2 p2 x y + s3 r2 + s4 r2^2,   C = num(r2) / den(r2)
    """

    def __init__(self, k1, k2, p1, p2, k3, k4=0.0, k5=0.0, k6=0.0, s1=0.0, s2=0.0, s3=0.0, s4=0.0,
                 rd_span_hint: float = 2.0):
        self.num = _trim((1.0, k1, k2, k3))
        self.den = _trim((1.0, k4, k5, k6))
        self.dnum = _trim(tuple(i * c for i, c in enumerate(self.num))[1:] or (0.0,))
        self.dden = _trim(tuple(i * c for i, c in enumerate(self.den))[1:] or (0.0,))
        self.p1, self.p2 = float(p1), float(p2)
        self.s = (float(s1), float(s2), float(s3), float(s4))
        self.radial = len(self.num) > 1 or len(self.den) > 1
        self.rational = len(self.den) > 1
        self.tangential = self.p1 != 0.0 or self.p2 != 0.0
        self.prism = any(self.s)
        self.identity = not (self.radial or self.tangential or self.prism)

        # fold-back of the radial part f(r) = r C(r^2): f'(r) = g(t) / den(t)^2 with t = r^2
        num_p, den_p, t = Polynomial(self.num), Polynomial(self.den), Polynomial([0.0, 1.0])
        g = (num_p + 2 * t * num_p.deriv()) * den_p - 2 * t * num_p * den_p.deriv()
        t_fold = _smallest_positive_root(g)
        t_pole = _smallest_positive_root(den_p)
        t_max = min(t_fold, t_pole)
        self.r2_max = t_max
        self.r_max = math.sqrt(t_max)
        if t_max == math.inf:
            self.limit = "field of view"
        elif t_pole <= t_fold:
            self.limit = "pole of the rational radial denominator"
        else:
            self.limit = "fold-back of the radial polynomial"
        if math.isfinite(self.r_max):
            self.rd_max = float(self.radial_f(np.array([self.r_max]))[0])
            if not math.isfinite(self.rd_max):
                self.rd_max = math.inf
        else:
            self.rd_max = math.inf

        self.table = None
        self.m2 = 0.0
        if self.radial:
            span = min(self.rd_max, 1.25 * rd_span_hint + 0.05)
            self.table = _RadialInverse(self.radial_f, self.radial_df, self.r_max, span)
            # bound of |f''|/2 over the table, for the one-step convergence test
            rr = np.linspace(0.0, self.table.rho_nodes[-1], 8193)
            hh = max(1e-7, 1e-6 * float(rr[-1]))
            d2 = (self.radial_df(rr + hh) - self.radial_df(np.maximum(rr - hh, 0.0))) / (
                (rr + hh) - np.maximum(rr - hh, 0.0))
            self.m2 = 0.6 * float(np.nanmax(np.abs(d2[np.isfinite(d2)]))) + 1e-3
        # the fast paths prove convergence with derivative bounds sampled inside this disc only
        r_dom = float(self.table.rho_nodes[-1]) if self.table is not None else 1.25 * rd_span_hint + 0.05
        self.r2_fast = min(self.r2_max, r_dom * r_dom)
        self.h_bound = self._hessian_bound(r_dom) if (self.tangential or self.prism) else 0.0

    # ---- scalar-friendly radial function (table building)

    def radial_f(self, r):
        t = r * r
        with np.errstate(all="ignore"):
            return r * _horner(t, self.num) / _horner(t, self.den)

    def radial_df(self, r):
        t = r * r
        num, den = _horner(t, self.num), _horner(t, self.den)
        dnum, dden = _horner(t, self.dnum), _horner(t, self.dden)
        with np.errstate(all="ignore"):
            return (num * den + 2 * t * (dnum * den - num * dden)) / (den * den)

    # ---- forward

    def apply(self, x, y, r2=None):
        """Distorted (xd, yd) and r2 for arrays x, y (fresh arrays)."""
        if r2 is None:
            r2 = x * x
            r2 += y * y
        if self.radial:
            c = _horner(r2, self.num)
            if self.rational:
                c /= _horner(r2, self.den)
            xd = x * c
            yd = np.multiply(y, c, out=c)
        else:
            xd = x.copy()
            yd = y.copy()
        if self.tangential or self.prism:
            tx, ty = self._nonradial(x, y, r2)
            xd += tx
            yd += ty
        return xd, yd, r2

    def _nonradial(self, x, y, r2):
        """The tangential and thin prism terms (fresh arrays), written as
        tx = x L + r2 (p2 + s1 + s2 r2),  ty = y L + r2 (p1 + s3 + s4 r2),  L = 2 (p1 y + p2 x),
        which is OpenCV's 2 p1 xy + p2 (r2 + 2x^2) + s1 r2 + s2 r2^2 (and likewise for y)."""
        p1, p2 = self.p1, self.p2
        s1, s2, s3, s4 = self.s
        lin = y * (2.0 * p1)
        lin += x * (2.0 * p2)
        tx = r2 * s2
        tx += p2 + s1
        tx *= r2
        ty = r2 * s4
        ty += p1 + s3
        ty *= r2
        lx = x * lin
        tx += lx
        np.multiply(y, lin, out=lx)
        ty += lx
        return tx, ty

    # ---- inverse

    def invert(self, xd, yd, tol):
        """Fast path: undistorted (x, y, ok, redo) for distorted normalised (xd, yd).

        ``ok``: converged to a residual below ``tol`` inside the invertible disc; ``redo``: not
        settled yet, for ``invert_slow``. Points beyond the fold-back image are neither.
        """
        if self.identity:
            return xd.copy(), yd.copy(), np.ones(xd.shape, bool), None
        rd = xd * xd
        rd += yd * yd
        np.sqrt(rd, out=rd)
        inside = rd < self.rd_max
        r = self.table.initial(rd) if self.radial else rd.copy()
        if not (self.tangential or self.prism):
            # one Newton step on f(r) = r C(r^2) = rd; by Taylor the residual after it is at most
            # max|f''|/2 * step^2, so the step size proves convergence
            step, dF = self._radial_step(r, rd)
            r -= step
            step *= step
            r2 = r * r
            ok = (step * self.m2 < tol) & (dF > 0) & inside & (r2 < self.r2_fast)
            np.maximum(rd, 1e-300, out=rd)
            r /= rd  # x = xd * r / rd; r / rd -> 1 on the axis (r = rd = 0 there)
            r[rd <= 1e-300] = 1.0
            return xd * r, yd * r, ok, inside & ~ok
        # tangential / prism terms: correct the radial guess once for them (a fixed-point step
        # with the radial inverse; error ~1e-6), one Newton step, then one chord step (Newton with
        # the same Jacobian, which needs only the residual). Convergence is proven by the steps:
        # the residual after them is below H (|s1| |s2| + |s2|^2 / 2), H bounding D''.
        np.maximum(rd, 1e-300, out=rd)
        r /= rd
        x = xd * r
        y = np.multiply(yd, r, out=r)
        # the radial part has to reach (xd, yd) minus the other terms at the guess
        r2 = x * x
        r2 += y * y
        ex, ey = self._nonradial(x, y, r2)
        np.subtract(xd, ex, out=ex)
        np.subtract(yd, ey, out=ey)
        x, y = self._radial_only_guess(ex, ey)
        fx, fy, a, b, e, d = self._eval(x, y, xd, yd, jac=True)
        det = a * d
        det -= b * e
        idet = np.divide(1.0, det)
        a *= idet
        b *= idet
        if e is not b:
            e *= idet
        d *= idet
        # step 1: s = J^-1 F with J^-1 = [[d, -b], [-e, a]] / det
        sx = d * fx
        sx -= b * fy
        sy = np.multiply(a, fy, out=fy)
        fx *= e
        sy -= fx
        x -= sx
        y -= sy
        sx *= sx
        sy *= sy
        sx += sy  # |s1|^2
        # step 2 (chord)
        fx, fy = self._eval(x, y, xd, yd, jac=False)
        tx = d * fx
        tx -= b * fy
        ty = np.multiply(a, fy, out=fy)
        fx *= e
        ty -= fx
        x -= tx
        y -= ty
        tx *= tx
        ty *= ty
        tx += ty  # |s2|^2
        sx *= tx
        np.sqrt(sx, out=sx)
        tx *= 0.5
        sx += tx
        sx *= self.h_bound
        r2 = x * x
        r2 += y * y
        ok = (sx < tol) & (r2 < self.r2_fast) & (det > 0) & inside
        # where the guess was poor (strong distortion near the edge): two more Newton steps on
        # just those points, with an explicit residual check
        redo = inside & ~ok
        if redo.any():
            idx = np.flatnonzero(redo)
            xs, ys, xds, yds = x[idx], y[idx], xd[idx], yd[idx]
            self._newton(xs, ys, xds, yds)
            self._newton(xs, ys, xds, yds)
            res, dets = self._newton(xs, ys, xds, yds, residual_only=True)
            good = (res < tol * tol) & (dets > 0) & (xs * xs + ys * ys < self.r2_max)
            x[idx] = xs
            y[idx] = ys
            ok[idx] = good
            redo[idx] = ~good
        return x, y, ok, redo

    def _radial_step(self, r, rd):
        """Newton step F/F' for F(r) = r C(r^2) - rd, and F'."""
        t = r * r
        num = _horner(t, self.num)
        dnum = _horner(t, self.dnum)
        if self.rational:
            den = _horner(t, self.den)
            dden = _horner(t, self.dden)
            # F/F' = (r num den - rd den^2) / (num den + 2t (dnum den - num dden))
            a = num * den
            b = dnum * den
            dden *= num
            b -= dden
            b *= t
            b *= 2.0
            b += a
            a *= r
            den *= den
            den *= rd
            a -= den
            a /= b
            return a, b
        dnum *= t
        dnum *= 2.0
        dnum += num
        num *= r
        num -= rd
        num /= dnum
        return num, dnum

    def _radial_only_guess(self, xd, yd):
        """(x, y) inverting the radial part only (table guess, no Newton step)."""
        if not self.radial:
            return xd.copy(), yd.copy()
        rd = xd * xd
        rd += yd * yd
        np.sqrt(rd, out=rd)
        r = self.table.initial(rd)
        np.maximum(rd, 1e-300, out=rd)
        r /= rd
        return xd * r, yd * r

    def invert_slow(self, xd, yd, tol):
        """Careful path for few points: bracketed radial solve, then damped 2-D Newton."""
        rd = np.sqrt(xd * xd + yd * yd)
        inside = rd < self.rd_max
        if self.radial:
            r = self.table.solve(rd, self.table.initial(rd), iterations=_POLISH_ITERATIONS)
        else:
            r = rd.copy()
        rds = np.maximum(rd, 1e-300)
        q = np.where(rd > 1e-300, r / rds, 1.0)
        x, y = xd * q, yd * q
        if not (self.tangential or self.prism):
            res = np.abs(self.radial_f(r) - rd) if self.radial else np.zeros_like(r)
            return x, y, inside & (res < tol) & (r < self.r_max)
        x, y, ok = self._polish(x, y, xd, yd, tol)
        return x, y, ok & inside

    def _eval(self, x, y, xd, yd, jac):
        """Residual F = D(x, y) - (xd, yd) and, with ``jac``, the Jacobian entries
        ``a = dFx/dx, b = dFx/dy, e = dFy/dx, d = dFy/dy``."""
        p1, p2 = self.p1, self.p2
        s1, s2, s3, s4 = self.s
        r2 = x * x
        r2 += y * y
        c = _horner(r2, self.num)
        if jac:
            cp = _horner(r2, self.dnum)  # dC/dr2
        if self.rational:
            den = _horner(r2, self.den)
            c /= den
            if jac:  # C' = (num' - C den') / den
                dd = _horner(r2, self.dden)
                dd *= c
                cp -= dd
                cp /= den
        fx = x * c
        fx -= xd
        fy = y * c
        fy -= yd
        nonradial = self.tangential or self.prism
        if nonradial:
            # + x L + r2 (p2 + s1 + s2 r2), + y L + r2 (p1 + s3 + s4 r2), L = 2 (p1 y + p2 x)
            lin = y * (2.0 * p1)
            t = x * (2.0 * p2)
            lin += t
            np.multiply(x, lin, out=t)
            fx += t
            np.multiply(y, lin, out=t)
            fy += t
            np.multiply(r2, s2, out=t)
            t += p2 + s1
            t *= r2
            fx += t
            np.multiply(r2, s4, out=t)
            t += p1 + s3
            t *= r2
            fy += t
        if not jac:
            return fx, fy
        # a = C + x (2 C' x + 4 p2 + qx) + L,  qx = 2 s1 + 4 s2 r2
        # d = C + y (2 C' y + 4 p1 + qy) + L,  qy = 2 s3 + 4 s4 r2
        # b = 2 C' xy + M + y qx,  e = 2 C' xy + M + x qy,  M = 2 (p1 x + p2 y)
        cp *= 2.0
        a = x * cp
        d = y * cp
        b = np.multiply(a, y, out=cp)  # 2 C' xy
        if nonradial:
            a += 4.0 * p2
            d += 4.0 * p1
            if self.prism:
                qx = np.multiply(r2, 4.0 * s2, out=t)
                qx += 2.0 * s1
                a += qx
                qy = np.multiply(r2, 4.0 * s4, out=r2)
                qy += 2.0 * s3
                d += qy
            a *= x
            d *= y
            a += lin
            d += lin
            m_ = np.multiply(x, 2.0 * p1, out=lin)
            m_ += y * (2.0 * p2)
            b += m_
            e = b.copy()
            if self.prism:
                np.multiply(y, qx, out=m_)
                b += m_
                np.multiply(x, qy, out=m_)
                e += m_
        else:
            a *= x
            d *= y
            e = b
        a += c
        d += c
        return fx, fy, a, b, e, d

    def _newton(self, x, y, xd, yd, residual_only=False):
        """One Newton step in place on (x, y); or (|F|^2, det J) at (x, y) with residual_only."""
        fx, fy, a, b, e, d = self._eval(x, y, xd, yd, jac=True)
        det = a * d - b * e
        if residual_only:
            return fx * fx + fy * fy, det
        x -= (d * fx - b * fy) / det
        y -= (a * fy - e * fx) / det
        return None

    def _hessian_bound(self, r_dom: float) -> float:
        """A bound of |D''| (all 8 second derivatives, Frobenius) over the disc r < r_dom, by
        central differences of the analytic Jacobian, with a safety factor of 1.5."""
        rr = np.linspace(0.0, r_dom, 257)
        ph = np.linspace(0.0, 2 * math.pi, 97)[:-1]
        R, P = np.meshgrid(rr, ph)
        x, y = (R * np.cos(P)).ravel(), (R * np.sin(P)).ravel()
        z = np.zeros_like(x)
        h = 1e-5 * max(1.0, r_dom)
        jx1 = self._eval(x + h, y, z, z, jac=True)[2:]
        jx0 = self._eval(x - h, y, z, z, jac=True)[2:]
        jy1 = self._eval(x, y + h, z, z, jac=True)[2:]
        jy0 = self._eval(x, y - h, z, z, jac=True)[2:]
        tot = np.zeros_like(x)
        for p_, m_ in ((jx1, jx0), (jy1, jy0)):
            for u_, v_ in zip(p_, m_):
                tot += ((u_ - v_) / (2 * h)) ** 2
        return 1.5 * float(np.sqrt(np.nanmax(tot))) + 1e-6

    def _polish(self, x, y, xd, yd, tol):
        """Damped Newton kept inside the invertible disc, on a small set of points."""
        x, y = x.copy(), y.copy()
        ok = np.zeros(x.shape, bool)
        rmax2 = self.r2_max
        act = np.arange(x.size)
        strikes = np.zeros(x.size, np.int8)
        for _ in range(_POLISH_ITERATIONS):
            xa, ya, xda, yda = x[act], y[act], xd[act], yd[act]
            x0, y0 = xa.copy(), ya.copy()
            self._newton(xa, ya, xda, yda)
            r2 = xa * xa + ya * ya
            out = ~(r2 < rmax2)
            if out.any():  # pull back towards the disc instead of stepping out of it
                sc = np.sqrt(0.98 * rmax2 / r2[out])
                xa[out] = 0.5 * (x0[out] + np.where(np.isfinite(sc), xa[out] * sc, 0.0))
                ya[out] = 0.5 * (y0[out] + np.where(np.isfinite(sc), ya[out] * sc, 0.0))
            res, det = self._newton(xa, ya, xda, yda, residual_only=True)
            x[act], y[act] = xa, ya
            good = (res < tol * tol) & (det > 0) & ((xa * xa + ya * ya) < rmax2)
            ok[act] = good
            # a point pushed out of the disc again and again has its solution outside it
            strikes[act] = np.where(out, strikes[act] + 1, 0)
            act = act[~good & (strikes[act] < 4)]
            if act.size == 0:
                break
        return x, y, ok


# --------------------------------------------------------------------------------------------
# Brown-Conrady / pinhole


def _tilt_matrix(tau_x: float, tau_y: float) -> np.ndarray:
    """OpenCV's computeTiltProjectionMatrix: the tilted-sensor homography."""
    cx_, sx_ = math.cos(tau_x), math.sin(tau_x)
    cy_, sy_ = math.cos(tau_y), math.sin(tau_y)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, cx_, sx_], [0.0, -sx_, cx_]])
    rot_y = np.array([[cy_, 0.0, -sy_], [0.0, 1.0, 0.0], [sy_, 0.0, cy_]])
    rot_xy = rot_y @ rot_x
    proj_z = np.array([[rot_xy[2, 2], 0.0, -rot_xy[0, 2]], [0.0, rot_xy[2, 2], -rot_xy[1, 2]], [0.0, 0.0, 1.0]])
    return proj_z @ rot_xy


def _homography(m, x, y):
    w = x * m[2, 0]
    w += y * m[2, 1]
    w += m[2, 2]
    xo = x * m[0, 0]
    xo += y * m[0, 1]
    xo += m[0, 2]
    yo = x * m[1, 0]
    yo += y * m[1, 1]
    yo += m[1, 2]
    xo /= w
    yo /= w
    return xo, yo, w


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


def _plane_ray(x, y, ok, out):
    """Unit ray (x, y, 1) / |(x, y, 1)|, NaN where not ok."""
    n = x * x
    n += y * y
    n += 1.0
    np.sqrt(n, out=n)
    np.divide(1.0, n, out=n)
    np.multiply(x, n, out=out[:, 0])
    np.multiply(y, n, out=out[:, 1])
    out[:, 2] = n
    if not ok.all():
        out[~ok] = np.nan


def pinhole(width, height, fx, fy, cx, cy) -> BrownConrady:
    """An undistorted pinhole model (e.g. the target of an undistortion / rectification)."""
    return BrownConrady(width, height, fx, fy, cx, cy, (), model="pinhole")


# --------------------------------------------------------------------------------------------
# Kannala-Brandt


class KannalaBrandt4(CameraModel):
    """``kannala-brandt4``: r(theta) = theta (1 + k0 t + k1 t^2 + k2 t^3 + k3 t^4), t = theta^2."""

    model = "kannala-brandt4"

    def __init__(self, width, height, fx, fy, cx, cy, coefficients):
        super().__init__(width, height, fx, fy, cx, cy, coefficients)
        self._setup_radial(self.coefficients[:4])

    def _setup_radial(self, k):
        k0, k1, k2, k3 = k
        self.k = (k0, k1, k2, k3)
        self.poly = _trim((1.0, k0, k1, k2, k3))
        self.dpoly = _trim((1.0, 3 * k0, 5 * k1, 7 * k2, 9 * k3))
        theta_fold = math.sqrt(_smallest_positive_root(Polynomial(self.dpoly), math.pi ** 2))
        self.theta_max = min(theta_fold, math.pi)
        self.limit = "fold-back of the radial polynomial" if theta_fold < math.pi else "field of view"
        self.cos_theta_max = math.cos(self.theta_max)
        self.rd_max = float(self._radial_f(np.array([self.theta_max]))[0])
        span = min(self.rd_max, 1.25 * self._corner_radius() + 0.05)
        self.table = _RadialInverse(self._radial_f, self._radial_df, self.theta_max, span)
        self.theta_fast = min(self.theta_max, float(self.table.rho_nodes[-1]))
        th = np.linspace(0.0, self.theta_fast, 8193)
        t = th * th
        d2 = th * (6 * k0 + t * (20 * k1 + t * (42 * k2 + t * 72 * k3)))
        self.m2 = 0.6 * float(np.max(np.abs(d2))) + 1e-3
        self.valid_region = ValidRegion(self.theta_max, self.theta_max, self.rd_max, self.limit)

    def _radial_f(self, th):
        return th * _horner(th * th, self.poly)

    def _radial_df(self, th):
        return _horner(th * th, self.dpoly)

    def _angles(self, X, Y, Z):
        """rho = |(X, Y)| (clamped away from 0) and theta = atan2(rho, Z); bad rows flagged."""
        rho = X * X
        rho += Y * Y
        np.sqrt(rho, out=rho)
        theta = np.arctan2(rho, Z)
        bad = theta >= self.theta_max
        bad |= (rho == 0.0) & (Z == 0.0)
        np.maximum(rho, 1e-300, out=rho)
        return rho, theta, bad

    def _project_block(self, X, Y, Z, out):
        rho, theta, bad = self._angles(X, Y, Z)
        t = theta * theta
        r = _horner(t, self.poly)
        r *= theta
        r /= rho  # r(theta) / rho: scales (X, Y) to (x', y')
        xd = X * r
        yd = np.multiply(Y, r, out=r)
        self._write_pixels(xd, yd, out)
        if bad.any():
            out[bad] = np.nan

    def _solve_theta(self, rd):
        """theta with r(theta) = rd: table guess and one Newton step; (theta, ok, redo)."""
        th = self.table.initial(rd)
        t = th * th
        f = _horner(t, self.poly)
        f *= th
        f -= rd
        df = _horner(t, self.dpoly)
        f /= df
        th -= f
        f *= f  # residual after the step <= max|r''|/2 * step^2 (Taylor)
        inside = rd < self.rd_max
        ok = (f * self.m2 < self._tol) & (df > 0) & inside & (th < self.theta_fast)
        return th, ok, inside & ~ok

    def _unproject_block(self, u, v, out):
        xd, yd = self._normalise_pixels(u, v)
        rd = xd * xd
        rd += yd * yd
        np.sqrt(rd, out=rd)
        th, ok, redo = self._solve_theta(rd)
        _write_ray(th, xd, yd, rd, out)
        if not ok.all():
            out[~ok] = np.nan
        return redo

    def _unproject_slow(self, u, v):
        xd, yd = self._normalise_pixels(u, v)
        rd = np.sqrt(xd * xd + yd * yd)
        th = self.table.solve(rd, self.table.initial(rd), hi=np.full(rd.shape, self.theta_max),
                              iterations=_POLISH_ITERATIONS)
        ok = (np.abs(self._radial_f(th) - rd) < self._tol) & (th < self.theta_max) & (rd < self.rd_max)
        out = np.empty((u.size, 3))
        _write_ray(th, xd, yd, rd, out)
        out[~ok] = np.nan
        return out


def _write_ray(theta, xd, yd, rd, out):
    """Unit ray at angle theta in the direction of (xd, yd): sin/cos via tan(theta/2), which numpy
    vectorises (its sin/cos of float64 are several times slower)."""
    h = np.multiply(theta, 0.5, out=theta)
    np.tan(h, out=h)
    h2 = h * h
    inv = h2 + 1.0
    np.divide(1.0, inv, out=inv)
    # cos = (1 - h^2) / (1 + h^2), sin = 2h / (1 + h^2)
    np.subtract(1.0, h2, out=h2)
    np.multiply(h2, inv, out=out[:, 2])
    h *= inv
    h *= 2.0
    np.maximum(rd, 1e-300, out=rd)
    h /= rd
    np.multiply(xd, h, out=out[:, 0])
    np.multiply(yd, h, out=out[:, 1])


class KannalaBrandt18(KannalaBrandt4):
    """``kannala-brandt18``, the manual's full model:

    (x', y') = (r(theta) + dr(theta, phi)) u_r(phi) + dt(theta, phi) u_phi(phi)
    dr = theta (l1 + l2 t + l3 t^2) (i1 cos phi + i2 sin phi + i3 cos 2phi + i4 sin 2phi)
    dt = theta (m1 + m2 t + m3 t^2) (j1 cos phi + j2 sin phi + j3 cos 2phi + j4 sin 2phi)
    """

    model = "kannala-brandt18"

    def __init__(self, width, height, fx, fy, cx, cy, coefficients):
        CameraModel.__init__(self, width, height, fx, fy, cx, cy, coefficients)
        c = self.coefficients
        self.l = _trim(c[4:7])
        self.i = tuple(c[7:11])
        self.m = _trim(c[11:14])
        self.j = tuple(c[14:18])
        self.has_dr = any(c[4:7]) and any(c[7:11])
        self.has_dt = any(c[11:14]) and any(c[14:18])
        self._setup_radial(c[:4])
        if self.has_dr or self.has_dt:
            self._setup_valid_angle()

    # the fields of the full model at (theta, c = cos phi, s = sin phi)
    def _fields(self, theta, c, s, jacobian=False):
        t = theta * theta
        c2 = c * c
        c2 -= s * s
        s2 = c * s
        s2 *= 2.0
        rt = _horner(t, self.poly)  # r(theta) / theta
        out = {}
        big_r = rt.copy()  # (r + dr) / theta
        if self.has_dr:
            lp = _horner(t, self.l)
            i1, i2, i3, i4 = self.i
            ang = i1 * c + i2 * s + i3 * c2 + i4 * s2
            big_r += lp * ang
        dt = None
        if self.has_dt:
            mp = _horner(t, self.m)
            j1, j2, j3, j4 = self.j
            jang = j1 * c + j2 * s + j3 * c2 + j4 * s2
            dt = mp * jang  # dt / theta
        out["R"] = big_r
        out["T"] = dt
        if jacobian:
            # d/dtheta of theta*P(t) is P + 2 t P'(t)
            r_th = _horner(t, self.dpoly)
            if self.has_dr:
                dl = tuple((2 * n + 1) * v for n, v in enumerate(self.l))
                r_th += _horner(t, dl) * ang
                ang_phi = -i1 * s + i2 * c - 2.0 * i3 * s2 + 2.0 * i4 * c2
                r_phi = lp * ang_phi  # (d dr / d phi) / theta
            else:
                r_phi = None
            if self.has_dt:
                dm = tuple((2 * n + 1) * v for n, v in enumerate(self.m))
                t_th = _horner(t, dm) * jang
                jang_phi = -j1 * s + j2 * c - 2.0 * j3 * s2 + 2.0 * j4 * c2
                t_phi = mp * jang_phi
            else:
                t_th = t_phi = None
            out.update(R_th=r_th, R_phi=r_phi, T_th=t_th, T_phi=t_phi)
        return out

    def _plane_point(self, theta, c, s, f):
        """(x', y') from the fields."""
        big_r = f["R"] * theta
        xd = big_r * c
        yd = big_r * s
        if f["T"] is not None:
            dt = f["T"] * theta
            xd -= dt * s
            yd += dt * c
        return xd, yd

    def _jacobian_polar(self, c, s, f):
        """Columns dP/dtheta and (dP/dphi)/theta of the plane point, in (x, y) components."""
        r_th = f["R_th"]
        # radial / tangential components of dP/dtheta
        a_r, a_t = r_th, f["T_th"]
        # (dP/dphi)/theta = (R_phi - T) u_r + (R + T_phi) u_phi  (all divided by theta)
        b_r = f["R_phi"] if f["R_phi"] is not None else np.zeros_like(c)
        if f["T"] is not None:
            b_r = b_r - f["T"]
        b_t = f["R"] if f["T_phi"] is None else f["R"] + f["T_phi"]
        if a_t is None:
            a_t = np.zeros_like(c)
        # to x, y: u_r = (c, s), u_phi = (-s, c)
        ax = a_r * c - a_t * s
        ay = a_r * s + a_t * c
        bx = b_r * c - b_t * s
        by = b_r * s + b_t * c
        return ax, ay, bx, by

    def _setup_valid_angle(self):
        """theta_max: the first angle (over sampled directions) where the Jacobian of the map from
        (theta, phi) to the image plane stops being positive."""
        phi = np.linspace(0.0, 2 * math.pi, 361)[:-1]
        th = np.linspace(0.0, math.pi, 2049)[1:]
        T, P = np.meshgrid(th, phi)
        c, s = np.cos(P).ravel(), np.sin(P).ravel()
        f = self._fields(T.ravel(), c, s, jacobian=True)
        ax, ay, bx, by = self._jacobian_polar(c, s, f)
        det = (ax * by - ay * bx).reshape(T.shape)
        first_bad = np.where((det <= 0).any(axis=1), (det <= 0).argmax(axis=1), th.size)
        k = int(first_bad.min())
        theta_lim = math.pi if k >= th.size else float(th[max(k - 1, 0)])
        if theta_lim < self.theta_max:
            self.theta_max = theta_lim
            self.limit = "fold-back of the distortion (Jacobian of the full model)"
        self.cos_theta_max = math.cos(self.theta_max)
        self.rd_max = float(self._radial_f(np.array([self.theta_max]))[0])
        self.valid_region = ValidRegion(self.theta_max, self.theta_max, self.rd_max, self.limit)

    def _project_block(self, X, Y, Z, out):
        if not (self.has_dr or self.has_dt):
            return KannalaBrandt4._project_block(self, X, Y, Z, out)
        rho, theta, bad = self._angles(X, Y, Z)
        c = X / rho
        s = Y / rho
        f = self._fields(theta, c, s)
        xd, yd = self._plane_point(theta, c, s, f)
        self._write_pixels(xd, yd, out)
        if bad.any():
            out[bad] = np.nan

    def _unproject_block(self, u, v, out):
        if not (self.has_dr or self.has_dt):
            return KannalaBrandt4._unproject_block(self, u, v, out)
        xd, yd = self._normalise_pixels(u, v)
        rd = np.sqrt(xd * xd + yd * yd)
        th = self.table.initial(rd)
        # Newton in q = theta (cos phi, sin phi), which is smooth through the axis
        rds = np.maximum(rd, 1e-300)
        th /= rds
        qa = xd * th
        qb = yd * th
        for _ in range(3):
            self._kb18_newton(qa, qb, xd, yd)
        res = self._kb18_newton(qa, qb, xd, yd, residual_only=True)
        theta = np.sqrt(qa * qa + qb * qb)
        ok = (res < self._tol ** 2) & (theta < self.theta_max)
        self._kb18_ray(qa, qb, theta, ok, out)
        return ~ok & (rd < 1.5 * self.rd_max)

    def _unproject_slow(self, u, v):
        xd, yd = self._normalise_pixels(u, v)
        rd = np.sqrt(xd * xd + yd * yd)
        th = self.table.solve(rd, self.table.initial(rd), hi=np.full(rd.shape, self.theta_max),
                              iterations=_POLISH_ITERATIONS)
        q = th / np.maximum(rd, 1e-300)
        a, b = xd * q, yd * q
        ok = np.zeros(u.shape, bool)
        act = np.arange(u.size)
        for _ in range(_POLISH_ITERATIONS):
            aa, bb = a[act], b[act]
            self._kb18_newton(aa, bb, xd[act], yd[act])
            tt = np.sqrt(aa * aa + bb * bb)
            over = ~(tt < self.theta_max)
            if over.any():  # stay inside the valid cone
                sc = np.where(np.isfinite(tt[over]), 0.99 * self.theta_max / tt[over], 0.0)
                aa[over] *= sc
                bb[over] *= sc
                tt = np.sqrt(aa * aa + bb * bb)
            res = self._kb18_newton(aa, bb, xd[act], yd[act], residual_only=True)
            a[act], b[act] = aa, bb
            good = (res < self._tol ** 2) & (tt < self.theta_max)
            ok[act] = good
            act = act[~good]
            if act.size == 0:
                break
        out = np.empty((u.size, 3))
        self._kb18_ray(a, b, np.sqrt(a * a + b * b), ok, out)
        return out

    @staticmethod
    def _kb18_ray(qa, qb, theta, ok, out):
        ts = np.maximum(theta, 1e-300)
        ca, sb = qa / ts, qb / ts  # direction of q is phi, |q| is theta
        _write_ray(theta.copy(), ca, sb, np.ones_like(ts), out)
        if not ok.all():
            out[~ok] = np.nan

    def _kb18_newton(self, qa, qb, xd, yd, residual_only=False):
        theta = np.sqrt(qa * qa + qb * qb)
        ts = np.maximum(theta, 1e-300)
        c = qa / ts
        s = qb / ts
        c[theta <= 1e-300] = 1.0
        f = self._fields(theta, c, s, jacobian=not residual_only)
        px, py = self._plane_point(theta, c, s, f)
        px -= xd
        py -= yd
        if residual_only:
            return px * px + py * py
        ax, ay, bx, by = self._jacobian_polar(c, s, f)
        det = ax * by - ay * bx
        # [d theta, theta d phi] = -A^-1 F
        dth = (by * px - bx * py) / det
        dps = (ax * py - ay * px) / det
        qa -= dth * c - dps * s
        qb -= dth * s + dps * c
        return None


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


# --------------------------------------------------------------------------------------------
# construction from calibration.json


_CLASSES = {
    "pinhole": BrownConrady,
    "brown-conrady": BrownConrady,
    "kannala-brandt4": KannalaBrandt4,
    "kannala-brandt18": KannalaBrandt18,
    "omnidir": Omnidir,
}


def _number(camera, key, path, positive=False):
    if key not in camera:
        raise CalibrationError(f"missing {key!r}", path)
    v = camera[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CalibrationError(f"must be a finite number, got {v!r}", join_path(path, key))
    if positive and not v > 0:
        raise CalibrationError(f"must be positive, got {v!r}", join_path(path, key))
    return float(v)


def camera_model_from_json(camera: dict, path: str = "") -> CameraModel:
    """The camera model of one ``cameras[]`` entry of calibration.json.

    ``path`` (e.g. ``"cameras[1]"``) prefixes the JSON path of errors. Raises CalibrationError for
    an unknown model, a wrong number of coefficients or invalid numbers.
    """
    if not isinstance(camera, dict):
        raise CalibrationError("a camera must be a JSON object", path)
    model = camera.get("model")
    if model not in _CLASSES:
        known = ", ".join(sorted(_CLASSES))
        raise CalibrationError(f"unknown camera model {model!r} (known: {known})", join_path(path, "model"))
    width = camera.get("imageWidth")
    height = camera.get("imageHeight")
    for key, val in (("imageWidth", width), ("imageHeight", height)):
        if (isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val)
                or not val > 0 or val != int(val)):
            raise CalibrationError(f"must be a positive integer, got {val!r}", join_path(path, key))
    fx = _number(camera, "focalLengthX", path, positive=True)
    fy = _number(camera, "focalLengthY", path, positive=True)
    cx = _number(camera, "principalPointX", path)
    cy = _number(camera, "principalPointY", path)
    cpath = join_path(path, "distortionCoefficients")
    coeffs = camera.get("distortionCoefficients", [])
    if coeffs is None:
        coeffs = []
    if not isinstance(coeffs, (list, tuple)):
        raise CalibrationError("must be a list of numbers", cpath)
    for n, v in enumerate(coeffs):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CalibrationError(f"must be a finite number, got {v!r}", join_path(cpath, n))
    counts = MODEL_COEFFICIENT_COUNTS[model]
    if len(coeffs) not in counts:
        allowed = " or ".join(str(c) for c in counts)
        raise CalibrationError(f"model {model!r} takes {allowed} coefficients, got {len(coeffs)}", cpath)
    if model == "omnidir" and not coeffs[3] >= 0:
        raise CalibrationError(f"omnidir xi (coefficient 3) must be >= 0, got {coeffs[3]!r}", join_path(cpath, 3))
    cls = _CLASSES[model]
    if cls is BrownConrady:
        return BrownConrady(int(width), int(height), fx, fy, cx, cy, coeffs, model=model)
    return cls(int(width), int(height), fx, fy, cx, cy, coeffs)


# --------------------------------------------------------------------------------------------
# remap tables


def remap_table(source: CameraModel, target: CameraModel, rotation=None, fill: float = -1.0e5) -> np.ndarray:
    """A (target.height, target.width, 2) float32 map for ``cv2.remap(source_image, map, None, ...)``.

    For each target pixel p': ``map[p'] = source.project(rotation.T @ target.unproject(p'))``,
    i.e. ``rotation`` turns source-camera rays into target-camera rays (the R of
    cv2.initUndistortRectifyMap and of the manual's rectification). Pixels with no source pixel get
    ``fill`` (far outside any image, so cv2.remap uses the border).
    """
    h, w = target.height, target.width
    out = np.empty((h, w, 2), np.float32)
    flat = out.reshape(-1, 2)
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    direct = isinstance(target, BrownConrady) and target.dist.identity and target.tilt is None
    rows = max(1, _CHUNK // max(w, 1))
    us = np.arange(w, dtype=np.float64)
    xs = (us - target.cx) / target.fx
    buf = np.empty((rows * w, 2))
    with np.errstate(all="ignore"):
        for r0 in range(0, h, rows):
            r1 = min(h, r0 + rows)
            n = (r1 - r0) * w
            if direct:
                # undistorted pinhole target: rays (x, y, 1), no need to normalise them
                y = (np.arange(r0, r1, dtype=np.float64) - target.cy) / target.fy
                if rotation is None:
                    X = np.tile(xs, r1 - r0)
                    Y = np.repeat(y, w)
                    Z = np.ones(n)
                else:  # source ray = R^T (x, y, 1)
                    X = (rot[0, 0] * xs[None, :] + rot[1, 0] * y[:, None] + rot[2, 0]).ravel()
                    Y = (rot[0, 1] * xs[None, :] + rot[1, 1] * y[:, None] + rot[2, 1]).ravel()
                    Z = (rot[0, 2] * xs[None, :] + rot[1, 2] * y[:, None] + rot[2, 2]).ravel()
            else:
                pix = np.empty((n, 2))
                pix.reshape(r1 - r0, w, 2)[:, :, 0] = us[None, :]
                pix.reshape(r1 - r0, w, 2)[:, :, 1] = np.arange(r0, r1, dtype=np.float64)[:, None]
                rays = target.unproject(pix)
                if rotation is not None:
                    rays = rotate_rows(rays, rot)
                X, Y, Z = rays[:, 0], rays[:, 1], rays[:, 2]
            blk = buf[:n]
            source._project_block(X, Y, Z, blk)
            np.nan_to_num(blk, copy=False, nan=fill, posinf=fill, neginf=fill)
            flat[r0 * w : r1 * w] = blk
    return out
