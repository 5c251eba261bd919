"""Exports that keep the imported file's text: unchanged values keep their spelling and
spacing, changed ones are written anew, and the result always reads back as the new data."""

from __future__ import annotations

import copy
import difflib
import json
import random

from addon.calibration import document, json_text, json_text as json_layout
from samples import EXAMPLE

# a file as people write them: one line here, spaces there, 1e-05, 0.10, -0, unknown fields
ODD = """{ "deviceModel" : "rig-7",
  "cameras":[{"imageWidth":1280,"imageHeight":800,
     "focalLengthX":689.96, "focalLengthY": 6.8978e2,"principalPointX":625.77,"principalPointY":406.30,
     "model":"kannala-brandt4","distortionCoefficients":[-4.2e-2, -0.0024873, -1.56296E-2, 0.008040966],
     "imuToCamera":[[1, 0, 0, 0.10],[0,1,0, -0],[0,0,1,  1e-05],[0,0,0,1]], "serial": "A-1"}],
  "imuToOutput":[[1,0,0,0],[0,1,0,0],[0,0,1,0.04],[0,0,0,1]]
}
"""


def changed_lines(before: str, after: str) -> list[str]:
    return [line for line in difflib.unified_diff(before.splitlines(), after.splitlines(), n=0, lineterm="")
            if line[:1] in "+-" and not line.startswith(("+++", "---"))]


def test_unchanged_documents_keep_their_text_byte_for_byte():
    for text in (EXAMPLE.read_text(), ODD):
        data = document.loads(text).to_json()
        assert json_layout.dumps_keeping(text, data) == text


def test_a_changed_value_changes_only_its_own_spelling():
    data = document.loads(ODD).to_json()
    data["cameras"][0]["focalLengthX"] = 690.5
    data["cameras"][0]["imuToCamera"][2][3] = 2e-05
    out = json_layout.dumps_keeping(ODD, data)
    assert document.same_values(json.loads(out, parse_int=document.parse_json_int), data)
    diff = changed_lines(ODD, out)
    assert len(diff) == 4  # two lines out, two in
    assert "689.96" in diff[0] and "690.5" in diff[1] and "6.8978e2" in diff[1]  # the line's other value kept
    assert "1e-05" in diff[2] and "2e-05" in diff[3] and "0.10" in diff[3]
    assert "6.8978e2" in out and "-4.2e-2" in out and "-1.56296E-2" in out and "0.10" in out and "-0" in out


def test_new_and_removed_fields_are_written_in_the_plain_layout():
    data = document.loads(EXAMPLE.read_text()).to_json()
    data["cameras"].append(copy.deepcopy(data["cameras"][0]))
    del data["imuToOutput"]
    data["note"] = {"by": "test", "values": [1.5, -0.0]}
    out = json_layout.dumps_keeping(EXAMPLE.read_text(), data)
    assert document.same_values(json.loads(out, parse_int=document.parse_json_int), data)
    document.loads(out)


def test_any_edit_reads_back_as_the_new_data():
    rng = random.Random(3)
    for text in (EXAMPLE.read_text(), ODD):
        base = document.loads(text).to_json()
        for _ in range(300):
            data = copy.deepcopy(base)
            camera = rng.choice(data["cameras"])
            key = rng.choice(["focalLengthX", "principalPointY", "distortionCoefficients", "imuToCamera", "imageWidth"])
            if key == "distortionCoefficients":
                camera[key][rng.randrange(len(camera[key]))] = rng.uniform(-1, 1)
            elif key == "imuToCamera":
                camera[key][rng.randrange(3)][3] = rng.choice([0.0, -0.0, 1e-300, rng.uniform(-1, 1)])
            elif key == "imageWidth":
                camera[key] = rng.randint(4, 5000)
            else:
                camera[key] = rng.uniform(1, 2000)
            out = json_layout.dumps_keeping(text, data)
            assert document.same_values(json.loads(out, parse_int=document.parse_json_int), data)


def test_dump_with_keep_text_writes_the_original_bytes(tmp_path):
    target = tmp_path / "out.json"
    json_text.dump(document.loads(ODD), target, keep_text=ODD)
    assert target.read_text() == ODD
    json_text.dump(document.loads(ODD), target)
    assert target.read_text() == json_text.dumps(document.loads(ODD))
