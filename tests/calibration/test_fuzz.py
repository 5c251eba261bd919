"""No input makes a reader crash, hang or grow quadratically: each is refused with a
``CalibrationError`` naming the file and the field, or accepted and round-trips.

A seeded fuzz run (tests/fuzzing.py) over mutated calibration.json and YAML files, and the
hostile inputs found so far as fixed cases."""

from __future__ import annotations

import json
import os
import time
from collections import Counter

import numpy as np
import pytest

import fuzzing
from addon.calibration import document, json_text, files
from addon.errors import CalibrationError
from addon.calibration.formats import kalibr, opencv_stereo, ros_camera_info
from samples import EXAMPLE, example

DATA = fuzzing.DATA


def test_seeded_fuzz_run_finds_no_crash_hang_or_mismatch():
    report = fuzzing.run(json_count=2500, yaml_count=1500, seed=20261213, time_limit=5.0)
    assert report.inputs >= 4000
    assert report.crashes == [], report.crashes[:5]
    assert report.slow == [], report.slow[:5]
    assert report.mismatches == [], report.mismatches[:5]
    assert report.unexpected_messages == []
    # the mutations reach both outcomes
    assert report.accepted > 100 and report.refused > 2000
    # the combined YAML classes (a bad value or a key twice beside a cycle, a bomb or another key
    # twice), in block and flow style, and the flow-style seeds as they are
    for kind in ("yaml-combined", "yaml-combined-flow", "yaml-seed-flow", "yaml-text-flow"):
        assert report.kinds.get(kind, 0) >= 20, report.kinds


def _with(path, value):
    doc = example()
    target = doc
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return json.dumps(doc)


def _text_with(old, new):
    text = EXAMPLE.read_text()
    assert old in text
    return text.replace(old, new, 1)


JSON_CASES = [
    # (text, JSON path, message)
    (_text_with("689.9600212721717", "1" + "0" * 309), "cameras[0].focalLengthX", "beyond the range of a double"),
    (_text_with("1280", "1" + "0" * 308), "cameras[0].imageWidth", "a whole number of 309 digits: pixels is more than Blender"),
    (_text_with("1280", "9" * 5000), "cameras[0].imageWidth", "5000 digits"),
    (_text_with("689.9600212721717", "NaN"), "cameras[0].focalLengthX", "NaN is not a JSON number"),
    (_text_with("689.9600212721717", "-Infinity"), "cameras[0].focalLengthX", "-Infinity is not a JSON number"),
    (_text_with("689.9600212721717", "1e400"), "cameras[0].focalLengthX", "beyond the range of a double"),
    (_text_with('"model": "kannala-brandt4",', '"model": "kannala-brandt4", "model": "omnidir",'), "cameras[0]", "'model' appears twice"),
    (_with(["note"], "\ud800"), "note", "lone surrogate \\ud800"),
    (_with(["cameras", 1, "serial"], {"\udfff": 1}), "cameras[1].serial", "lone surrogate \\udfff"),
    (_with(["deep"], json.loads("[" * 200 + "]" * 200)), "deep" + "[0]" * 63, "nested more than 64 levels"),
    ("[" * 100000 + "]" * 100000, None, "nested more than 64 levels deep (line 1 column 65)"),
    ('{"cameras": ' + '{"a": ' * 5000 + "1" + "}" * 5001, None, "nested more than 64 levels"),
    (_with(["cameras", 0, "imageWidth"], 2**31), "cameras[0].imageWidth", "at most 65536"),
    (_with(["cameras", 0, "imageHeight"], 65537), "cameras[0].imageHeight", "at most 65536"),
]


@pytest.mark.parametrize("text, path, message", JSON_CASES, ids=[f"json{i}" for i in range(len(JSON_CASES))])
def test_hostile_json_is_refused_with_file_and_field(text, path, message, tmp_path):
    source = tmp_path / "hostile.json"
    source.write_text(text, encoding="utf-8", errors="surrogatepass")
    with pytest.raises(CalibrationError) as caught:
        document.load(source)
    err = caught.value
    assert err.file == "hostile.json"
    assert message in err.message
    if path is not None:
        assert err.path == path


KALIBR = (DATA / "euroc_kalibr_imucam_chain_openvins.yaml").read_text()
#: aliases of aliases that stand for 10**9 values
BOMB = "".join(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]\n" if i else "l0: &l0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]\n"
               for i in range(10))

