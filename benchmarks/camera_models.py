"""Benchmark addon.camera_models against OpenCV on the same data, in one run.

Run from the repository root:

    .venv/bin/python benchmarks/camera_models.py

Prints one Markdown table: project 1M rays, unproject every pixel of a 1280x800 image, and build
a full-image remap table, per camera model, ours against OpenCV's function for the model. Remap
tables twice: the core's own ``remap_table``, and ``addon.maps.undistort_rectify_map`` (what the
add-on uses: OpenCV's function where it computes the model exactly, the core elsewhere); every
table is one float32 (H, W, 2) array, OpenCV's included.

Errors: for ``project`` the largest difference between ours and OpenCV (OpenCV is the reference);
for ``unproject`` the largest round-trip error |project(unproject(p)) - p| in pixels, where the
projection is ours (it matches OpenCV to 1e-9 px, see tests); for ``remap`` the largest deviation
of the float32 map from the float64 projection of the same rays, over map entries that land inside
the source image.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from addon.lenses import maps  # noqa: E402
from addon.lenses.camera_models import camera_model_from_json, pinhole  # noqa: E402
from addon.lenses.maps import remap_table  # noqa: E402

W, H = 1280, 800
N_RAYS = 1_000_000
REPEATS = 5


def entry(model, coefficients, f, cx=640.3, cy=399.7):
    return {
        "imageWidth": W, "imageHeight": H, "focalLengthX": f, "focalLengthY": f * 1.001,
        "principalPointX": cx, "principalPointY": cy, "model": model,
        "distortionCoefficients": coefficients,
    }


STRONG_RADIAL = [-0.30, 0.11, 4e-4, -3e-4, -0.018]
PRISM_12 = STRONG_RADIAL + [-0.01, 0.002, 0.0, 1e-3, -2e-4, -8e-4, 1e-4]
CAMERAS = {
    "pinhole [k1,k2,k3]": entry("pinhole", [-0.30, 0.11, -0.018], 760.0),
    "brown-conrady 5": entry("brown-conrady", STRONG_RADIAL, 760.0),
    "brown-conrady 8": entry("brown-conrady", [2.5, 1.3, 1e-4, -2e-4, 0.06, 2.8, 2.1, 0.35], 700.0),
    "brown-conrady 12": entry("brown-conrady", PRISM_12, 760.0),
    "brown-conrady 14": entry("brown-conrady", PRISM_12 + [0.012, -0.008], 760.0),
    "kannala-brandt4": entry("kannala-brandt4", [-0.042199872, -0.0024873, -0.0156296, 0.008040966],
                             689.9600212721717, 625.7728119663589, 406.30847173743695),
    "kannala-brandt18": entry("kannala-brandt18", [0.021, 0.0042, -0.0019, 0.00021, 0.004, -0.001, 0.0002,
                                                   0.003, -0.0005, 0.0001, 0.5, -0.3, 0.2, 0.1, 0.4, 0.2,
                                                   -0.3, 0.1], 430.0),
    # corners at 89 deg: cv2.omnidir.undistortPoints returns x/z, y/z, so the image stays below 90
    "omnidir": entry("omnidir", [-0.2, 0.05, 0.3, 1.0, 4e-4, -2e-4], 900.0),
}


def best_ms(fn, repeats=REPEATS):
    times = []
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times), result


def k_matrix(m):
    return np.array([[m.fx, m.skew, m.cx], [0.0, m.fy, m.cy], [0.0, 0.0, 1.0]])


def opencv_dist(m):
    c = list(m.coefficients)
    if m.model == "pinhole":
        return np.array([c[0], c[1], 0.0, 0.0, c[2]]) if c else np.zeros(0)
    if m.model == "omnidir":
        k1, k2, _s, _xi, p1, p2 = c
        return np.array([[k1, k2, p1, p2]])
    return np.array(c)


def opencv_project_fn(m, rays):
    pts = rays.reshape(-1, 1, 3)
    zero = np.zeros(3)
    K, D = k_matrix(m), opencv_dist(m)
    if m.model in ("pinhole", "brown-conrady"):
        return lambda: cv2.projectPoints(pts, zero, zero, K, D)[0].reshape(-1, 2)
    if m.model == "kannala-brandt4":
        return lambda: cv2.fisheye.projectPoints(pts, zero, zero, K, D)[0].reshape(-1, 2)
    if m.model == "omnidir":
        return lambda: cv2.omnidir.projectPoints(pts, zero, zero, K, m.xi, D)[0].reshape(-1, 2)
    return None


def opencv_unproject_fn(m, pixels):
    """(name, fn returning unit-less rays) for OpenCV's undistortion of every pixel."""
    pts = pixels.reshape(-1, 1, 2)
    K, D = k_matrix(m), opencv_dist(m)
    if m.model in ("pinhole", "brown-conrady"):
        # tight enough to reach the same 1e-9 px as ours where the iteration converges at all
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-9)

        def run():
            xy = cv2.undistortPointsIter(pts, K, D, None, None, crit).reshape(-1, 2)
            return np.c_[xy, np.ones(len(xy))]

        return "cv2.undistortPointsIter", run
    if m.model == "kannala-brandt4":
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-14)

        def run():
            xy = cv2.fisheye.undistortPoints(pts, K, D, criteria=crit).reshape(-1, 2)
            return np.c_[xy, np.ones(len(xy))]

        return "cv2.fisheye.undistortPoints", run
    if m.model == "omnidir":
        xi = np.array([m.xi])

        def run():
            # returns perspective coordinates x/z, y/z (so it cannot express rays beyond 90 deg)
            xy = cv2.omnidir.undistortPoints(pts, K, D, xi, np.eye(3)).reshape(-1, 2)
            return np.c_[xy, np.ones(len(xy))]

        return "cv2.omnidir.undistortPoints", run
    return None, None


