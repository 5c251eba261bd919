"""The Kannala-Brandt fisheye models: KB4 (OpenCV's fisheye) and the manual's full KB18."""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import Polynomial

from .base import (CameraModel, ValidRegion, _POLISH_ITERATIONS, _RadialInverse, _horner, _smallest_positive_root,
                   _trim, _write_ray)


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


class KannalaBrandt18(KannalaBrandt4):
    """``kannala-brandt18``, the manual's full model, coefficients
    ``[k0..k3, l1..l3, m1..m3, i1..i4, j1..j4]`` (the order the Spectacular AI SDK 1.54.0 writes
    and reads: ``sdk_tests/test_models.py`` checks its VIO's camera against this one):

    (x', y') = (r(theta) + dr(theta, phi)) u_r(phi) + dt(theta, phi) u_phi(phi)
    dr = theta (l1 + l2 t + l3 t^2) (i1 cos phi + i2 sin phi + i3 cos 2phi + i4 sin 2phi)
    dt = theta (m1 + m2 t + m3 t^2) (j1 cos phi + j2 sin phi + j3 cos 2phi + j4 sin 2phi)
    """

    model = "kannala-brandt18"

    def __init__(self, width, height, fx, fy, cx, cy, coefficients):
        CameraModel.__init__(self, width, height, fx, fy, cx, cy, coefficients)
        c = self.coefficients
        self.l = _trim(c[4:7])
        self.m = _trim(c[7:10])
        self.i = tuple(c[10:14])
        self.j = tuple(c[14:18])
        self.has_dr = any(c[4:7]) and any(c[10:14])
        self.has_dt = any(c[7:10]) and any(c[14:18])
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
        with np.errstate(over="ignore", invalid="ignore"):
            det = ax * by - ay * bx
        huge = ~np.isfinite(det)
        if huge.any():  # products beyond float64 (coefficients near 1e150): the sign from the columns scaled to 1
            col_a = np.maximum(np.abs(ax[huge]), np.abs(ay[huge]))
            col_b = np.maximum(np.abs(bx[huge]), np.abs(by[huge]))
            det[huge] = (ax[huge] / col_a) * (by[huge] / col_b) - (ay[huge] / col_a) * (bx[huge] / col_b)
        folded = ~(det > 0).reshape(T.shape)
        first_bad = np.where(folded.any(axis=1), folded.argmax(axis=1), th.size)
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
