"""Distortion on the normalised image plane and its inversion, shared by the Brown-Conrady and
omnidir models (radial, tangential, thin prism, tilted sensor)."""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import Polynomial

from .base import _POLISH_ITERATIONS, _RadialInverse, _horner, _smallest_positive_root, _trim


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
            # f rises to +inf at a pole; at the pole's root itself the denominator may round below
            # 0 (a huge negative f), or be 0
            if not (math.isfinite(self.rd_max) and self.rd_max > 0):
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
        with np.errstate(all="ignore"):  # beyond float64 (huge coefficients) the bound is infinite
            jx1 = self._eval(x + h, y, z, z, jac=True)[2:]
            jx0 = self._eval(x - h, y, z, z, jac=True)[2:]
            jy1 = self._eval(x, y + h, z, z, jac=True)[2:]
            jy0 = self._eval(x, y - h, z, z, jac=True)[2:]
            tot = np.zeros_like(x)
            for p_, m_ in ((jx1, jx0), (jy1, jy0)):
                for u_, v_ in zip(p_, m_):
                    tot += ((u_ - v_) / (2 * h)) ** 2
        # an infinite bound (or none) proves no fast-path point: each takes the Newton steps and
        # the explicit residual check
        peak = float(np.nanmax(tot)) if not np.isnan(tot).all() else math.inf
        return 1.5 * float(np.sqrt(peak)) + 1e-6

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
