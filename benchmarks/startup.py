"""Start-up: ``validate examples/calibration.json`` through the pip package's console script against
Blender's way (``bin/calibration``: the bpy module runs the extension), in the same run.

    make test-wheel                       # makes .venv-wheel-3.13 with the wheel installed
    .venv/bin/python benchmarks/startup.py [--runs 10] [--venv .venv-wheel-3.13]

Each way runs once untimed (the page cache), then ``--runs`` times, the two ways alternating so
that both see the same load; prints the median wall time and the median CPU time (user + system
of the process and its children) of each, their ratios, the machine, its cores and its load
(before and after).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "calibration.json"


def timed(command: list[str], env: dict) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one run, which must pass."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0 or not done.stdout.startswith("OK   "):
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stdout}{done.stderr}")
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{model}, {cores} cores (nproc), {platform.system()} {platform.release()}"


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--venv", type=Path, default=ROOT / ".venv-wheel-3.13",
                        help="a venv with the wheel installed (default .venv-wheel-3.13, made by make test-wheel)")
    parser.add_argument("--blender-python", type=Path, default=ROOT / ".venv" / "bin" / "python",
                        help="the Python of a Blender venv for bin/calibration (default .venv's)")
    args = parser.parse_args(argv)
    script = args.venv / "bin" / "camera-imu-calibration"
    if not script.exists():
        raise SystemExit(f"no {script}: run make test-wheel (it makes {args.venv.name} with the wheel installed)")
    if not args.blender_python.exists():
        raise SystemExit(f"no {args.blender_python}: run make venv")
    env = {k: v for k, v in os.environ.items() if k not in ("BLENDER_USER_RESOURCES", "PYTHONPATH")}
    env["PYTHON"] = str(args.blender_python)
    env["PATH"] = f"{script.parent}{os.pathsep}{env.get('PATH', '')}"
    ways = {"camera-imu-calibration": ["camera-imu-calibration", "validate", "examples/calibration.json"],
            "bin/calibration": ["bin/calibration", "validate", "examples/calibration.json"]}
    print(f"machine: {machine()}")
    print(f"load before: {load()} (1, 5, 15 min)")
    for command in ways.values():
        timed(command, env)  # the page cache
    times = {name: [] for name in ways}
    for _ in range(args.runs):
        for name, command in ways.items():
            times[name].append(timed(command, env))
    print(f"load after:  {load()}")
    medians = {name: (statistics.median(w for w, _c in runs), statistics.median(c for _w, c in runs))
               for name, runs in times.items()}
    for name, (wall, cpu) in medians.items():
        print(f"{name + ' validate examples/calibration.json':<58} median of {args.runs}: {wall:.3f} s wall, "
              f"{cpu:.3f} s CPU")
    (pip_wall, pip_cpu), (blender_wall, blender_cpu) = medians.values()
    print(f"bin/calibration / camera-imu-calibration: {blender_wall / pip_wall:.1f}x wall, "
          f"{blender_cpu / pip_cpu:.1f}x CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
