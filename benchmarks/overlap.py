"""Benchmark the stereo overlap volume (addon/lenses/stereo_overlap.py) of the manual's fisheye pair
within 0.6 m: the exact polyhedral overlap at 64 and 256 outline rays per cone, with and
without its surface mesh, beside a Monte Carlo count of 600,000 points through OpenCV's own
fisheye projection (the reference the tests hold it to).

Run from the repository root:

    .venv/bin/python benchmarks/overlap.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from addon.lenses import stereo_overlap  # noqa: E402
from test_stereo_overlap import MANUAL_BOX, manuals_pair, monte_carlo_volume, seen_by_both  # noqa: E402

DISTANCE_M = 0.6
REPEATS = 7


def best(fn, repeats=REPEATS):
    """The fastest of ``repeats`` runs, in seconds, and the last result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    cameras, models, cam0_to_cam1 = manuals_pair()
    in_both, _origin, _forward = seen_by_both(cameras, cam0_to_cam1, DISTANCE_M)
    seconds, reference = best(lambda: monte_carlo_volume(in_both, MANUAL_BOX, 600_000), repeats=3)
    print(f"Monte Carlo, 600,000 points (OpenCV)   {seconds * 1e3:8.1f} ms   {reference * 1e3:.2f} litres")
    for rays in (64, 256):
        for mesh in (False, True):
            seconds, found = best(lambda: stereo_overlap.overlap(*models, cam0_to_cam1, DISTANCE_M, rays, mesh=mesh),
                                  repeats=REPEATS if rays <= 64 else 2)
            what = f"exact, {rays} rays, {'with mesh' if mesh else 'figures'}"
            print(f"{what:39s}{seconds * 1e3:8.1f} ms   {found.volume_m3 * 1e3:.2f} litres, near {found.near_m * 1e3:.1f} mm"
                  f"{f', {len(found.faces)} triangles' if mesh else ''}")


if __name__ == "__main__":
    main()