def remap_target(m):
    """The undistorted pinhole target of the remap benchmark and its K."""
    f = m.fx / (1.0 + m.xi) if m.model == "omnidir" else (m.fx * 0.6 if m.model.startswith("kannala") else m.fx)
    target = pinhole(W, H, f, f, (W - 1) / 2, (H - 1) / 2)
    return target, k_matrix(target)


def opencv_remap_fn(m, new_k):
    K, D = k_matrix(m), opencv_dist(m)
    if m.model in ("pinhole", "brown-conrady"):
        return lambda: cv2.initUndistortRectifyMap(K, D, None, new_k, (W, H), cv2.CV_32FC2)[0]  # one (H, W, 2) table
    if m.model == "kannala-brandt4":
        # cv2.fisheye writes two single-channel maps only: merged into one table, as addon.maps does
        return lambda: cv2.merge(cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), new_k, (W, H), cv2.CV_32FC1))
    if m.model == "omnidir":
        flag = cv2.omnidir.RECTIFY_PERSPECTIVE
        return lambda: cv2.merge(cv2.omnidir.initUndistortRectifyMap(K, D, np.array([m.xi]), np.eye(3), new_k,
                                                                     (W, H), cv2.CV_32FC1, flag))
    return None


def round_trip_error(m, rays, pixels):
    err = np.linalg.norm(m.project(rays) - pixels, axis=1)
    bad = int(np.isnan(err).sum())
    return float(np.nanmax(err)) if bad < len(err) else math.nan, bad


def fmt_err(e, nan_count=0):
    if e is None:
        return "-"
    s = "nan" if math.isnan(e) else f"{e:.1e}"
    return s + (f" ({nan_count} NaN)" if nan_count else "")


def main():
    rng = np.random.default_rng(0)
    rows = []
    for name, cam in CAMERAS.items():
        m = camera_model_from_json(cam)
        pixels = m.pixel_grid()

        # rays through random points of the image, so that every model sees them
        rp = np.c_[rng.uniform(-0.5, W - 0.5, N_RAYS), rng.uniform(-0.5, H - 0.5, N_RAYS)]
        rays = m.unproject(rp)
        rays = rays[np.isfinite(rays[:, 0])]
        ours_ms, ours_p = best_ms(lambda: m.project(rays))
        cv_fn = opencv_project_fn(m, rays)
        if cv_fn is not None:
            cv_ms, cv_p = best_ms(cv_fn, 3)
            diff = float(np.max(np.abs(ours_p - cv_p)))
            rows.append((name, f"project {len(rays) / 1e6:.2g}M rays", ours_ms, cv_ms, fmt_err(diff), "reference"))
        else:
            rows.append((name, f"project {len(rays) / 1e6:.2g}M rays", ours_ms, None, "-", "-"))

        ours_ms, ours_r = best_ms(lambda: m.unproject(pixels))
        ours_err, ours_nan = round_trip_error(m, ours_r, pixels)
        cv_name, cv_fn = opencv_unproject_fn(m, pixels)
        label = "unproject 1280x800"
        if cv_fn is not None:
            cv_ms, cv_r = best_ms(cv_fn, 3)
            cv_err, cv_nan = round_trip_error(m, cv_r, pixels)
            rows.append((name, f"{label} vs {cv_name}", ours_ms, cv_ms, fmt_err(ours_err, ours_nan), fmt_err(cv_err, cv_nan)))
        else:
            rows.append((name, label, ours_ms, None, fmt_err(ours_err, ours_nan), "-"))

        target, new_k = remap_target(m)
        exact = m.project(target.unproject(target.pixel_grid())).reshape(H, W, 2)
        inside = (np.isfinite(exact).all(axis=2) & (exact[..., 0] > -0.5) & (exact[..., 0] < W - 0.5)
                  & (exact[..., 1] > -0.5) & (exact[..., 1] < H - 0.5))
        cv_fn = opencv_remap_fn(m, new_k)
        cv_ms, cv_err = None, "-"
        if cv_fn is not None:
            cv_ms, cv_map = best_ms(cv_fn)
            cv_err = fmt_err(float(np.abs(cv_map - exact)[inside].max()))
        # the core's own table, and what the add-on uses (addon.maps: OpenCV where it computes the model)
        for label, build in (("remap table 1280x800, core", lambda: remap_table(m, target)),
                             ("remap table 1280x800, addon.maps" + (" (OpenCV)" if maps.opencv_builds(m, target) else " (core)"),
                              lambda: maps.undistort_rectify_map(m, target))):
            ours_ms, ours_map = best_ms(build)
            ours_err = float(np.abs(ours_map - exact)[inside].max())
            rows.append((name, label, ours_ms, cv_ms, fmt_err(ours_err), cv_err))

    print(f"numpy {np.__version__}, OpenCV {cv2.__version__} ({cv2.getNumThreads()} threads); ours: numpy, one thread; "
          f"best of {REPEATS} (OpenCV point functions: best of 3)\n")
    print("| model | operation | ours ms | OpenCV ms | speed-up | max error ours (px) | max error OpenCV (px) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, op, ours_ms, cv_ms, e_ours, e_cv in rows:
        cv_s = f"{cv_ms:.1f}" if cv_ms is not None else "-"
        sp = f"{cv_ms / ours_ms:.1f}x" if cv_ms is not None else "-"
        print(f"| {name} | {op} | {ours_ms:.1f} | {cv_s} | {sp} | {e_ours} | {e_cv} |")


if __name__ == "__main__":
    main()