YAML_CASES = [
    (kalibr.read_kalibr, KALIBR.replace("  resolution: [752, 480]", "  resolution: [!!int 1.5, 480]", 1), "cam0.resolution[0]", "cannot read '1.5' as !!int"),
    (kalibr.read_kalibr, KALIBR.replace("cam1:", "flag: !!bool maybe\ncam1:", 1), "flag", "cannot read 'maybe' as !!bool"),
    (kalibr.read_kalibr, KALIBR.replace("cam1:", "when: !!timestamp 2001-13-45\ncam1:", 1), "when", "as !!timestamp"),
    (kalibr.read_kalibr, KALIBR.replace("cam1:", "blob: !!binary 'a'\ncam1:", 1), "blob", "failed to decode base64"),
    (kalibr.read_kalibr, KALIBR.replace("  resolution: [752, 480]", "  resolution: [" + "7" * 5000 + ", 480]", 1), "cam0.resolution[0]", None),
    (kalibr.read_kalibr, KALIBR.replace("  resolution: [752, 480]", "  resolution: [" + "7" * 400 + ", 480]", 1), "cam0.resolution[0]", "beyond the range"),
    (kalibr.read_kalibr, KALIBR.replace("cam1:", "cam01:", 1), "cam01", "not a camera key"),
    (kalibr.read_kalibr, KALIBR.replace("cam1:", "cam\u0661:", 1), "cam\u0661", "ASCII digits"),
    (kalibr.read_kalibr, KALIBR + "loop: &a [*a]\n", None, "a cycle"),
    (kalibr.read_kalibr, KALIBR + "deep: " + "[" * 60000 + "]" * 60000 + "\n", None, "nest"),
    (kalibr.read_kalibr, KALIBR + "".join(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]\n" if i else "l0: &l0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]\n" for i in range(7)), None, "more than 100000 values"),
    (kalibr.read_kalibr, KALIBR.replace("  resolution: [752, 480]", "  resolution: [2147483648, 480]", 1), "cam0.resolution[0]", "at most 65536"),
    # a value that cannot be made, or a key twice, beside a cycle or a bomb: the YAML path of the
    # error is searched in the alias graph, once per node (it looped or took 10**9 steps)
    (kalibr.read_kalibr, "cam0:\n  camera_model: !!int 1.5\nloop: &L [*L]\n", "cam0.camera_model", "cannot read '1.5' as !!int"),
    (kalibr.read_kalibr, "cam0:\n  camera_model: pinhole\n  camera_model: pinhole\nloop: &L [*L]\n", "cam0.camera_model", "duplicate key 'camera_model'"),
    (kalibr.read_kalibr, "cam0:\n  camera_model: !!int 1.5\n" + BOMB, "cam0.camera_model", "cannot read '1.5' as !!int"),
    (kalibr.read_kalibr, "l0: &l0 [0, !!int 1.5]\n" + BOMB[BOMB.index("\n") + 1:], "l0[1]", "cannot read '1.5' as !!int"),
    (kalibr.read_kalibr, KALIBR + "odd: !!pairs [a: &x [*x]]\n", None, "a cycle"),
    (opencv_stereo.read_opencv_stereo, "K1: !!opencv-matrix {rows: 1, cols: 1, dt: d, data: &a [*a]}\n", None, "recursive"),
    (ros_camera_info.read_ros_camera_info, (DATA / "euroc_cam0_camera_info.yaml").read_text().replace("image_width: 752", "image_width: .nan"), "image_width", None),
    (opencv_stereo.read_opencv_stereo, (DATA / "euroc_stereo_opencv.yaml").read_text() + "extra: \"\\ud800\"\n", None, "invalid Unicode"),
]


@pytest.mark.parametrize("reader, text, path, message", YAML_CASES, ids=[f"yaml{i}" for i in range(len(YAML_CASES))])
def test_hostile_yaml_is_refused_with_file_and_field(reader, text, path, message, tmp_path):
    source = tmp_path / "hostile.yaml"
    source.write_text(text)
    with pytest.raises(CalibrationError) as caught, fuzzing.time_limit(5):
        reader(source)
    err = caught.value
    assert err.file == "hostile.yaml", str(err)
    if message is not None:
        assert message in err.message, str(err)
    if path is not None:
        assert err.path == path, str(err)


