"""Batch throughput: 1000 calibration files validated and converted in one headless process.

    .venv/bin/python benchmarks/batch.py [--files 1000]

Makes N files (half calibration.json of several models, half Kalibr camchain YAML), then, in
one process with the add-on enabled in the bpy module (as ``bin/calibration`` runs), runs the
CLI handler's ``validate`` on all of them and ``convert`` (JSON -> Kalibr, Kalibr -> JSON), and
prints files per second.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from samples import model_document  # noqa: E402

KALIBR_MODELS = [("pinhole", 0), ("brown-conrady", 4), ("kannala-brandt4", 4), ("omnidir", 6)]


def make_files(folder: Path, count: int) -> None:
    sys.path.insert(0, str(ROOT))
    from addon.formats import kalibr

    for i in range(count):
        model, n = KALIBR_MODELS[i % len(KALIBR_MODELS)]
        doc = model_document(model, n)
        for camera in doc["cameras"]:
            camera["focalLengthX"] += i * 1e-3
        if i % 2:
            doc.pop("imuToOutput")
            doc.pop("deviceModel")
            for camera in doc["cameras"]:
                camera.pop("serialNumber")
            (folder / f"rig{i:04d}-camchain.yaml").write_text(kalibr.write_kalibr(doc))
        else:
            (folder / f"rig{i:04d}.json").write_text(json.dumps(doc, indent=2))


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--files", type=int, default=1000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as temp:
        folder = Path(temp) / "in"
        folder.mkdir()
        make_files(folder, args.files)
        # one headless process: the add-on enabled in the bpy module, as bin/calibration runs it
        started = time.perf_counter()
        sys.path.insert(0, str(ROOT / "tools"))
        import blender_session

        _bpy, package = blender_session.start()
        startup = time.perf_counter() - started
        quiet = io.StringIO()
        with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
            started = time.perf_counter()
            validate_code = package.cli.cli_handler(["validate", str(folder)])
            validate = time.perf_counter() - started
            json_files = [str(p) for p in sorted(folder.glob("*.json"))]
            yaml_files = [str(p) for p in sorted(folder.glob("*.yaml"))]
            started = time.perf_counter()
            kalibr_code = package.cli.cli_handler(["convert", *json_files, "-o", str(Path(temp) / "kalibr"), "--to", "kalibr"])
            json_code = package.cli.cli_handler(["convert", *yaml_files, "-o", str(Path(temp) / "json"), "--to", "json"])
            convert = time.perf_counter() - started
        if validate_code or kalibr_code or json_code:
            print(quiet.getvalue()[-3000:])
            raise SystemExit("a file failed")
        written = len(list((Path(temp) / "kalibr").iterdir())) + len(list((Path(temp) / "json").iterdir()))
        assert written == args.files, written
    total = startup + validate + convert
    n = args.files
    print(f"{n} files ({n - n // 2} calibration.json, {n // 2} Kalibr camchain), one process, {os.cpu_count()} cores")
    print(f"{'step':<36}{'seconds':>9}{'files/s':>9}")
    print(f"{'start-up (bpy + add-on)':<36}{startup:>9.2f}")
    print(f"{'validate':<36}{validate:>9.2f}{n / validate:>9.0f}")
    print(f"{'convert (JSON->Kalibr, Kalibr->JSON)':<36}{convert:>9.2f}{n / convert:>9.0f}")
    print(f"{'validate + convert':<36}{validate + convert:>9.2f}{n / (validate + convert):>9.0f}")
    print(f"{'all, with start-up':<36}{total:>9.2f}{n / total:>9.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
