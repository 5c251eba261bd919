"""Seconds per rendered camera image of a synthetic recording (``bin/calibration record``).

The manual's stereo rig (``examples/calibration.json``: kannala-brandt4, 1280 x 800) in front of
a 6 x 6 AprilGrid, a few frames of each setting, Cycles on the CPU; the first frame of a run
(which also makes each camera's ideal-camera layout and remap table) is reported apart from the
others (where the layout is reused). Run from the repository root:

    .venv/bin/python benchmarks/record.py [--frames 4] [--settings default quick bare 4:1.0]

A setting is ``default`` (the room and a real camera's image formation at their defaults),
``quick`` (``--quick``: the room, 1 sample, no blur, no noise), ``bare`` (the grey world, no
blur, no noise, 4 samples: what ``record`` rendered before the room) or SAMPLES:SUPERSAMPLE
(the grey world without blur or noise at those settings).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=4, help="frames per setting (default 4; each is 2 images)")
    parser.add_argument("--settings", nargs="+", default=["default", "quick", "bare"],
                        metavar="default|quick|bare|SAMPLES:SUPERSAMPLE")
    args = parser.parse_args()

    import blender_session

    _bpy, package = blender_session.start()
    recording = sys.modules[package.__name__ + ".blender.recording"] if package.__name__ + ".blender.recording" in sys.modules \
        else __import__(package.__name__ + ".blender.recording", fromlist=["record_file"])
    target_cli = package.blender.cli
    calibration = str(ROOT / "examples" / "calibration.json")
    print(f"{'setting':>9} {'first frame s':>13} {'next frames s':>13} {'frames':>6}  (stereo frames of 2 images)")
    with tempfile.TemporaryDirectory() as folder:
        target = os.path.join(folder, "aprilgrid.yaml")
        code = target_cli.cli_handler(["target", "aprilgrid", "--cols", "6", "--rows", "6", "--tag-size", "0.04",
                                       "-o", target])
        if code != 0:
            print("could not write the target", file=sys.stderr)
            return 1
        fps = 5.0
        for setting in args.settings:
            if setting == "default":
                options = {"room": True}
            elif setting == "quick":
                options = {"room": True, "quick": True}
            else:
                samples, supersample = ("4", "1.0") if setting == "bare" else setting.split(":")
                options = {"room": False, "samples": int(samples), "supersample": float(supersample),
                           "formation": recording.formation_options(0.0, 0.0, 0.0, 0.0)}
            out = os.path.join(folder, f"rec-{setting.replace(':', '-')}")
            stamps = []

            def progress(fraction, text, stamps=stamps):
                if text.startswith("frame "):
                    stamps.append(time.perf_counter())

            started = time.perf_counter()
            result = recording.record_file(calibration, target, out, length=args.frames / fps, fps=fps,
                                           progress=progress, **options)
            if not result.ok:
                print(json.dumps(result.to_json()), file=sys.stderr)
                return 1
            seconds = [b - a for a, b in zip([started] + stamps[:-1], stamps)]
            first = seconds[0] if seconds else float("nan")
            rest = seconds[1:]
            per_frame = sum(rest) / len(rest) if rest else float("nan")
            print(f"{setting:>9} {first:13.2f} {per_frame:13.2f} {len(seconds):6d}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
