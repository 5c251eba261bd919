"""Benchmark the review loop at 1280x800: rectifying a stereo pair with cached maps, and the
whole stereo check of one pair (rectification fit, maps, rectified images, SIFT matches, the
figures and every file written).

Run from the repository root:

    .venv/bin/python benchmarks/review.py

The pair is ray-traced from the manual's example calibration (two textured planes), as in
tests/review/test_review.py.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from addon.calibration import document  # noqa: E402
from addon.review import rectification, stereo_check  # noqa: E402
from test_review import trace  # noqa: E402

REPEATS = 20


def best_ms(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times), 1e3 * float(np.median(times))


def main():
    calibration = document.load(ROOT / "examples" / "calibration.json")
    left, right = trace(calibration, 0), trace(calibration, 1)
    colour = [cv2.cvtColor(i, cv2.COLOR_GRAY2BGR) for i in (left, right)]
    started = time.perf_counter()
    result = rectification.stereo_rectify(calibration)
    fit_ms = 1e3 * (time.perf_counter() - started)
    started = time.perf_counter()
    result.maps[0], result.maps[1]
    maps_ms = 1e3 * (time.perf_counter() - started)
    result.fixed_point_maps(0), result.fixed_point_maps(1)
    rows = [("stereo_rectify (fit f_pin)", fit_ms, None), ("both remap tables (addon.maps)", maps_ms, None)]
    for label, images in (("grey 8-bit", (left, right)), ("BGR 8-bit", colour)):
        rows.append((f"rectify the pair, {label}, float32 maps", *best_ms(lambda: rectification.rectify_images(result, *images))))
        rows.append((f"rectify the pair, {label}, fixed-point maps", *best_ms(lambda: rectification.rectify_images_fast(result, *images))))
    with tempfile.TemporaryDirectory() as folder:
        paths = []
        for name, image in (("left.png", left), ("right.png", right)):
            cv2.imwrite(str(Path(folder) / name), image)
            paths.append(str(Path(folder) / name))
        stereo_check.stereo_check(calibration, [paths[0]], [paths[1]], Path(folder) / "warm-up")
        for method in ("SIFT", "ORB"):
            times = []
            for k in range(3):
                t0 = time.perf_counter()
                report = stereo_check.stereo_check(calibration, [paths[0]], [paths[1]], Path(folder) / f"{method}{k}",
                                                   method=method)["report"]
                times.append(time.perf_counter() - t0)
            rows.append((f"whole stereo check, {method}, {report['matches']} matches, RMS "
                         f"{report['vertical_disparity_rms_px']:.3f} px, files written", 1e3 * min(times),
                         1e3 * float(np.median(times))))
    print(f"OpenCV {cv2.__version__} ({cv2.getNumThreads()} threads), 1280x800, best and median of {REPEATS} "
          "(the stereo check: of 3, after a warm-up)\n")
    print("| what | best ms | median ms |")
    print("|---|---:|---:|")
    for label, best, median in rows:
        print(f"| {label} | {best:.1f} | {'-' if median is None else f'{median:.1f}'} |")


if __name__ == "__main__":
    main()