@pytest.mark.parametrize("reader", [document.load, kalibr.load, ros_camera_info.load, opencv_stereo.load])
def test_files_that_are_not_regular_or_too_big_are_refused_unread(reader, tmp_path, monkeypatch):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)  # reading it would block forever
    for path, kind in ((fifo, "a FIFO"), ("/dev/zero", "a character device"), (tmp_path, "a folder")):
        with pytest.raises(CalibrationError, match=f"not a regular file \\({kind}\\)"):
            reader(path)
    big = tmp_path / "big.yaml"
    big.write_bytes(b" " * 2000)
    monkeypatch.setattr(files, "MAX_INPUT_BYTES", 1000)
    with pytest.raises(CalibrationError, match="2000 bytes, over the input limit of 1000 bytes") as caught:
        reader(big)
    assert caught.value.file == "big.yaml"


def test_many_unknown_fields_and_cameras_stay_linear():
    doc = example()
    for i in range(100_000):
        doc[f"unknown{i}"] = i
    started = time.perf_counter()
    text = json_text.dumps(document.loads(json.dumps(doc)))
    assert time.perf_counter() - started < 10  # was 52 s (quadratic key ordering)
    assert document.same_values(json.loads(text), doc)
    many = example()
    many["cameras"] = many["cameras"] * 1500
    written = kalibr.write_kalibr(many)
    assert len(written) < 4_000_000  # cam_overlaps only for the stereo pair: 54 MB before
    assert "cam_overlaps: [1]" in written and "cam_overlaps: [0]" in written and "cam_overlaps: []" in written


EXTREME = [1e308, -1e308, 5e-324, 1e-300, 1e300, -0.0, 0.0, 1e20, 4, 65536, 3, 1, 2**53, -1e20, 0.5, 1e-3]
INTRINSIC_FIELDS = ["imageWidth", "imageHeight", "focalLengthX", "focalLengthY", "principalPointX", "principalPointY"]


def test_extreme_values_import_and_export_exactly_or_are_refused_unchanged(bpy_scene, tmp_path):
    """Values the document accepts but a Blender camera or transform cannot hold (a pixel
    aspect of 1e300, a principal point far off the image, a translation of 1e20 m) are refused
    by the import with the field named and the scene unchanged; the others round-trip."""
    import random

    from blender_helpers import data_snapshot

    rng = random.Random(11)
    imported = refused = 0
    for i in range(150):
        doc = example()
        for _ in range(rng.randint(1, 3)):
            camera = doc["cameras"][rng.randrange(2)]
            key = rng.choice(INTRINSIC_FIELDS + ["distortionCoefficients", "imuToCamera"])
            if key == "distortionCoefficients":
                camera[key] = [rng.choice(EXTREME) for _ in camera[key]]
            elif key == "imuToCamera":
                camera[key][rng.randrange(3)][3] = rng.choice(EXTREME)
            else:
                camera[key] = rng.choice(EXTREME)
        try:
            document.loads(json.dumps(doc))
        except CalibrationError:
            continue
        source = tmp_path / f"extreme{i}.json"
        source.write_text(json.dumps(doc))
        bpy_scene.ops.wm.read_homefile(use_empty=True)
        before = data_snapshot(bpy_scene)
        try:
            result = bpy_scene.ops.import_scene.calibration_json(filepath=str(source))
        except RuntimeError as err:  # the operator reported an error
            assert "(nothing imported)" in str(err) and f"extreme{i}.json: cameras[" in str(err), str(err)
            assert "Traceback" not in str(err)
            assert data_snapshot(bpy_scene) == before
            refused += 1
            continue
        assert result == {"FINISHED"}
        out = tmp_path / f"out{i}.json"
        assert bpy_scene.ops.export_scene.calibration_json(filepath=str(out)) == {"FINISHED"}
        assert document.same_values(json.loads(out.read_text()), doc)
        imported += 1
    assert imported > 20 and refused > 20, (imported, refused)


#: EXTREME, the float64 limits of the document (a coefficient of 1e150, an xi below 2^53) and
#: moderate values a lens could have; each coefficient is one of these or moderate at random
COEFFICIENT_VALUES = EXTREME + [1e150, -1e150, 2**53 - 1, -1, -0.5, 1e-8, 100]
SMALL = 64, 40  # each camera of the extreme documents at this size, so the seconds go to the lenses
SEED, COUNT, REPORTS = 20261224, 45, 2


