"""The calibration document: lossless round trips, deterministic writing, every rejection."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from addon.calibration import document, json_text
from addon.errors import CalibrationError
from samples import EXAMPLE, MODELS, example, model_document, mutated, rigid_list, same_bits


def test_manual_example_round_trip_is_bit_for_bit(tmp_path):
    calibration = document.load(EXAMPLE)
    out = tmp_path / "out.json"
    json_text.dump(calibration, out)
    assert same_bits(json.loads(out.read_text()), example())
    # the manual's -0.0 keeps its sign
    assert str(json.loads(out.read_text())["imuToOutput"][0][3]) == "-0.0"


@pytest.mark.parametrize("model,count", MODELS)
def test_every_model_round_trips(tmp_path, model, count):
    source = model_document(model, count)
    path = tmp_path / "in.json"
    path.write_text(json.dumps(source))
    calibration = document.load(path)
    assert [len(c.distortion_coefficients) for c in calibration.cameras] == [count, count]
    out = tmp_path / "out.json"
    json_text.dump(calibration, out)
    assert same_bits(json.loads(out.read_text()), source)
    # unknown fields survive at the top level and per camera, in place
    assert json.loads(out.read_text())["deviceModel"]["tags"] == ["a", "b"]
    assert list(json.loads(out.read_text())["cameras"][0])[-1] == "serialNumber"


def test_integers_and_awkward_floats_keep_type_and_bits(tmp_path):
    doc = example()
    camera = doc["cameras"][0]
    camera["focalLengthX"] = 700
    camera["principalPointX"] = 5e-324
    camera["principalPointY"] = 0.1 + 0.2
    camera["distortionCoefficients"] = [1e-300, -2.2250738585072014e-308, 123456789.12345679, 0.0]
    text = json.dumps(doc).replace('"focalLengthY": 689.7791814512566', '"focalLengthY": 6.897791814512566e2')
    calibration = document.loads(text, file="x.json")
    again = json.loads(json_text.dumps(calibration))
    assert same_bits(again, json.loads(text))
    assert again["cameras"][0]["focalLengthX"] == 700 and isinstance(again["cameras"][0]["focalLengthX"], int)


def test_writing_is_deterministic_and_readable():
    calibration = document.load(EXAMPLE)
    first = json_text.dumps(calibration)
    assert first == json_text.dumps(document.loads(first))
    # matrix rows on one line each, like the manual
    assert '      [0.0, 0.0, 0.0, 1.0]' in first
    assert first.endswith("}\n")


def test_new_fields_are_added_in_canonical_order():
    calibration = document.load(EXAMPLE)
    first = calibration.cameras[0]
    bare = document.parse_camera({k: v for k, v in first.to_json().items() if k != "distortionCoefficients"} | {"model": "pinhole"}, "c")
    changed = bare.with_changes(distortion_coefficients=[0.1, 0.0, 0.0])
    assert list(changed.to_json()) == [f for f in document.CAMERA_FIELDS if f not in document.OPTIONAL_CAMERA_FIELDS]


def test_write_failure_keeps_existing_file(tmp_path):
    out = tmp_path / "calibration.json"
    out.write_text("precious")
    bad = example()
    bad["cameras"][0]["focalLengthX"] = float("nan")
    with pytest.raises(CalibrationError):
        json_text.dump(bad, out)
    assert out.read_text() == "precious"
    assert os.listdir(tmp_path) == ["calibration.json"]  # no temp file left


def test_write_replaces_whole_file(tmp_path):
    out = tmp_path / "calibration.json"
    out.write_text("x" * 100000)
    json_text.dump(document.load(EXAMPLE), out)
    assert same_bits(json.loads(out.read_text()), example())


def _rejections():
    doc = example()
    cam = ["cameras", 1]
    m = ["cameras", 1, "imuToCamera"]
    not_rotation = rigid_list(0, 0, 0, [0, 0, 0])
    not_rotation[0][0] = 1.01
    reflection = rigid_list(0.2, 0.1, 0.3, [0, 0, 0])
    reflection[0] = [-v for v in reflection[0][:3]] + [0.0]
    return [
        (mutated(doc, ["cameras"], delete=True), "cameras", "missing field"),
        (mutated(doc, ["cameras"], {}), "cameras", "must be a list"),
        (mutated(doc, ["cameras"], []), "cameras", "at least one camera"),
        (mutated(doc, cam, 5), "cameras[1]", "must be a JSON object"),
        (mutated(doc, cam + ["imageWidth"], delete=True), "cameras[1].imageWidth", "missing field"),
        (mutated(doc, cam + ["imageWidth"], "1280"), "cameras[1].imageWidth", "whole number"),
        (mutated(doc, cam + ["imageWidth"], 1280.5), "cameras[1].imageWidth", "whole number"),
        (mutated(doc, cam + ["imageHeight"], 0), "cameras[1].imageHeight", "positive"),
        (mutated(doc, cam + ["imageHeight"], True), "cameras[1].imageHeight", "whole number"),
        (mutated(doc, cam + ["focalLengthX"], -1.0), "cameras[1].focalLengthX", "positive"),
        (mutated(doc, cam + ["focalLengthY"], 0), "cameras[1].focalLengthY", "positive"),
        (mutated(doc, cam + ["focalLengthY"], None), "cameras[1].focalLengthY", "must be a number"),
        (mutated(doc, cam + ["principalPointX"], [1.0]), "cameras[1].principalPointX", "must be a number"),
        (mutated(doc, cam + ["principalPointY"], delete=True), "cameras[1].principalPointY", "missing field"),
        (mutated(doc, cam + ["model"], "fisheye62"), "cameras[1].model", "unknown model"),
        (mutated(doc, cam + ["model"], 3), "cameras[1].model", "must be a string"),
        (mutated(doc, cam + ["distortionCoefficients"], [0.1, 0.2]), "cameras[1].distortionCoefficients", "takes 4 coefficients, not 2"),
        (mutated(doc, cam + ["distortionCoefficients"], delete=True), "cameras[1].distortionCoefficients", "missing field"),
        (mutated(doc, cam + ["distortionCoefficients"], "0,0,0,0"), "cameras[1].distortionCoefficients", "must be a list"),
        (mutated(doc, cam + ["distortionCoefficients"], [0.1, "a", 0.0, 0.0]), "cameras[1].distortionCoefficients[1]", "must be a number"),
        (mutated(mutated(doc, cam + ["model"], "brown-conrady"), cam + ["distortionCoefficients"], [0.0] * 6), "cameras[1].distortionCoefficients", "takes 4 or 5 or 8 or 12 or 14"),
        (mutated(mutated(doc, cam + ["model"], "pinhole"), cam + ["distortionCoefficients"], [0.0] * 4), "cameras[1].distortionCoefficients", "takes 0 or 3"),
        (mutated(mutated(doc, cam + ["model"], "omnidir"), cam + ["distortionCoefficients"], [0.0] * 5), "cameras[1].distortionCoefficients", "takes 6"),
        (mutated(mutated(doc, cam + ["model"], "kannala-brandt18"), cam + ["distortionCoefficients"], [0.0] * 4), "cameras[1].distortionCoefficients", "takes 18"),
        (mutated(doc, cam + ["distortionCoefficients"], [0.1, 0.0, 0.0, 1e308]), "cameras[1].distortionCoefficients[3]",
         "kannala-brandt4 coefficient 3 cannot be evaluated in float64 beyond 1e+150 in magnitude (the camera models "
         "multiply coefficients in pairs), got 1e+308"),
        (mutated(mutated(doc, cam + ["model"], "brown-conrady"), cam + ["distortionCoefficients"], [0.0] * 7 + [-2**600]),
         "cameras[1].distortionCoefficients[7]", "brown-conrady coefficient 7 cannot be evaluated in float64 beyond 1e+150"),
        (mutated(mutated(doc, cam + ["model"], "omnidir"), cam + ["distortionCoefficients"], [0.0, 0.0, 0.0, 2**53, 0.0, 0.0]),
         "cameras[1].distortionCoefficients[3]", "omnidir xi (coefficient 3) cannot be evaluated in float64 from 2^53"),
        (mutated(doc, m, delete=True), "cameras[1].imuToCamera", "missing field"),
        (mutated(doc, m, doc["cameras"][1]["imuToCamera"][:3]), "cameras[1].imuToCamera", "has 3 rows"),
        (mutated(doc, m + [2], [0.0, 1.0, 0.0]), "cameras[1].imuToCamera", "row 3 must be a list of 4 numbers"),
        (mutated(doc, m + [3], [0.0, 0.0, 0.1, 1.0]), "cameras[1].imuToCamera", "row 4 must be [0, 0, 0, 1]"),
        (mutated(doc, m + [1, 2], "x"), "cameras[1].imuToCamera[1][2]", "must be a number"),
        (mutated(doc, m, not_rotation), "cameras[1].imuToCamera", "not orthonormal"),
        (mutated(doc, m, reflection), "cameras[1].imuToCamera", "reflection"),
        (mutated(doc, ["imuToOutput"], 1), "imuToOutput", "must be a 4x4 matrix"),
        (mutated(doc, ["imuToOutput", 0, 0], 2.0), "imuToOutput", "not orthonormal"),
        ([doc], None, "must be a JSON object"),
    ]


@pytest.mark.parametrize("bad,path,message", _rejections())
def test_rejections_name_file_and_field(tmp_path, bad, path, message):
    file = tmp_path / "calib.json"
    file.write_text(json.dumps(bad))
    with pytest.raises(CalibrationError) as caught:
        document.load(file)
    err = caught.value
    assert err.file == "calib.json"
    assert err.path == path
    assert message in err.message
    assert str(err).startswith("calib.json: " + (f"{path}: " if path else ""))


def test_issue_example_message(tmp_path):
    file = tmp_path / "calib.json"
    file.write_text(json.dumps(mutated(example(), ["cameras", 1, "imuToCamera", 3], [0, 0, 1, 1])))
    with pytest.raises(CalibrationError, match=r"^calib\.json: cameras\[1\]\.imuToCamera: row 4 must be \[0, 0, 0, 1\]$"):
        document.load(file)


@pytest.mark.parametrize(
    "text,message",
    [
        ('{"cameras": [', "invalid JSON at line 1 column 14"),
        ("", "invalid JSON"),
        ('{"cameras": [], "cameras": []}', "appears twice"),
        ('{"cameras": [{"focalLengthX": NaN}]}', "NaN is not a JSON number"),
        ('{"cameras": [{"focalLengthX": Infinity}]}', "Infinity is not a JSON number"),
    ],
)
def test_invalid_json(tmp_path, text, message):
    file = tmp_path / "calib.json"
    file.write_text(text)
    with pytest.raises(CalibrationError, match="^calib.json: ") as caught:
        document.load(file)
    assert message in str(caught.value)


def test_overflowing_number_is_not_finite(tmp_path):
    text = json.dumps(example()).replace("689.9600212721717", "1e999", 1)
    with pytest.raises(CalibrationError, match=r"cameras\[0\]\.focalLengthX: 1e999 is beyond the range of a double"):
        document.loads(text, file="x.json")


def test_not_utf8_and_missing_file(tmp_path):
    file = tmp_path / "calib.json"
    file.write_bytes(b'{"cameras": "\xff"}')
    with pytest.raises(CalibrationError, match="^calib.json: not UTF-8"):
        document.load(file)
    with pytest.raises(CalibrationError, match="^nothere.json: cannot read"):
        document.load(tmp_path / "nothere.json")


def test_small_rotation_round_off_is_accepted():
    doc = example()
    doc["cameras"][0]["imuToCamera"][0][0] += 4e-4  # within the 1e-3 tolerance
    calibration = document.parse_calibration(doc)
    assert np.isclose(calibration.cameras[0].imu_to_camera_matrix[0, 0], doc["cameras"][0]["imuToCamera"][0][0], rtol=0, atol=0)


@pytest.mark.parametrize("known, typed, container", [
    ("imageWidth", "imageWidht", "cameras[0]"),  # two letters swapped
    ("focalLengthY", "focallengthY", "cameras[0]"),  # the case
    ("model", "modl", "cameras[0]"),  # a letter dropped
    ("distortionCoefficients", "distortionCoefficientss", "cameras[0]"),  # a letter added
    ("cameras", "camera", None),
])
def test_a_misspelled_known_field_is_named_with_did_you_mean(known, typed, container):
    doc = example()
    holder = doc if container is None else doc["cameras"][0]
    holder[typed] = holder.pop(known)
    with pytest.raises(CalibrationError) as caught:
        document.loads(json.dumps(doc), file="c.json")
    where = f"{container}.{known}" if container else known
    assert str(caught.value).startswith(f"c.json: {where}: missing field")
    assert caught.value.message.endswith(f"({container or 'the file'} has '{typed}': did you mean '{known}'?)")


def test_an_unknown_field_near_a_known_one_still_round_trips_when_nothing_is_missing():
    doc = example()
    doc["cameras"][0]["imageWidht"] = 7
    again = json.loads(json_text.dumps(document.loads(json.dumps(doc))))
    assert document.same_values(again, doc)
    doc["cameras"][0]["imageWidthX"] = 1  # two edits from any known field: no suggestion
    del doc["cameras"][0]["imageHeight"]
    with pytest.raises(CalibrationError, match=r"imageHeight: missing field$"):
        document.loads(json.dumps(doc))


@pytest.mark.parametrize("count, manual, added", [(4, 8, "k3..k6"), (5, 8, "k4, k5, k6"), (12, 14, "tauX, tauY")])
def test_brown_conrady_outside_the_manuals_form_is_kept_and_warned_of(count, manual, added):
    """OpenCV's 4, 5 and 12 coefficients are read and written as they are (numbers are the
    user's), with a warning per camera: the SDK reads 8 or 14. ``in_manual_form`` is the copy
    ``convert`` writes: the same numbers, zeros added, every other field as it was."""
    source = model_document("brown-conrady", count)
    text = json.dumps(source, indent=2)
    calibration = document.loads(text, file="rig.json")
    assert json_text.validated_text(calibration, keep_text=text) == text  # import, export: the same bytes
    assert same_bits(json.loads(json_text.dumps(calibration)), source)
    assert document.not_in_manual_form(calibration) == [(0, count), (1, count)]
    assert document.manual_form_warnings(calibration, "my rig.json") == [
        f"cameras[{i}].distortionCoefficients: brown-conrady with {count} coefficients: the Spectacular AI SDK reads "
        f"8 or 14 (the manual's forms) and refuses this file; convert 'my rig.json' OUT.json writes the same lens "
        f"with {manual} ({added} = 0)" for i in (0, 1)]
    assert document.manual_form_warnings(calibration, written=True)[1] == (
        f"cameras[1].distortionCoefficients: brown-conrady with {count} coefficients written with {manual} ({added} = 0: "
        "the same lens), the manual's form, which the Spectacular AI SDK reads")
    padded = document.in_manual_form(calibration)
    expected = json.loads(json.dumps(source))
    for camera in expected["cameras"]:
        camera["distortionCoefficients"] += [0.0] * (manual - count)
    assert same_bits(padded.to_json(), expected)  # unknown fields and their places too
    assert document.not_in_manual_form(padded) == [] and document.manual_form_warnings(padded) == []
    assert document.in_manual_form(padded) is padded


@pytest.mark.parametrize("model,count", [m for m in MODELS if m not in (("brown-conrady", 4), ("brown-conrady", 5),
                                                                         ("brown-conrady", 12))])
def test_every_other_model_and_count_is_the_manuals_form(model, count):
    calibration = document.parse_calibration(model_document(model, count))
    assert document.manual_form_warnings(calibration) == []
    assert document.in_manual_form(calibration) is calibration
