"""Which frame the Spectacular AI SDK's ``Replay`` outputs poses in, with and without the
``vio_config.yaml`` key this project writes (``outputCameraPose``) and an ``imuToOutput``.

Runs in the SDK's own venv (the extension never imports the SDK), on a recording folder in the
SDK's layout (``data.jsonl``, ``data.mkv``, ``calibration.json``), e.g. a tiny one:

    bin/calibration record RIG.json --target GRID.yaml -o /tmp/rec --length 2 --fps 10 --samples 2
    SDK_VENV/bin/python benchmarks/vio_config_check.py /tmp/rec

For every case the recording is copied (its data linked) with that ``calibration.json`` and
``vio_config.yaml``, replayed, and each output's ``pose`` compared with the frames it could be in,
all derived from the same output's ``getCameraPose(0)`` (so the VIO's own error does not enter):
the camera's (``camToWorld``), the IMU's (``camToWorld . imuToCamera``) and the output frame's
(``camToWorld . imuToCamera . inverse(imuToOutput)``). Prints one line per case (``--json``: one
JSON document) naming the frame that matches to 1e-6.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

import numpy as np

#: a front-facing FRD frame that is neither the IMU's nor the camera's (turned and moved)
_TURN = np.array([[0.0, 0.0, 1.0, 0.05], [1.0, 0.0, 0.0, -0.02], [0.0, 1.0, 0.0, 0.03], [0.0, 0.0, 0.0, 1.0]])

CASES = (  # (name, imuToOutput?, vio_config.yaml text or None, ignoreFolderConfiguration)
    ("no imuToOutput, no vio_config.yaml", False, None, False),
    ("no imuToOutput, outputCameraPose: true", False, "outputCameraPose: true\n", False),
    ("no imuToOutput, outputCameraPose: false", False, "outputCameraPose: false\n", False),
    ("imuToOutput, no vio_config.yaml", True, None, False),
    ("imuToOutput, outputCameraPose: true", True, "outputCameraPose: true\n", False),
    ("imuToOutput, outputCameraPose: false", True, "outputCameraPose: false\n", False),
    ("imuToOutput, outputCameraPose: true, ignoreFolderConfiguration", True, "outputCameraPose: true\n", True),
    ("no imuToOutput, outputCameraPose: true, ignoreFolderConfiguration", False, "outputCameraPose: true\n", True),
)


def run_case(recording: str, work: str, with_output: bool, vio_config: str | None, ignore: bool) -> dict:
    import spectacularAI

    os.makedirs(work)
    for name in os.listdir(recording):
        if name not in ("calibration.json", "vio_config.yaml"):
            os.symlink(os.path.abspath(os.path.join(recording, name)), os.path.join(work, name))
    with open(os.path.join(recording, "calibration.json")) as handle:
        calibration = json.load(handle)
    calibration.pop("imuToOutput", None)
    imu_to_camera = np.array(calibration["cameras"][0]["imuToCamera"], dtype=np.float64)
    imu_to_output = _TURN @ imu_to_camera if with_output else np.eye(4)
    if with_output:
        calibration["imuToOutput"] = imu_to_output.tolist()
    with open(os.path.join(work, "calibration.json"), "w") as handle:
        json.dump(calibration, handle)
    if vio_config is not None:
        with open(os.path.join(work, "vio_config.yaml"), "w") as handle:
            handle.write(vio_config)
    errors = {"camera": [], "imu": [], "imuToOutput": []}

    def on_output(output):
        pose = np.array(output.pose.asMatrix())
        camera_to_world = np.array(output.getCameraPose(0).getCameraToWorldMatrix())
        imu_to_world = camera_to_world @ imu_to_camera
        for name, frame in (("camera", camera_to_world), ("imu", imu_to_world),
                            ("imuToOutput", imu_to_world @ np.linalg.inv(imu_to_output))):
            errors[name].append(float(np.abs(pose - frame).max()))

    replay = spectacularAI.Replay(work, ignoreFolderConfiguration=ignore,
                                  configuration={"useStereo": len(calibration["cameras"]) > 1})
    replay.setOutputCallback(on_output)
    replay.setPlaybackSpeed(-1)
    replay.runReplay()
    worst = {name: max(values) if values else None for name, values in errors.items()}
    matches = [name for name, value in worst.items() if value is not None and value < 1e-6]
    return {"outputs": len(errors["camera"]), "worst_difference": worst, "matches": matches}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording", help="a recording folder in the SDK's layout (data.jsonl, data.mkv, calibration.json)")
    parser.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = parser.parse_args()
    import spectacularAI

    results = []
    with tempfile.TemporaryDirectory() as scratch:
        for number, (name, with_output, vio_config, ignore) in enumerate(CASES):
            result = run_case(args.recording, os.path.join(scratch, str(number)), with_output, vio_config, ignore)
            results.append({"case": name, **result})
            if not args.json:
                print(f"{name}: {', '.join(result['matches']) or 'no frame'} ({result['outputs']} outputs)",
                      file=sys.stdout, flush=True)
    if args.json:
        print(json.dumps({"sdk": getattr(spectacularAI, "__version__", None), "cases": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