def _extreme_lenses(rng) -> dict:
    """The manual's example at 64x40 with a random model and extreme coefficients per camera."""
    doc = example()
    for camera in doc["cameras"]:
        scale = SMALL[0] / camera["imageWidth"]
        camera.update(imageWidth=SMALL[0], imageHeight=SMALL[1])
        for key in ("focalLengthX", "focalLengthY", "principalPointX", "principalPointY"):
            camera[key] *= scale
        model = rng.choice(sorted(document.MODEL_COEFFICIENT_COUNTS))
        count = rng.choice(document.MODEL_COEFFICIENT_COUNTS[model])
        camera["model"] = model
        camera["distortionCoefficients"] = [rng.choice(COEFFICIENT_VALUES) if rng.random() < 0.5
                                            else rng.uniform(-1.0, 1.0) * rng.choice([1e-3, 0.1, 1.0])
                                            for _ in range(count)]
    return doc


def _works_or_names_the_field(work, done: Counter, what: str) -> None:
    """``work()``, or a ``CalibrationError`` naming the field it cannot do (a principal point
    with no ray, a pair with nothing to rectify): nothing else."""
    try:
        work()
    except CalibrationError as err:
        assert err.path, str(err)
        done[what + " refused"] += 1
    else:
        done[what] += 1


def test_extreme_coefficients_make_working_lenses_or_are_refused_naming_the_coefficient():
    """Distortion coefficients of every model that are finite but far from any lens (1e308,
    5e-324, 2^53, 1e20, the limits 1e150 and 2^53 - 1): the document refuses each at the
    coefficient, and the camera model refuses it the same (validate and the Blender import read
    only the document: a file it accepts makes a lens), or every lens works: the field-of-view
    outline, unit rays or NaN, the undistortion table, the pair's rectification, the report's
    numbers and page (of the first few pairs: a strange lens's report takes up to 3 s). No
    warning (numpy's overflow warnings are errors here), no exception but a CalibrationError
    naming the field. Seeded; 4 to 6 s on this project's 2-core machine at load 4."""
    import random
    import re
    import warnings

    from addon.lenses import field_of_view
    from addon.lenses.camera_models import camera_model_from_json
    from addon.review import rectification, stereo_check
    from addon.review.report import page

    rng = random.Random(SEED)
    built, refused, done = Counter(), Counter(), Counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(COUNT):
            doc = _extreme_lenses(rng)
            try:
                calibration = document.loads(json.dumps(doc))
            except CalibrationError as err:
                found = re.fullmatch(r"cameras\[(\d)\]\.distortionCoefficients\[\d+\]", err.path or "")
                assert found and "got " in err.message, str(err)
                camera = doc["cameras"][int(found[1])]
                with pytest.raises(CalibrationError) as by_the_model:
                    camera_model_from_json(camera, f"cameras[{found[1]}]")
                assert (by_the_model.value.path, by_the_model.value.message) == (err.path, err.message)
                refused[camera["model"]] += 1
                continue
            for index, camera in enumerate(calibration.cameras):
                path = f"cameras[{index}]"
                model = camera_model_from_json(camera.to_json(), path)
                built[camera.model] += 1
                rays = model.unproject(model.pixel_grid()[::7])
                seen = np.isfinite(rays[:, 0])
                assert np.isnan(rays[~seen]).all() and np.abs(np.linalg.norm(rays[seen], axis=1) - 1.0).max(initial=0) < 1e-9
                _works_or_names_the_field(lambda: field_of_view.outline(model, 16, path), done, "outline")
                _works_or_names_the_field(lambda: stereo_check.undistort_map(camera, path), done, "undistort")
            _works_or_names_the_field(lambda: rectification.stereo_rectify(calibration, size=(32, 20)), done, "rectify")
            if done["report"] + done["report refused"] < REPORTS:
                _works_or_names_the_field(lambda: page.make(calibration, source="extreme.json", command="report"),
                                          done, "report")
    # both outcomes: every model built, most refused too (seeded: 22 lenses built, 34 documents refused)
    models = set(document.MODEL_COEFFICIENT_COUNTS)
    assert set(built) == models and len(refused) >= 5 and sum(refused.values()) > 20, (built, refused)
    assert done["outline"] > 15 and done["undistort"] > 15 and done["rectify"] >= 3 and done["report"] >= 1, done


