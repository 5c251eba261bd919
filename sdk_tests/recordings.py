"""The synthetic recordings that the Spectacular AI SDK checks (``make test-sdk``), and their render.

One place for what is recorded: the rigs, their options and the SDK's camera model for each.
The checks (``test_*.py`` here, in the SDK's venv) read the same list; the render runs in the
main venv, through ``bin/calibration record`` (Blender as a module):

    .venv/bin/python sdk_tests/recordings.py out/sdk

A folder already recorded with the same options and input files is kept (``record`` skips the
frames on disk); one recorded otherwise is made anew. A change of the renderer is not seen:
remove the folder (CI starts from none).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RIGS = Path(__file__).resolve().parent / "rigs"

# The SDK's AprilGrid (`--pattern_type aprilgrid-6x6`) is Kalibr's with tagSpacing 0.3; only the
# tag's edge is asked for (`--tag_size`), so the target YAML says 0.3 and the same tagSize.
TARGET = RIGS / "aprilgrid-6x6.yaml"
PATTERN = "aprilgrid-6x6"
IMU_NOISE = RIGS / "imu.yaml"


@dataclass(frozen=True)
class Recording:
    name: str
    rig: Path
    cam_model: str  # sai-cli calibrate --cam_model
    json_model: str  # what that model writes as calibration.json's "model"
    seed: int
    length: float = 15.0
    fps: float = 30.0  # the target moves at most 12.2 / 13.5 px a frame (the SDK's VIO tracks both), and 450 frames fill the buckets
    time_offset: float = 0.007  # frame stamps = true exposure midpoints + this, in the IMU's clock
    samples: int = 1  # the target is an emissive plane: one Cycles sample renders it noise-free
    # the room (record's default); sensor noise as the defaults make it, but no motion blur: its
    # sub-frame renders would triple the time, and the checks pass without it
    extra: tuple[str, ...] = field(default=("--quick", "--read-noise", "1", "--gain", "0.1"))

    def record_arguments(self, folder: Path) -> list[str]:
        return [str(self.rig), "--target", str(TARGET), "-o", str(folder), "--length", f"{self.length:g}",
                "--fps", f"{self.fps:g}", "--imu-rate", "500", "--seed", str(self.seed),
                "--imu-noise", str(IMU_NOISE), "--time-offset", f"{self.time_offset:g}",
                "--samples", str(self.samples), *self.extra]


RECORDINGS = (
    # the manual's stereo rig at half its resolution (640 x 400)
    Recording("kb4", ROOT / "examples" / "recording-rig.json", "kb4", "kannala-brandt4", seed=0),
    # a Brown-Conrady stereo rig (k1, k2, p1, p2, k3; 640 x 400, 97 degrees across, a ray for every pixel), the manual's extrinsics
    # calibrated as pinhole-radtan6 (k1, k2, p1, p2, k3, k4: the rig's five and one rational term):
    # pinhole-radtan8's rational denominator, free in k4-k6, put a pole at 55.3 degrees off axis on
    # this recording, inside the image's corner (55.7 degrees), while radtan6 is within 0.3 px everywhere
    Recording("brown-conrady", RIGS / "brown-conrady.json", "pinhole-radtan6", "brown-conrady", seed=1),
)


def tag_size() -> float:
    """The target's tagSize (m), for sai-cli's --tag_size."""
    for line in TARGET.read_text().splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "tagSize":
            return float(value.split("#")[0])
    raise ValueError(f"{TARGET}: no tagSize")


def render(recording: Recording, folder: Path) -> dict:
    """Records ``recording`` into ``folder`` (kept when its options are the same) and returns
    ``record --json``'s entry for it."""
    stamp = folder / "sdk-test-options.json"
    options = recording.record_arguments(folder)
    inputs = {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in (recording.rig, TARGET, IMU_NOISE)}
    made = {"options": options, "inputs": inputs}
    if folder.exists() and (not stamp.exists() or json.loads(stamp.read_text()) != made):
        shutil.rmtree(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stamp.write_text(json.dumps(made))
    started = time.perf_counter()
    log = folder / "record.log"  # Blender's render lines and record's progress
    with open(log, "w", encoding="utf-8") as stderr:
        done = subprocess.run([str(ROOT / "bin" / "calibration"), "record", *options, "--json"],
                              stdout=subprocess.PIPE, stderr=stderr, text=True)
    if done.returncode != 0:
        tail = "".join(log.read_text(errors="replace").splitlines(keepends=True)[-15:])
        raise SystemExit(f"{tail}recording {recording.name} failed (exit {done.returncode}): see {log}")
    entry = json.loads(done.stdout)["files"][0]
    print(f"{recording.name}: {entry['frames']} frames, {entry['rendered']} rendered, "
          f"{time.perf_counter() - started:.0f} s", flush=True)
    return entry


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("output", type=Path, help="the folder of the recordings (one sub-folder each)")
    parser.add_argument("--only", nargs="*", help="record these only (names: %s)" % ", ".join(r.name for r in RECORDINGS))
    args = parser.parse_args()
    for recording in RECORDINGS:
        if not args.only or recording.name in args.only:
            render(recording, args.output / recording.name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
