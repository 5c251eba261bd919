"""What each lens really sees: the field-of-view outline from the camera model's own rays,
right past 180 degrees, and its cone mesh in the scene."""

from __future__ import annotations

import json

import numpy as np
import pytest

from addon.lenses import camera_models, field_of_view
from blender_helpers import export_file, import_file, write
from samples import example, same_bits

#: a 190-degree fisheye across the diagonal whose border all has rays, and a wider one whose image
#: circle (theta up to 180 degrees) ends inside the image corners
WIDE = dict(model="kannala-brandt4", imageWidth=1280, imageHeight=800, focalLengthX=430.0, focalLengthY=430.0,
            principalPointX=639.5, principalPointY=399.5, distortionCoefficients=[0.021, 0.0042, -0.0019, 0.00021])
CIRCLE = dict(WIDE, focalLengthX=230.0, focalLengthY=230.0, distortionCoefficients=[0.0, 0.0, 0.0, 0.0])


def _model(entry):
    camera = dict(example()["cameras"][0])
    camera.update(entry)
    return camera_models.camera_model_from_json(camera, "cameras[0]"), camera


def _on_outline(model, rays):
    """For each ray: its pixel lies on the image border or on the edge of the valid region (0.5 px)."""
    pixels = model.project(rays)
    assert np.isfinite(pixels).all()
    w, h = model.width, model.height
    to_border = np.minimum.reduce([pixels[:, 0], pixels[:, 1], (w - 1) - pixels[:, 0], (h - 1) - pixels[:, 1]])
    centre = np.array([model.cx, model.cy])
    outward = (pixels - centre) / np.linalg.norm(pixels - centre, axis=1, keepdims=True)
    beyond_is_invalid = ~model.is_valid_pixel(pixels + 0.5 * outward)
    inside_is_valid = model.is_valid_pixel(pixels - 0.5 * outward)
    return (np.abs(to_border) <= 0.5) | (beyond_is_invalid & inside_is_valid)


def test_the_border_loop_goes_round_once():
    loop = field_of_view.border_loop(1280, 800, 64)
    assert len(np.unique(loop, axis=0)) == len(loop)
    assert [0.0, 0.0] in loop.tolist() and [1279.0, 799.0] in loop.tolist()
    steps = np.linalg.norm(np.diff(np.vstack([loop, loop[:1]]), axis=0), axis=1)
    assert steps.max() < 2.5 * steps.mean()  # in order around the border, no jump across


@pytest.mark.parametrize("entry, behind", [(WIDE, True), (CIRCLE, True)], ids=["190deg", "image-circle"])
def test_every_outline_ray_reaches_the_border_or_the_valid_edge(entry, behind):
    model, _ = _model(entry)
    pixels, rays = field_of_view.outline(model, 400)
    assert _on_outline(model, rays).all()
    angles = np.degrees(np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2]))
    assert bool((angles > 90.0).any()) is behind  # past 180 degrees across: a pinhole frustum cannot show it
    if entry is CIRCLE:  # the corners have no ray: the outline follows the image circle there
        assert not model.is_valid_pixel(np.array([[0.0, 0.0]]))[0]
        corner_region = (pixels[:, 0] < 100) & (pixels[:, 1] < 100)
        assert corner_region.any() and not ((pixels[:, 0] == 0) & (pixels[:, 1] == 0)).any()


@pytest.mark.parametrize("metres_per_unit", [1.0, 0.001])
def test_show_field_of_view_makes_a_cone_from_the_lens_model(bpy_scene, tmp_path, metres_per_unit):
    bpy = bpy_scene
    scene = bpy.context.scene
    scene.unit_settings.scale_length = metres_per_unit
    document = example()
    document["cameras"][0].update(CIRCLE)
    source = write(tmp_path, document, "wide.json")
    import_file(bpy, source)
    cam0 = bpy.data.objects["cam0"]
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    cam0.select_set(True)
    bpy.context.view_layer.objects.active = cam0
    assert bpy.ops.calibration.show_field_of_view(distance=0.3, count=200) == {"FINISHED"}
    fov = bpy.data.objects["cam0_fov"]
    assert fov.parent == cam0 and fov.type == "MESH" and fov.display_type == "WIRE"
    assert "cam1_fov" not in bpy.data.objects  # only the selected camera
    vertices = np.array([v.co for v in fov.data.vertices])
    assert np.abs(vertices[0]).max() == 0.0  # the apex at the camera centre
    # back in the OpenCV camera frame, in metres: rays of the outline, 0.3 m long
    rays = vertices[1:] @ np.diag([1.0, -1.0, -1.0]) * metres_per_unit
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 0.3, rtol=1e-5)
    model, _ = _model(CIRCLE)
    assert _on_outline(model, rays).all()
    assert fov["calibration_fov"]["widest_deg"] > 90.0
    # again: the same object, a new mesh, nothing left behind; export does not see it
    meshes = len(bpy.data.meshes)
    assert bpy.ops.calibration.show_field_of_view(distance=0.5, display="SOLID") == {"FINISHED"}
    assert len(bpy.data.meshes) == meshes and bpy.data.objects["cam0_fov"].display_type == "SOLID"
    assert same_bits(export_file(bpy, tmp_path / "out.json"), json.loads(source.read_text()))


def test_without_selected_cameras_every_camera_of_the_rig_gets_one(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, write(tmp_path, example(), "rig.json"))
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    bpy.context.view_layer.objects.active = bpy.data.objects["imu"]
    assert bpy.ops.calibration.show_field_of_view() == {"FINISHED"}
    assert {"cam0_fov", "cam1_fov"} <= set(bpy.data.objects.keys())