def test_extreme_coefficients_import_into_blender_or_are_refused_naming_the_field(bpy_scene, tmp_path):
    """The Blender import of the same documents: one the document refuses is refused by the
    import naming the coefficient (or, for a lens a Blender camera cannot show, the field), the
    scene unchanged; the others import, the locked pair's stereo overlap (the handler after the
    import) and each camera's field of view are made, and numpy prints no warning on the
    console (recorded here)."""
    import random
    import re
    import warnings

    from blender_helpers import data_snapshot

    rng = random.Random(SEED)
    outcomes = Counter()
    for i in range(40):
        source = tmp_path / f"lens{i}.json"
        source.write_text(json.dumps(_extreme_lenses(rng)))
        bpy_scene.ops.wm.read_homefile(use_empty=True)
        before = data_snapshot(bpy_scene)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                bpy_scene.ops.import_scene.calibration_json(filepath=str(source))
            except RuntimeError as err:  # the operator reported an error
                assert re.search(rf"lens{i}\.json: cameras\[\d\]\.(distortionCoefficients\[\d+\]|focalLength|principalPoint)"
                                 r".* \(nothing imported\)", str(err)), str(err)
                assert "Traceback" not in str(err) and data_snapshot(bpy_scene) == before
                outcomes["refused"] += 1
            else:
                bpy_scene.context.view_layer.update()
                imu = bpy_scene.context.view_layer.objects.active
                overlap = json.loads(imu.get("calibration_overlap", "{}"))
                assert not overlap.get("error", "").startswith("cannot compute it"), overlap
                try:
                    bpy_scene.ops.calibration.show_field_of_view(count=16)
                    outcomes["imported"] += 1
                except RuntimeError as err:  # a CalibrationError: a camera with no outline
                    assert re.match(r"Error: cam\d: ", str(err)) and "internal error" not in str(err), str(err)
                    outcomes["imported, no outline"] += 1
        assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]
    assert outcomes["refused"] > 20 and outcomes["imported"] > 5, outcomes  # seeded: 30 refused, 10 imported


def _sixteen_mib(prefix: str, unit: str, suffix: str) -> str:
    return prefix + unit * ((files.MAX_INPUT_BYTES - len(prefix) - len(suffix)) // len(unit)) + suffix


HUGE = [
    # (file name, text, field, message): structural nonsense at the 16 MiB input limit
    ("rows.json", None, "cameras[0].imuToCamera", "has 1198"),
    ("coefficients.json", None, "cameras[0].distortionCoefficients", "takes 4 coefficients, not 33"),
    ("rows-camchain.yaml", _sixteen_mib(KALIBR + "extra: [", "[1, 0, 0, 0], ", "]\n"), None, "more than 100000 values"),
    ("keys-camchain.yaml", _sixteen_mib(KALIBR, "k: 0\n", ""), None, "more than 100000 values"),
]


@pytest.mark.parametrize("name, text, path, message", HUGE, ids=[case[0] for case in HUGE])
def test_huge_structural_nonsense_is_refused_naming_what_is_wrong(name, text, path, message, tmp_path):
    """A 16 MiB calibration with a million-row matrix took 5.5 s to refuse (and YAML minutes):
    shapes are checked before elements, the JSON C scanner reads what needs no hook, YAML values
    are counted from libyaml's events before anything is built. How fast is the benchmark's
    (``benchmarks/batch.py --worst-only``; the README has its figures); here only a hang guard."""
    if name == "rows.json":
        text = _text_with('"imuToCamera": [', '"imuToCamera": [' + "[1, 0, 0, 0], " * 1_198_000)
    elif name == "coefficients.json":
        text = _text_with('"distortionCoefficients": [', '"distortionCoefficients": [' + "0.5, " * 3_300_000)
    source = tmp_path / name
    source.write_text(text)
    assert source.stat().st_size <= files.MAX_INPUT_BYTES
    from addon import batch

    with pytest.raises(CalibrationError) as caught, fuzzing.time_limit(60):
        batch.load_any(source)
    assert message in caught.value.message and caught.value.path == path, str(caught.value)
