"""Batch throughput: 1000 calibration files validated and converted in one headless process.

    .venv/bin/python benchmarks/batch.py [--files 1000]

Makes N files (half calibration.json of several models, half Kalibr camchain YAML), then, in
one process with the add-on enabled in the bpy module (as ``bin/calibration`` runs), runs the
CLI handler's ``validate`` on all of them and ``convert`` (JSON -> Kalibr, Kalibr -> JSON), and
prints files per second. Then the worst hostile inputs found (each up to the 16 MiB input limit:
huge lists, many keys, long text, deep nesting, many cameras, aliases, in JSON and YAML) are
validated one by one and their times printed, the slowest first (``--worst-only``: only these).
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
    from addon.calibration.formats import kalibr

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


def worst_cases() -> dict[str, str]:
    """File name -> text of the slowest hostile inputs, each at most the input limit."""
    sys.path.insert(0, str(ROOT))
    from addon.calibration import files
    from addon.calibration.formats import kalibr

    room = files.MAX_INPUT_BYTES - 4000
    base = json.loads((ROOT / "examples" / "calibration.json").read_text())
    camchain = kalibr.write_kalibr(base)
    cam0 = camchain[camchain.index("cam0:"):camchain.index("cam1:")]

    def changed(change) -> str:
        doc = json.loads(json.dumps(base))
        change(doc)
        return json.dumps(doc)

    camera = json.dumps(base["cameras"][0])
    return {
        "rows-1198k.json": changed(lambda d: d["cameras"][0].update(imuToCamera=[[1, 0, 0, 0]] * (room // 14))),
        "coefficients-3.3M.json": changed(lambda d: d["cameras"][0].update(distortionCoefficients=[0.5] * (room // 5))),
        "unknown-numbers.json": changed(lambda d: d.update(extra=[0.123456] * (room // 10))),
        "unknown-lists.json": changed(lambda d: d.update(extra=[[]] * (room // 4))),
        "unknown-keys.json": changed(lambda d: d["cameras"][0].update({f"k{i}": 0 for i in range(room // 17)})),
        "long-string.json": changed(lambda d: d.update(note="\u00e9" * (room // 6))),
        "cameras-26k.json": changed(lambda d: d.update(cameras=[json.loads(camera)] * (room // (len(camera) + 20)))),
        "deep-lists.json": "[" * (room // 2) + "]" * (room // 2),
        "deep-objects.json": '{"a":' * (room // 6) + "1" + "}" * (room // 6),
        "rows-camchain.yaml": camchain + "extra: [" + "[1, 0, 0, 0], " * (room // 14) + "]\n",
        "keys-camchain.yaml": camchain + "".join(f"k{i}: 0\n" for i in range(room // 13)),
        "long-string-camchain.yaml": camchain + "note: " + "x" * room + "\n",
        "99k-numbers-camchain.yaml": camchain + "extra: [" + "0.123456, " * 99_000 + "]\n",
        "99k-strings-camchain.yaml": camchain + "extra: [" + ("x" * 160 + ", ") * 99_000 + "]\n",
        "2000-cameras-camchain.yaml": "".join(cam0.replace("cam0:", f"cam{i}:").replace("  T_cn_cnm1", "  #")
                                              for i in range(2000)),
        "bomb-camchain.yaml": camchain + "".join(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]\n" if i
                                                 else "l0: &l0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]\n" for i in range(9)),
        "bad-tag-bomb-camchain.yaml": "cam0:\n  camera_model: !!int 1.5\n" + "".join(
            f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]\n" if i else "l0: &l0 [0]\n" for i in range(9)),
        "deep-camchain.yaml": camchain + "deep: " + "[" * (room // 2) + "]" * (room // 2) + "\n",
    }


def time_worst_cases(folder: Path) -> None:
    from addon import batch

    rows = []
    for name, text in worst_cases().items():
        path = folder / name
        path.write_text(text)
        started, cpu = time.perf_counter(), time.process_time()
        result = batch.validate([str(path)])[0]
        seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
        outcome = "accepted" if result.ok else "refused: " + str(result.error.message)[:50]
        rows.append((seconds, cpu, name, path.stat().st_size / 2**20, outcome))
    print(f"\nworst cases, one file each (load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print(f"{'file':<30}{'MiB':>6}{'seconds':>9}{'cpu s':>7}  outcome")
    for seconds, cpu, name, size, outcome in sorted(rows, reverse=True):
        print(f"{name:<30}{size:>6.1f}{seconds:>9.2f}{cpu:>7.2f}  {outcome}")


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--files", type=int, default=1000)
    parser.add_argument("--worst-only", action="store_true", help="only the worst hostile inputs' times")
    args = parser.parse_args()
    if args.worst_only:
        with tempfile.TemporaryDirectory() as temp:
            time_worst_cases(Path(temp))
        return 0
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
            validate_code = package.blender.cli.cli_handler(["validate", str(folder)])
            validate = time.perf_counter() - started
            json_files = [str(p) for p in sorted(folder.glob("*.json"))]
            yaml_files = [str(p) for p in sorted(folder.glob("*.yaml"))]
            started = time.perf_counter()
            kalibr_code = package.blender.cli.cli_handler(["convert", *json_files, "-o", str(Path(temp) / "kalibr"), "--to", "kalibr"])
            json_code = package.blender.cli.cli_handler(["convert", *yaml_files, "-o", str(Path(temp) / "json"), "--to", "json"])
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
    with tempfile.TemporaryDirectory() as temp:
        time_worst_cases(Path(temp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
