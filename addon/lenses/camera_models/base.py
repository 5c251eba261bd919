"""What every camera model shares: ``CameraModel`` (project, unproject, valid region), the
valid region, and the inverse of a radial function (``_RadialInverse``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

from ...calibration.document import MODEL_COEFFICIENT_COUNTS  # noqa: F401  (re-exported: one table)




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


#: an eigenvalue of the companion matrix is a root when the polynomial there is below this
#: fraction of the sum of its terms' magnitudes (the tests' lenses: at most 8e-16)
_ROOT_RESIDUAL = 1e-10

#: points per decade of the sign scan that checks the smallest root
_SCAN_PER_DECADE = 32


def _smallest_positive_root(poly: Polynomial, upper: float = math.inf) -> float:
    """The smallest real root in (0, upper) of a polynomial, or ``upper``.

    The roots are the eigenvalues of numpy's companion matrix. Those of a badly scaled
    polynomial (a coefficient of 1e20 beside ones, a leading 1e-300) can be far off, spurious or
    missed, so the smallest is checked: it is kept when the polynomial nearly vanishes there and
    keeps its sign from 0 up to it (a scan on a geometric grid from Cauchy's lower bound of the
    roots); else the root is the scan's first change of sign, bisected. An ordinary lens's
    polynomial passes both checks: its root is the eigenvalue, as it always was. A leading
    coefficient so small that the companion matrix overflows (5e-324) puts the roots it holds
    beyond float64; then the eigenvalues are the reciprocals of the reversed polynomial's."""
    p = poly.trim()
    if p.degree() < 1:
        return upper
    coef = p.coef
    low = coef[np.flatnonzero(coef)[0]:]  # p / t^k: the roots at 0 are not positive
    roots = np.zeros(0, complex)  # when no companion matrix holds it: the scan alone
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        try:
            if np.isfinite(coef[:-1] / coef[-1]).all():
                roots = p.roots()
            elif np.isfinite(low[1:] / low[0]).all():  # a reversed root of 0 is a root at infinity
                roots = 1.0 / Polynomial(low[::-1]).roots()
        except np.linalg.LinAlgError:  # the eigenvalues did not converge: the scan alone
            pass
    candidates = sorted(float(z.real) for z in roots
                        if abs(z.imag) <= 1e-7 * max(1.0, abs(z)) and 0.0 < z.real < upper)
    best = next((t for t in candidates if _vanishes_at(low, t)), upper)
    changed = _first_sign_change(low, best)
    return best if changed is None else changed


def _scaled_values(coef: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The polynomial at ``t > 0`` and the sum of its terms' magnitudes, both divided by
    ``max(1, t)^degree`` (through the reversed polynomial at 1/t), so finite for any t."""
    t = np.asarray(t, dtype=np.float64)
    small = t <= 1.0
    x = np.where(small, t, 1.0 / t)
    value = np.zeros_like(x)
    size = np.zeros_like(x)
    for low_first, high_first in zip(coef[::-1], coef):  # Horner, highest power first
        c = np.where(small, low_first, high_first)
        value = value * x + c
        size = size * x + np.abs(c)
    return value, size


def _vanishes_at(coef: np.ndarray, t: float) -> bool:
    value, size = _scaled_values(coef, np.array([t]))
    return bool(abs(value[0]) <= _ROOT_RESIDUAL * size[0])


def _first_sign_change(coef: np.ndarray, below: float) -> float | None:
    """The first t > 0 (bisected to float64) where the polynomial (``coef[0] != 0``) reaches 0,
    scanning a geometric grid up to just below ``below``: a change of sign between grid points,
    or a local minimum of its magnitude (a change of sign of its derivative) where it vanishes
    within float64 (a double root, or two roots between grid points); None when it keeps its
    sign at 0."""
    if len(coef) < 2:
        return None
    q = coef * np.sign(coef[0])  # q(0) > 0
    with np.errstate(over="ignore", divide="ignore"):
        lowest = abs(q[0]) / (abs(q[0]) + float(np.max(np.abs(q[1:]))))  # Cauchy: no root nearer 0
        highest = 1.0 + float(np.max(np.abs(q[:-1] / q[-1])))  # nor beyond this (a root may be close to it)
    top = min(below * (1.0 - 1e-6), 2.0 * highest, 1e308)
    if not top > lowest:
        return None
    count = int(math.ceil(_SCAN_PER_DECADE * (math.log10(top) - math.log10(lowest)))) + 2
    grid = np.exp(np.linspace(math.log(lowest), math.log(top), count))
    value, size = _scaled_values(q, grid)
    slope = q[1:] * np.arange(1, len(q))
    rising = _scaled_values(slope, grid)[0] >= 0
    crossed = np.flatnonzero(value <= 0)
    first = int(crossed[0]) if crossed.size else len(grid)
    if first == 0:
        return float(grid[0])
    for k in np.flatnonzero(~rising[:first - 1] & rising[1:first]) + 1:  # local minima before it
        bottom = _bisect(lambda t: _scaled_values(slope, t)[0] < 0, float(grid[k - 1]), float(grid[k]))
        low_value, low_size = _scaled_values(q, np.array([bottom]))
        if low_value[0] <= _ROOT_RESIDUAL * low_size[0]:
            if low_value[0] > 0:  # touches 0 within float64: the root is the minimum
                return bottom
            return _bisect(lambda t: _scaled_values(q, t)[0] > 0, float(grid[k - 1]), bottom)
    if first < len(grid):
        return _bisect(lambda t: _scaled_values(q, t)[0] > 0, float(grid[first - 1]), float(grid[first]))
    return None


def _bisect(before, a: float, b: float) -> float:
    """The first t of (a, b] where ``before`` (true at a, false at b, of a 1-array) turns false,
    to float64."""
    while True:
        mid = 0.5 * (a + b)
        if not a < mid < b:
            return b
        if before(np.array([mid]))[0]:
            a = mid
        else:
            b = mid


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
        # the fold-back node itself, where Newton converges only linearly (not a pole's, where f
        # rounds to a huge value of either sign)
        if math.isfinite(rho_max) and 0.0 < f(np.array([rho_max]))[0] <= rd_span:
            rho[-1] = rho_max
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

    Public: ``project(rays)`` ``(N, 3) -> (N, 2)``, ``unproject(pixels)`` ``(N, 2) -> (N, 3)``
    unit rays, ``is_valid_pixel(pixels, within_image=False)``, ``pixel_grid()``,
    ``valid_region`` (:class:`ValidRegion`), ``max_ray_angle`` (radians), ``camera_matrix``
    (3x3 K), ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``, ``model``, ``coefficients``.
    NaN rows where a model has no answer.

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
