"""A Blender preview of one camera of a calibration.json against scene points: small emissive
spheres on the rays of pixels spread over the image (centre, edges, corners), rendered with the
extension's preview (``blender/preview.py``); each blob's centroid against where the camera model
projects its sphere's centre, in preview pixels (as ``tests/synthetic/test_preview.py`` measures).

Needs bpy: runs in the main venv, which the SDK's checks call (``test_models.py``):

    .venv/bin/python sdk_tests/preview_points.py CALIBRATION.json --camera 0 1 -o errors.json

writes a JSON list, one object per camera, to ``-o FILE`` (stdout holds Blender's own lines): the
errors (px), their max and median, the ideal camera, seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "tests"))  # the preview test's scene points (blender_helpers: no bpy at import)
import blender_session  # noqa: E402
from blender_helpers import add_blobs, black_world, blob_centroids  # noqa: E402

#: where the spheres go, as fractions of the image (the preview test's spots)
SPOTS = [(0.5, 0.5), (0.08, 0.1), (0.92, 0.12), (0.1, 0.88), (0.9, 0.9), (0.5, 0.07), (0.04, 0.5), (0.97, 0.55),
         (0.3, 0.6)]


def measure(bpy, package, path: Path, camera: int, scale: float, samples: int, depth: float = 2.0) -> dict:
    binding = sys.modules[package.__name__ + ".blender.binding"]
    preview = sys.modules.get(package.__name__ + ".blender.preview")
    if preview is None:
        import importlib

        preview = importlib.import_module(package.__name__ + ".blender.preview")
    from addon.lenses.camera_models import camera_model_from_json

    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    scene = bpy.context.scene
    black_world(bpy, scene)
    camera_obj = next(o for o in scene.objects
                      if binding.role(o) == binding.ROLE_CAMERA and o.calibration.index == camera)
    entry = json.loads(path.read_text())["cameras"][camera]
    model = camera_model_from_json(entry)
    pixels = np.array([(u * (model.width - 1), v * (model.height - 1)) for u, v in SPOTS])
    rays = model.unproject(pixels)
    assert np.isfinite(rays).all(), "the model has no ray for a spot"
    radius = depth * (2.4 / scale) / model.fx * 0.5  # about 2.4 preview pixels across
    centres = add_blobs(bpy, scene, camera_obj, rays, depth, radius)
    started = time.perf_counter()
    result = preview.render_preview(scene, camera_obj, samples=samples, scale=scale)
    seconds = time.perf_counter() - started
    expected = result.model.project(centres)
    found = blob_centroids(result.pixels)
    distance = np.linalg.norm(found[None, :, :] - expected[:, None, :], axis=2) if len(found) else np.zeros((len(expected), 0))
    matched = len(found) == len(expected) and len(set(distance.argmin(axis=1))) == len(expected)
    errors = distance.min(axis=1) if matched else np.full(len(expected), np.inf)
    return {"camera": camera, "model": entry["model"], "scale": scale, "samples": samples,
            "size": [result.model.width, result.model.height], "spheres": len(expected), "blobs": len(found),
            "matched": matched, "errors_px": errors.tolist(), "max_px": float(errors.max()),
            "median_px": float(np.median(errors)), "ideal": result.ideal.describe(), "seconds": seconds}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("calibration", type=Path)
    parser.add_argument("--camera", type=int, nargs="+", default=[0])
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("-o", "--output", type=Path, required=True, help="the JSON file to write")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))  # the bpy-free core, for the camera model
    bpy, package = blender_session.enable(blender_session.prepare_user_folder(private_temp=True))
    results = [measure(bpy, package, args.calibration.resolve(), c, args.scale, args.samples) for c in args.camera]
    args.output.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    code = main()
    blender_session.cleanup()
    sys.stdout.flush()
    import os

    os._exit(code)  # skip Blender's slow teardown
