"""Calibration documents for tests: the manual's example and one file per model and count."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from addon.calibration import document  # noqa: E402

EXAMPLE = ROOT / "examples" / "calibration.json"

#: realistic coefficients per model and count
COEFFICIENTS = {
    ("pinhole", 0): [],
    ("pinhole", 3): [-0.28340811, 0.07395907, -0.0012345],
    ("brown-conrady", 4): [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
    ("brown-conrady", 5): [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, -0.0123],
    ("brown-conrady", 8): [0.91, 0.37, 0.00019, -0.00031, 0.0045, 1.29, 0.71, 0.05],
    ("brown-conrady", 12): [-0.21, 0.05, 0.0002, -0.0003, -0.004, 0.001, 0.002, -0.0005, 0.0011, -0.0002, 0.0007, 0.0001],
    ("brown-conrady", 14): [-0.21, 0.05, 0.0002, -0.0003, -0.004, 0.001, 0.002, -0.0005, 0.0011, -0.0002, 0.0007, 0.0001, 0.01, -0.02],
    ("kannala-brandt4", 4): [-0.042199872, -0.0024873, -0.0156296, 0.008040966],
    ("kannala-brandt18", 18): [-0.0421, -0.0024, -0.0156, 0.0080, 0.001, -0.0002, 0.00003, 0.002, 0.0001, -0.00002, 0.5, -0.2, 0.1, 0.05, 0.3, 0.1, -0.05, 0.02],
    ("omnidir", 6): [-0.1, 0.02, 0.0, 0.9, 0.0003, -0.0002],
    ("doublesphere", 2): [-0.2114829, 0.5923458],  # xi, alpha: the calibrator's usual signs
    ("eucm", 2): [0.6248751, 1.0431256],  # alpha, beta
}
MODELS = sorted(COEFFICIENTS)


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return z @ y @ x


def rigid_list(rx, ry, rz, t) -> list[list[float]]:
    out = np.eye(4)
    out[:3, :3] = rotation(rx, ry, rz)
    out[:3, 3] = t
    return out.tolist()


def example() -> dict:
    return json.loads(EXAMPLE.read_text())


def model_document(model: str, count: int) -> dict:
    """A stereo document for one model and coefficient count, with unknown fields too."""
    doc = example()
    for i, camera in enumerate(doc["cameras"]):
        camera["model"] = model
        camera["distortionCoefficients"] = list(COEFFICIENTS[(model, count)])
        if model == "omnidir":
            camera["focalLengthX"] *= 1.9
            camera["focalLengthY"] *= 1.9
        camera["serialNumber"] = f"SN-{i:04d}"
    if count == 0:
        del doc["cameras"][1]["distortionCoefficients"]  # a bare pinhole may omit the field
    doc["cameras"][1]["imuToCamera"] = rigid_list(0.1, -1.4, 2.9, [-0.12881566945954037, 0.000411, -0.06294])
    doc["deviceModel"] = {"name": "test rig", "revision": 3, "tags": ["a", "b"], "nothing": None}
    return doc


def same_bits(a, b) -> bool:
    """Equal as JSON values, each number with the same type and the same float64 bits."""
    return document.same_values(a, b)


def mutated(doc: dict, path: list, value=..., delete: bool = False) -> dict:
    out = copy.deepcopy(doc)
    target = out
    for key in path[:-1]:
        target = target[key]
    if delete:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return out
