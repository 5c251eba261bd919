"""Distortion previews: the ideal camera maths (no Blender), and renders whose geometry is checked
against the camera model: tiny emissive spheres at known points must appear where
``model.project`` puts them."""

from __future__ import annotations

import importlib
import json
import math
import os
import time

import numpy as np
import pytest

from addon.synthetic import preview as core
from addon.lenses.camera_models import camera_model_from_json
from addon.errors import CalibrationError
from blender_helpers import FLIP, add_blobs, black_world, blob_centroids, data_snapshot, emissive_material, write
from samples import example

#: strong distortion, all at about 160 x 100 so that a render takes a fraction of a second
BROWN_CONRADY = dict(model="brown-conrady", imageWidth=320, imageHeight=200, focalLengthX=220.0, focalLengthY=216.0,
                     principalPointX=162.3, principalPointY=97.1,
                     distortionCoefficients=[-0.3, 0.08, 0.001, -0.0005, -0.01])  # previewed at scale 0.5
FISHEYE_190 = dict(model="kannala-brandt4", imageWidth=160, imageHeight=100, focalLengthX=48.0, focalLengthY=48.5,
                   principalPointX=81.3, principalPointY=48.2, distortionCoefficients=[-0.01, 0.002, 0.0, 0.0])
PINHOLE = dict(model="pinhole", imageWidth=160, imageHeight=100, focalLengthX=120.0, focalLengthY=119.0,
               principalPointX=79.1, principalPointY=50.6, distortionCoefficients=[-0.12, 0.03, 0.0])
KANNALA_BRANDT18 = dict(model="kannala-brandt18", imageWidth=160, imageHeight=100, focalLengthX=54.0, focalLengthY=54.1,
                        principalPointX=80.4, principalPointY=49.6,
                        distortionCoefficients=[0.021, 0.0042, -0.0019, 0.00021, 0.004, -0.001, 0.0002, 0.003, -0.0005,
                                                0.0001, 0.5, -0.3, 0.2, 0.1, 0.4, 0.2, -0.3, 0.1])
OMNIDIR = dict(model="omnidir", imageWidth=160, imageHeight=100, focalLengthX=95.0, focalLengthY=96.0,
               principalPointX=78.6, principalPointY=51.4, distortionCoefficients=[-0.1, 0.02, 0.0, 0.9, 0.0003, -0.0002])
DOUBLE_SPHERE = dict(model="doublesphere", imageWidth=160, imageHeight=100, focalLengthX=52.0, focalLengthY=52.2,
                     principalPointX=80.6, principalPointY=49.3, distortionCoefficients=[-0.2114829, 0.5923458])
EUCM = dict(model="eucm", imageWidth=160, imageHeight=100, focalLengthX=60.0, focalLengthY=60.3,
            principalPointX=79.2, principalPointY=50.8, distortionCoefficients=[0.6248751, 1.0431256])

#: blob centroid vs model.project, in preview pixels. Measured: below 0.1 px (see docs/preview.md);
#: the bound leaves room for Monte Carlo noise at 16 samples and the image of a sphere not being
#: centred on the image of its centre (second order in its ~2 px size under strong distortion).
TOLERANCE_PX = 0.3
#: and the median over the spheres of one image (the issue's 0.15 px)
MEDIAN_TOLERANCE_PX = 0.15


def _camera(entry: dict) -> dict:
    camera = dict(example()["cameras"][0])
    camera.update(entry)
    return camera


# --------------------------------------------------------------------------------------------
# no Blender


def test_scaled_camera_keeps_the_image_edges():
    camera = _camera(BROWN_CONRADY)
    half = core.scaled_camera(camera, 0.5)
    assert (half["imageWidth"], half["imageHeight"]) == (160, 100)
    full, small = camera_model_from_json(camera), camera_model_from_json(half)
    rays = full.unproject(np.array([[-0.5, -0.5], [319.5, 199.5], [100.25, 37.75]]))
    expected = (np.array([[-0.5, -0.5], [319.5, 199.5], [100.25, 37.75]]) + 0.5) * 0.5 - 0.5
    assert np.abs(small.project(rays) - expected).max() < 1e-9
    assert core.scaled_camera(camera, 1.0) == camera
    with pytest.raises(CalibrationError):
        core.scaled_camera(camera, 0.0)


def test_omnidir_skew_scales_with_the_width():
    camera = _camera(dict(OMNIDIR, distortionCoefficients=[-0.1, 0.02, 0.7, 0.9, 0.0003, -0.0002]))
    full, half = camera_model_from_json(camera), core.preview_model(camera, 0.5)
    pixels = np.array([[10.0, 80.0], [150.0, 5.0]])
    assert np.abs(half.project(full.unproject(pixels)) - ((pixels + 0.5) * 0.5 - 0.5)).max() < 1e-9


@pytest.mark.parametrize("entry, kind", [(BROWN_CONRADY, None), (FISHEYE_190, core.FISHEYE), (OMNIDIR, None)])
def test_ideal_camera_is_sharp_enough_everywhere(entry, kind):
    model = core.preview_model(_camera(entry))
    ideal = core.choose_ideal_camera(model, supersample=1.5)
    if kind:
        assert ideal.kind == kind
    assert ideal.density == pytest.approx(1.5, rel=1e-6)
    # every output pixel step covers at least 1.5 ideal pixels, in every direction
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(0, model.width - 1, 2000), rng.uniform(0, model.height - 1, 2000)])
    q = ideal.project(model.unproject(p))
    for angle in np.linspace(0, np.pi, 12, endpoint=False):
        step = 0.01 * np.array([np.cos(angle), np.sin(angle)])
        stretch = np.linalg.norm(ideal.project(model.unproject(p + step)) - q, axis=1) / 0.01
        assert stretch.min() >= 1.5 * 0.97
    # and the ideal render holds every ray, inside its margin
    table = core.remap_table(model, ideal)
    assert table.valid.all()
    assert table.map_x.min() > 1 and table.map_x.max() < ideal.width - 2
    assert table.map_y.min() > 1 and table.map_y.max() < ideal.height - 2


@pytest.mark.parametrize("entry", [PINHOLE, BROWN_CONRADY, FISHEYE_190, KANNALA_BRANDT18, OMNIDIR],
                         ids=["pinhole", "brown-conrady", "kannala-brandt4", "kannala-brandt18", "omnidir"])
@pytest.mark.parametrize("kinds", [core.ALL_KINDS, (core.PERSPECTIVE, core.TILES)], ids=["any", "rasteriser"])
def test_every_layout_serves_each_pixel_once_sharp_enough(entry, kinds):
    """Whatever the layout (the polynomial fisheye fitted to the lens, tiles of perspective
    views), each pixel with a ray is served by one view, inside its rendered crop (with room
    for the bicubic lookup), and one output pixel step covers at least ``supersample`` ideal
    pixels in every direction."""
    model = core.preview_model(_camera(entry))
    layout = core.choose_layout(model, supersample=1.0, kinds=kinds)
    if kinds != core.ALL_KINDS:
        assert all(v.kind == core.PERSPECTIVE for v in layout.views)
    table = core.layout_table(model, layout)
    served = sum(t.valid.astype(int) for t in table.tables)
    has_ray = np.isfinite(model.unproject(model.pixel_grid())[:, 0]).reshape(model.height, model.width)
    assert np.array_equal(served, has_ray.astype(int)) and np.array_equal(table.valid, has_ray)
    rng = np.random.default_rng(2)
    for view, view_table in zip(layout.views, table.tables):
        width, height = view.rendered_size
        xs, ys = view_table.map_x[view_table.valid], view_table.map_y[view_table.valid]
        assert xs.min() >= 1 and xs.max() <= width - 3 and ys.min() >= 1 and ys.max() <= height - 3
        rows, cols = np.nonzero(view_table.valid)
        pick = rng.choice(rows.size, min(400, rows.size), replace=False)
        p = np.column_stack([cols[pick], rows[pick]]).astype(np.float64)
        q = view.project(model.unproject(p))
        for angle in np.linspace(0, np.pi, 8, endpoint=False):
            step = 0.01 * np.array([np.cos(angle), np.sin(angle)])
            stretch = np.linalg.norm(view.project(model.unproject(p + step)) - q, axis=1) / 0.01
            assert np.nanmin(stretch) >= 0.97 * view.density >= 0.97 * 0.999
    if kinds == core.ALL_KINDS and entry is not BROWN_CONRADY:  # a radial lens: the polynomial, near 1:1
        assert layout.kind == core.POLYNOMIAL
        assert layout.rendered_pixels < 1.25 * model.width * model.height


def test_polynomial_ideal_camera_settings_are_cycles_coefficients():
    """theta = -(k1 r + ... + k4 r^4) with r in millimetres (Cycles) is the fitted
    sum(p_i rho^i) with rho in units of the focal (pixels): the same angle for each radius."""
    model = core.preview_model(_camera(FISHEYE_190))
    ideal = core.choose_ideal_camera(model, supersample=1.0, kinds=(core.POLYNOMIAL,))
    data = ideal.blender_settings()["data"]
    assert data["panorama_type"] == core.POLYNOMIAL and data["sensor_fit"] == "HORIZONTAL"
    mm_per_px = data["sensor_width"] / ideal.width
    radius_px = np.linspace(0, 0.5 * ideal.width, 50)
    r_mm = radius_px * mm_per_px
    cycles = -sum(data[f"fisheye_polynomial_k{k}"] * r_mm ** k for k in range(5))
    rho = radius_px / ideal.focal
    fitted = sum(p * rho ** (k + 1) for k, p in enumerate(ideal.poly))
    assert np.abs(cycles - fitted).max() < 1e-12
    # and project() inverts it: a ray at angle theta lands at that radius from the centre
    theta = fitted[1:40]
    rays = np.column_stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)])
    assert np.abs(ideal.project(rays)[:, 0] - ideal.cx - radius_px[1:40]).max() < 1e-6


def test_perspective_ideal_camera_is_the_pinhole_of_intrinsics():
    model = core.preview_model(_camera(BROWN_CONRADY))
    ideal = core.choose_ideal_camera(model, kinds=(core.PERSPECTIVE,))
    rays = model.unproject(model.pixel_grid()[::97])
    expected = np.column_stack([ideal.focal * rays[:, 0] / rays[:, 2] + ideal.cx, ideal.focal * rays[:, 1] / rays[:, 2] + ideal.cy])
    assert np.abs(ideal.project(rays) - expected).max() < 1e-9
    settings = ideal.blender_settings()
    assert settings["data"]["type"] == "PERSP" and settings["resolution"] == (ideal.width, ideal.height)


def test_a_190_degree_fisheye_needs_a_panorama():
    model = core.preview_model(_camera(FISHEYE_190))
    assert math.degrees(float(np.nanmax(np.arccos(model.unproject(model.pixel_grid())[:, 2])))) > 95
    with pytest.raises(CalibrationError, match="can see every ray"):
        core.choose_ideal_camera(model, kinds=(core.PERSPECTIVE,))
    fisheye = core.choose_ideal_camera(model)
    assert fisheye.kind == core.FISHEYE and fisheye.fov > math.radians(190)


def test_pixel_budget_lowers_the_density_not_the_coverage():
    model = core.preview_model(_camera(FISHEYE_190))
    ideal = core.choose_ideal_camera(model, supersample=1.5, max_pixels=20_000)
    assert ideal.width * ideal.height <= 20_000 and ideal.density < 1.5
    assert core.remap_table(model, ideal).valid.all()


def test_distort_fills_pixels_without_a_ray():
    model = core.preview_model(_camera(BROWN_CONRADY), 0.25)
    ideal = core.choose_ideal_camera(model)
    table = core.remap_table(model, ideal)
    table.valid[:3, :3] = False
    out = core.distort(np.full((ideal.height, ideal.width, 4), 0.5, np.float32), table, fill=(1.0, 0.0, 0.0, 1.0))
    assert out.shape == (model.height, model.width, 4)
    assert np.allclose(out[0, 0], [1, 0, 0, 1]) and np.allclose(out[10, 10], 0.5)


def test_nothing_in_view_is_one_colour_where_there_are_rays():
    valid = np.ones((20, 30), bool)
    valid[:4] = False
    image = np.full((20, 30, 4), (0.05, 0.05, 0.05, 1.0), np.float32)
    image[~valid] = (1.0, 0.0, 0.0, 1.0)  # the outside colour does not count
    assert core.nothing_in_view(image, valid)
    image[10, 10, :3] += 0.5 / 255  # below an 8-bit step: still one colour
    assert core.nothing_in_view(image, valid)
    image[12, 20, 1] += 2.0 / 255  # a part in view, however faint
    assert not core.nothing_in_view(image, valid)
    assert core.nothing_in_view(image, np.zeros_like(valid))


# --------------------------------------------------------------------------------------------
# in Blender


def _module(extension, name):
    return importlib.import_module(f"{extension.__name__}.{name}")


def _scene_with_blobs(bpy, tmp_path, entry, pixels, depth=2.0, blob_px=2.2):
    """Import a one-camera rig and put a small emissive sphere on the ray of each of ``pixels``
    (of the calibration's own resolution), ``depth`` metres away; returns (camera object,
    sphere centres in the OpenCV camera frame)."""
    doc = example()
    doc["cameras"] = [_camera(entry)]
    path = write(tmp_path, doc)
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    scene = bpy.context.scene
    black_world(bpy, scene)
    camera_obj = scene.objects["cam0"]
    model = camera_model_from_json(doc["cameras"][0])
    rays = model.unproject(np.asarray(pixels, dtype=np.float64).reshape(-1, 2))
    return camera_obj, add_blobs(bpy, scene, camera_obj, rays, depth, depth * blob_px / model.fx * 0.5)


def _errors(found: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """Distance from each expected point to the nearest blob (and every blob is matched once)."""
    assert len(found) == len(expected), (found, expected)
    distance = np.linalg.norm(found[None, :, :] - expected[:, None, :], axis=2)
    assert len(set(distance.argmin(axis=1))) == len(expected)
    return distance.min(axis=1)


# pixels of the calibrated image (full resolution) where the spheres go: centre, edges, corners
_SPOTS = [(0.5, 0.5), (0.08, 0.1), (0.92, 0.12), (0.1, 0.88), (0.9, 0.9), (0.5, 0.07), (0.04, 0.5), (0.97, 0.55), (0.3, 0.6)]


def _spots(entry):
    return [(u * (entry["imageWidth"] - 1), v * (entry["imageHeight"] - 1)) for u, v in _SPOTS]


CASES = [
    ("pinhole k1=-0.12", PINHOLE, 1.0, None),
    ("kannala-brandt18", KANNALA_BRANDT18, 1.0, None),
    ("brown-conrady k1=-0.3, perspective ideal", BROWN_CONRADY, 0.5, (core.PERSPECTIVE,)),
    ("brown-conrady k1=-0.3, equirectangular ideal", BROWN_CONRADY, 0.5, (core.EQUIRECTANGULAR,)),
    ("brown-conrady k1=-0.3, fisheye ideal", BROWN_CONRADY, 0.5, (core.FISHEYE,)),
    ("kannala-brandt4 190 deg", FISHEYE_190, 1.0, None),
    ("kannala-brandt4 190 deg, equidistant fisheye ideal", FISHEYE_190, 1.0, (core.FISHEYE,)),
    ("omnidir xi=0.9", OMNIDIR, 1.0, None),
    ("doublesphere xi=-0.21 alpha=0.59", DOUBLE_SPHERE, 1.0, None),
    ("eucm alpha=0.62 beta=1.04", EUCM, 1.0, None),
    ("brown-conrady k1=-0.3, polynomial fisheye ideal", BROWN_CONRADY, 0.5, (core.POLYNOMIAL,)),
]


@pytest.mark.parametrize("name, entry, scale, kinds", CASES, ids=[c[0] for c in CASES])
def test_preview_geometry_matches_the_model(bpy_scene, extension, tmp_path, name, entry, scale, kinds):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, centres = _scene_with_blobs(bpy, tmp_path, entry, _spots(entry), blob_px=2.4 / scale)
    options = {"kinds": kinds} if kinds else {}
    started = time.perf_counter()
    result = preview_render.render_preview(bpy.context.scene, camera_obj, samples=16, scale=scale, **options)
    seconds = time.perf_counter() - started
    model = result.model
    assert (model.width, model.height) == (round(entry["imageWidth"] * scale), round(entry["imageHeight"] * scale))
    assert result.pixels.shape == (model.height, model.width, 4)
    expected = model.project(centres)
    errors = _errors(blob_centroids(result.pixels), expected)
    print(f"\n{name}: ideal {result.ideal.describe()}; centroid error max {errors.max():.3f} px, "
          f"median {np.median(errors):.3f} px; {seconds:.2f} s")
    assert errors.max() < TOLERANCE_PX and np.median(errors) < MEDIAN_TOLERANCE_PX
    if kinds is None and entry in (FISHEYE_190, OMNIDIR, KANNALA_BRANDT18):  # the cheapest for a radial lens
        assert result.ideal.kind == core.POLYNOMIAL and result.ideal.crop is not None
    if kinds is None and entry is FISHEYE_190:
        assert (np.arccos(centres[:, 2] / np.linalg.norm(centres, axis=1)) > math.radians(90)).any()


#: every lens model, rendered from perspective views only: as a rasteriser must (Workbench
#: here; EEVEE renders the same layout where there is a GPU), and with Cycles
RASTER_CASES = [
    ("pinhole", PINHOLE, 1.0),
    ("brown-conrady k1=-0.3", BROWN_CONRADY, 0.5),
    ("kannala-brandt4 190 deg", FISHEYE_190, 1.0),
    ("kannala-brandt18", KANNALA_BRANDT18, 1.0),
    ("omnidir xi=0.9", OMNIDIR, 1.0),
]


def _flat_white_on_black(bpy, scene):
    """Workbench's look for the spheres: flat white on a black world (its background is the
    world's viewport colour, not its nodes)."""
    scene.world.color = (0.0, 0.0, 0.0)
    shading = scene.display.shading
    shading.light, shading.color_type, shading.single_color = "FLAT", "SINGLE", (1.0, 1.0, 1.0)


@pytest.mark.parametrize("engine", ["WORKBENCH", "CYCLES"])
@pytest.mark.parametrize("name, entry, scale", RASTER_CASES, ids=[c[0] for c in RASTER_CASES])
def test_perspective_views_geometry_matches_the_model(bpy_scene, extension, tmp_path, name, entry, scale, engine):
    """The layout a rasteriser renders (one perspective view, or one per tile of the image for
    a wide lens), with each engine: the spheres land where ``model.project`` says, across the
    tiles' seams."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, centres = _scene_with_blobs(bpy, tmp_path, entry, _spots(entry), blob_px=2.4 / scale)
    scene = bpy.context.scene
    _flat_white_on_black(bpy, scene)
    kinds = None if engine == "WORKBENCH" else (core.PERSPECTIVE, core.TILES)
    result = preview_render.render_preview(scene, camera_obj, samples=16, scale=scale, engine=engine, kinds=kinds)
    views = result.layout.views
    assert all(v.kind == core.PERSPECTIVE for v in views) and result.details["engine"] == engine
    if entry in (FISHEYE_190, OMNIDIR):  # wider than a perspective camera sees: several views
        assert len(views) >= 2 and result.layout.kind == core.TILES
    errors = _errors(blob_centroids(result.pixels), result.model.project(centres))
    print(f"\n{engine} {name}: {result.layout.describe()}; centroid error max {errors.max():.3f} px, "
          f"median {np.median(errors):.3f} px")
    assert errors.max() < TOLERANCE_PX and np.median(errors) < MEDIAN_TOLERANCE_PX


@pytest.mark.parametrize("kind", [core.FISHEYE, core.EQUIRECTANGULAR])
def test_cycles_panorama_maps_directions_as_documented(bpy_scene, extension, tmp_path, kind):
    """The ideal render on its own: Cycles' panoramas put each ray where IdealCamera.project says,
    also for an off-centre equirectangular window (which tells the signs apart)."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    if kind == core.FISHEYE:
        ideal = core.IdealCamera(core.FISHEYE, 120, 120, 120 / math.radians(200), 59.5, 59.5, 1.0, fov=math.radians(200))
    else:
        lon, lat = (math.radians(-70), math.radians(40)), (math.radians(-20), math.radians(60))
        f = 90 / (lat[1] - lat[0])
        width = round(f * (lon[1] - lon[0]))
        lon = (lon[0], lon[0] + width / f)
        ideal = core.IdealCamera(core.EQUIRECTANGULAR, width, 90, f, -f * lon[0] - 0.5, f * lat[1] - 0.5, 1.0,
                                 longitude=lon, latitude=lat)
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, [])
    if kind == core.FISHEYE:  # (angle from the axis, azimuth from X towards Y), degrees
        polar = np.radians([(0, 0), (40, 30), (75, 160), (95, -60), (98, 110), (60, -150)])
        directions = np.column_stack([np.sin(polar[:, 0]) * np.cos(polar[:, 1]), np.sin(polar[:, 0]) * np.sin(polar[:, 1]),
                                      np.cos(polar[:, 0])])
    else:  # (longitude right, latitude up), degrees
        lonlat = np.radians([(-60, 50), (-30, -10), (0, 0), (20, 30), (30, -8), (-10, 52)])
        directions = np.column_stack([np.cos(lonlat[:, 1]) * np.sin(lonlat[:, 0]), -np.sin(lonlat[:, 1]),
                                      np.cos(lonlat[:, 1]) * np.cos(lonlat[:, 0])])
    expected = ideal.project(directions)
    inside = (expected[:, 0] > 3) & (expected[:, 0] < ideal.width - 4) & (expected[:, 1] > 3) & (expected[:, 1] < ideal.height - 4)
    assert inside.all()
    camera_to_world = np.array(camera_obj.matrix_world) @ FLIP
    material = bpy.data.materials["blob"] if "blob" in bpy.data.materials else emissive_material(bpy)
    for d in directions[inside]:
        location = camera_to_world @ np.append(d * 2.0, 1.0)
        bpy.ops.mesh.primitive_uv_sphere_add(radius=2.0 * 1.2 / ideal.focal, location=tuple(location[:3]), segments=24, ring_count=12)
        bpy.context.active_object.data.materials.append(material)
    image = preview_render.render_ideal(bpy.context.scene, camera_obj, ideal, samples=16)
    errors = _errors(blob_centroids(image), expected[inside])
    print(f"\n{kind}: centroid error max {errors.max():.3f} px")
    assert errors.max() < TOLERANCE_PX


def test_scene_is_unchanged_but_for_the_preview_image(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, _spots(FISHEYE_190)[:2])
    scene = bpy.context.scene
    scene.camera = scene.objects["cam0"]
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 640, 480, 50
    scene.render.filepath = "//renders/frame_"
    scene.render.image_settings.file_format = "JPEG"
    scene.cycles.samples = 77
    scene.cycles.use_denoising = True
    before = data_snapshot(bpy)
    settings = (scene.camera.name, scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
                scene.render.resolution_percentage, scene.render.filepath, scene.render.image_settings.file_format,
                scene.cycles.samples, scene.cycles.use_denoising, scene.render.pixel_aspect_x, scene.render.pixel_aspect_y)
    output = tmp_path / "out" / "cam0.png"
    result = preview_render.render_preview(scene, camera_obj, str(output), samples=2, scale=0.5)
    after = data_snapshot(bpy)
    assert after["images"] == sorted(before["images"] + ["cam0 preview"])
    after["images"] = before["images"]
    assert after == before
    assert settings == (scene.camera.name, scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
                        scene.render.resolution_percentage, scene.render.filepath, scene.render.image_settings.file_format,
                        scene.cycles.samples, scene.cycles.use_denoising, scene.render.pixel_aspect_x, scene.render.pixel_aspect_y)
    image = bpy.data.images["cam0 preview"]
    assert tuple(image.size) == (80, 50) and image is result.image
    # the data-block and the file hold the same picture (Blender's rows bottom up)
    stored = np.array(image.pixels[:]).reshape(50, 80, 4)[::-1]
    assert np.abs(stored - result.pixels).max() < 1.0 / 255 + 1e-6
    import cv2

    written = cv2.imread(str(output), cv2.IMREAD_UNCHANGED)
    assert written.shape == (50, 80, 4) and written.dtype == np.uint16
    # a second preview replaces the first
    preview_render.render_preview(scene, camera_obj, samples=1, scale=0.25)
    assert tuple(bpy.data.images["cam0 preview"].size) == (40, 25)
    assert sorted(bpy.data.images.keys()) == sorted(before["images"] + ["cam0 preview"])


def _users_settings(bpy, scene):
    """Settings a user may have that a preview changes for its ideal render."""
    scene.camera = scene.objects["cam0"]
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 640, 480, 50
    scene.render.pixel_aspect_y = 1.25
    scene.render.use_border = True
    scene.render.filepath = "//renders/frame_"
    scene.render.image_settings.file_format = "JPEG"
    scene.cycles.samples = 77
    scene.cycles.use_denoising = True


def _settings(scene) -> dict:
    """Every plain setting of the scene's render, output format and Cycles settings, and the
    scene camera: all that a preview may change."""
    out = {"camera": scene.camera.name if scene.camera else None}
    for path in ("render", "render.image_settings", "cycles", "eevee", "display", "display.shading"):
        owner = scene.path_resolve(path)
        for prop in owner.bl_rna.properties:
            if prop.identifier == "rna_type" or prop.type in ("POINTER", "COLLECTION"):
                continue
            value = getattr(owner, prop.identifier)
            if isinstance(value, set):
                value = tuple(sorted(value))
            elif not isinstance(value, str) and hasattr(value, "__len__"):
                value = tuple(value)
            out[f"{path}.{prop.identifier}"] = value
    return out


def test_prepare_then_cleanup_leaves_the_scene_exactly_as_it_was(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, _spots(FISHEYE_190)[:2])
    scene = bpy.context.scene
    _users_settings(bpy, scene)
    before, settings = data_snapshot(bpy), _settings(scene)
    job = preview_render.prepare(scene, camera_obj, str(tmp_path / "never.png"), samples=1, scale=0.5)
    # set up for the ideal render, nothing rendered
    assert scene.camera.name == "cam0 ideal (temporary)" and scene.render.engine == "CYCLES"
    assert (scene.render.resolution_x, scene.render.resolution_y) == (job.ideal.width, job.ideal.height)
    assert os.path.isdir(job.setup.folder) and data_snapshot(bpy) != before
    job.cleanup()
    assert data_snapshot(bpy) == before
    assert _settings(scene) == settings
    assert not os.path.exists(job.setup.folder) and not (tmp_path / "never.png").exists()
    job.cleanup()  # once is enough; again changes nothing
    assert data_snapshot(bpy) == before and _settings(scene) == settings


def test_the_steps_make_the_image_of_the_one_call_path(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, _spots(FISHEYE_190)[:3])
    scene = bpy.context.scene
    _users_settings(bpy, scene)
    before, settings = data_snapshot(bpy), _settings(scene)
    options = dict(samples=1, scale=0.5, fill=(0.2, 0.0, 0.0, 1.0))
    one_call = preview_render.render_preview(scene, camera_obj, **options).pixels.copy()
    job = preview_render.prepare(scene, camera_obj, str(tmp_path / "steps.png"), **options)
    try:
        job.render()
        result = job.finish()
    finally:
        job.cleanup()
    assert result.pixels.shape == (50, 80, 4) and result.image.name == "cam0 preview"
    assert np.array_equal(result.pixels, one_call)
    assert (tmp_path / "steps.png").is_file()
    # the same as the ideal render on its own, distorted
    ideal = preview_render.render_ideal(scene, camera_obj, job.ideal, samples=1)
    assert np.array_equal(core.distort(ideal, job.table, options["fill"]), one_call)
    assert one_call[:, :, :3].max() > 0.5  # the spheres are in it: not a blank image
    after = data_snapshot(bpy)
    assert after["images"] == sorted(before["images"] + ["cam0 preview"])
    after["images"] = before["images"]
    assert after == before and _settings(scene) == settings


_WATCHED = ("render_complete", "render_cancel", "undo_pre", "redo_pre")


def _handlers(bpy) -> dict:
    return {name: list(getattr(bpy.app.handlers, name)) for name in _WATCHED}


def _blender_calls(bpy, name, before, scene):
    """Blender calls the job's handler ``name`` (from the render thread, with scene and depsgraph)."""
    added = [f for f in getattr(bpy.app.handlers, name) if f not in before[name]]
    assert len(added) == 1, added
    added[0](scene, None)


@pytest.mark.parametrize("how", ["render_cancel", "esc", "esc_after_the_render", "undo"])
def test_a_cancelled_render_leaves_the_scene_as_it_was(bpy_scene, extension, tmp_path, how):
    """What the operator runs when Blender's render says it was cancelled (Esc in any window, the
    status bar's stop button), when Esc or right mouse gives it up, or when an undo stopped it:
    the scene exactly as it was, no temporary camera, image, file or handler left."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, _spots(FISHEYE_190)[:2])
    scene = bpy.context.scene
    _users_settings(bpy, scene)
    before, settings, handlers = data_snapshot(bpy), _settings(scene), _handlers(bpy)
    output = tmp_path / "cancelled.png"
    job = preview_render.prepare(scene, camera_obj, str(output), samples=1, scale=0.5)
    if how == "esc_after_the_render":  # the render ended before the operator saw the Esc
        job.start_render()  # in background mode Blender renders at once
        assert job.events == {"complete"} and job.render_status() == preview_render.RENDERED
    else:
        job.watch()
        assert job.render_status() == preview_render.RENDERING  # the job has not started yet
    if how == "render_cancel":
        _blender_calls(bpy, "render_cancel", handlers, scene)
    elif how == "undo":
        _blender_calls(bpy, "render_complete", handlers, scene)
        _blender_calls(bpy, "undo_pre", handlers, scene)
    else:
        job.request_cancel()
    assert job.render_status() == preview_render.STOPPED
    job.cleanup_when_render_ended()  # no render job runs: at once
    assert data_snapshot(bpy) == before and "cam0 preview" not in bpy.data.images
    assert _settings(scene) == settings
    assert not output.exists() and not os.path.exists(job.setup.folder)
    assert _handlers(bpy) == handlers


def test_the_non_blocking_render_makes_the_same_preview(bpy_scene, extension, tmp_path):
    """start_render (here, in background mode, Blender renders at once), render_status, finish:
    the one-call path's image, the scene as it was, the render view preference untouched."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, _spots(FISHEYE_190)[:3])
    scene = bpy.context.scene
    _users_settings(bpy, scene)
    before, settings, handlers = data_snapshot(bpy), _settings(scene), _handlers(bpy)
    one_call = preview_render.render_preview(scene, camera_obj, samples=1, scale=0.5).pixels.copy()
    view = bpy.context.preferences.view
    display, view.render_display_type = view.render_display_type, "AREA"
    job = preview_render.prepare(scene, camera_obj, samples=1, scale=0.5)
    try:
        job.start_render()
        assert view.render_display_type == "AREA"
        assert job.render_status() == preview_render.RENDERED
        result = job.finish()
    finally:
        job.cleanup()
        view.render_display_type = display
    assert np.array_equal(result.pixels, one_call)
    after = data_snapshot(bpy)
    after["images"] = [n for n in after["images"] if n != "cam0 preview"]
    assert after == before and _settings(scene) == settings and _handlers(bpy) == handlers


def test_not_a_calibration_camera_is_refused(bpy_scene, extension):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    data = bpy.data.cameras.new("plain")
    obj = bpy.data.objects.new("plain", data)
    bpy.context.scene.collection.objects.link(obj)
    before = data_snapshot(bpy)
    with pytest.raises(_module(extension, "addon.errors").CalibrationError, match="not a camera of a calibration rig"):
        preview_render.render_preview(bpy.context.scene, obj)
    assert data_snapshot(bpy) == before


@pytest.fixture()
def operator(extension):
    """The operator, as the add-on registers it."""
    import bpy

    assert hasattr(bpy.types, "CALIBRATION_OT_render_preview")
    return bpy.ops.calibration.render_preview


def test_operator_renders_into_an_image_and_a_file(bpy_scene, operator, tmp_path):
    bpy = bpy_scene
    doc = example()
    path = write(tmp_path, doc)
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    output = tmp_path / "cam1.png"
    assert operator(camera="cam1", filepath=str(output), samples=1, scale=0.05) == {"FINISHED"}
    assert tuple(bpy.data.images["cam1 preview"].size) == (64, 40)
    assert output.is_file()
    # the active object when no camera is named; refused for a non-camera
    bpy.context.view_layer.objects.active = bpy.context.scene.objects["cam0"]
    assert operator(samples=1, scale=0.05) == {"FINISHED"}
    assert "cam0 preview" in bpy.data.images
    with pytest.raises(RuntimeError, match="not a camera of a calibration rig"):
        operator(camera="imu")


def test_preview_file_imports_into_a_scene_or_uses_its_rig(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    doc = example()
    path = write(tmp_path, doc)
    # a .blend with a set but no rig: the calibration is imported into it
    bpy.ops.mesh.primitive_cube_add(location=(0, 0, -3))
    empty_blend = tmp_path / "set.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(empty_blend))
    output = tmp_path / "preview.png"
    result = preview_render.preview_file(str(path), 1, str(empty_blend), str(output), samples=1, scale=0.05)
    assert result.ok, result.line()
    assert result.details["imported"] and output.is_file() and result.outputs == [str(output)]
    # a .blend with the rig: used as it is
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    rig_blend = tmp_path / "rig.blend"
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(rig_blend))
    result = preview_render.preview_file(str(path), 0, str(rig_blend), str(output), samples=1, scale=0.05)
    assert result.ok and not result.details["imported"], result.line()


def test_nothing_in_view_warns_in_the_text_and_the_json(bpy_scene, extension, tmp_path, capfd):
    """The README's scene of the rig alone renders one colour: exit 0 with a warning (WARN line,
    ``warnings`` in the JSON, a WARNING of the operator); with a part in front of the camera, none."""
    bpy = bpy_scene
    path = write(tmp_path, example())
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    rig_blend = tmp_path / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(rig_blend))
    handler, out = extension.blender.cli.cli_handler, tmp_path / "cam0.png"
    arguments = ["preview", str(path), "--camera", "0", "--scene", str(rig_blend), "--samples", "1", "--scale", "0.05",
                 "-o", str(out)]
    capfd.readouterr()
    assert handler(arguments + ["--json"]) == 0
    report = json.loads(capfd.readouterr()[0])
    assert report["passed"] and out.is_file()
    assert [w.split(":")[0] for w in report["files"][0]["warnings"]] == ["nothing in view of cam0"]
    assert handler(arguments) == 0
    assert f"WARN {path}: nothing in view of cam0: the image is empty" in capfd.readouterr()[0]
    # the operator reports it as a WARNING too (in background mode Blender prints it)
    bpy.ops.wm.open_mainfile(filepath=str(rig_blend))
    assert bpy.ops.calibration.render_preview(camera="cam0", samples=1, scale=0.05) == {"FINISHED"}
    assert "nothing in view of cam0" in "".join(capfd.readouterr())
    # a lit cube two metres in front of cam0 (a Blender camera looks down its -Z)
    from mathutils import Vector

    camera = bpy.context.scene.objects["cam0"]
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=camera.matrix_world @ Vector((0.0, 0.0, -2.0)))
    # the rig's scene has no world light: an unlit cube is black; a sun shining along the camera
    bpy.ops.object.light_add(type="SUN", rotation=camera.matrix_world.to_euler())
    bpy.ops.wm.save_as_mainfile(filepath=str(rig_blend))
    capfd.readouterr()
    assert handler(arguments + ["--json"]) == 0
    assert json.loads(capfd.readouterr()[0])["files"][0]["warnings"] == []


def test_preview_file_bad_input_names_the_file_and_field(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    doc = example()
    good = write(tmp_path, doc)
    before = data_snapshot(bpy)
    result = preview_render.preview_file(str(good), 5, None, str(tmp_path / "x.png"))
    assert not result.ok and result.error.path == "cameras" and result.error.file == "calib.json"
    assert "no camera 5" in result.line()
    doc["cameras"][0]["focalLengthX"] = -1.0
    bad = write(tmp_path, doc, "bad.json")
    result = preview_render.preview_file(str(bad), 0, None, str(tmp_path / "x.png"))
    assert not result.ok and result.error.file == "bad.json" and "focalLengthX" in result.error.path
    result = preview_render.preview_file(str(good), 0, str(tmp_path / "missing.blend"), str(tmp_path / "x.png"))
    assert not result.ok and result.error.file == "missing.blend"
    assert data_snapshot(bpy) == before
    assert not (tmp_path / "x.png").exists()
    json.dumps(result.to_json())


def test_preview_keeps_the_users_resolution_percentage(bpy_scene, operator, tmp_path):
    bpy = bpy_scene
    assert bpy.ops.import_scene.calibration_json(filepath=str(write(tmp_path, example()))) == {"FINISHED"}
    scene = bpy.context.scene
    bpy.context.view_layer.update()
    scene.render.resolution_percentage = 40
    assert operator(camera="cam0", samples=1, scale=0.05) == {"FINISHED"}
    bpy.context.view_layer.update()
    assert scene.camera.name == "cam0" and scene.render.resolution_percentage == 40


def test_from_the_dialog_in_background_mode_the_render_blocks(bpy_scene, operator, tmp_path):
    """INVOKE (the dialog's Render) without a window to run a render job in: the blocking path,
    as a script's call; the preferences' samples apply, and nothing is left waiting."""
    bpy = bpy_scene
    assert bpy.ops.import_scene.calibration_json(filepath=str(write(tmp_path, example()))) == {"FINISHED"}
    handlers = _handlers(bpy)
    assert operator("INVOKE_DEFAULT", camera="cam0", scale=0.05, samples=1) == {"FINISHED"}
    assert tuple(bpy.data.images["cam0 preview"].size) == (64, 40)
    assert _handlers(bpy) == handlers and not bpy.app.is_job_running("RENDER")


@pytest.fixture()
def image_editors(bpy_scene, extension):
    """show_image, and the window's areas turned into Image Editors by index (put back after)."""
    bpy = bpy_scene
    areas = list(bpy.context.window.screen.areas)
    types = [a.ui_type for a in areas]

    def make(index, image=None, pinned=False):
        area = areas[index]
        area.ui_type = "IMAGE_EDITOR"
        area.spaces.active.image = image
        area.spaces.active.use_image_pin = pinned
        return area.spaces.active

    yield _module(extension, "operators.preview").show_image, make
    for area, ui_type in zip(areas, types):
        if area.type == "IMAGE_EDITOR":
            area.spaces.active.use_image_pin = False
        area.ui_type = ui_type


def test_show_image_without_an_image_editor_or_a_window_to_open(bpy_scene, image_editors):
    """The bpy module has a window but no windowing system: no Image Editor to use and none can
    be opened. The preview stays in bpy.data.images, and nothing fails or changes."""
    bpy = bpy_scene
    show_image, _make = image_editors
    image = bpy.data.images.new("cam0 preview", 8, 4)
    screens, windows = sorted(s.name for s in bpy.data.screens), len(bpy.context.window_manager.windows)
    assert not any(a.type == "IMAGE_EDITOR" for a in bpy.context.window.screen.areas)
    assert show_image(bpy.context, image) == ""
    assert sorted(s.name for s in bpy.data.screens) == screens
    assert len(bpy.context.window_manager.windows) == windows


def test_show_image_uses_a_free_image_editor_of_the_window(bpy_scene, image_editors):
    bpy = bpy_scene
    show_image, make = image_editors
    image = bpy.data.images.new("cam0 preview", 8, 4)
    texture, pinned = bpy.data.images.new("texture", 4, 4), bpy.data.images.new("pinned", 4, 4)
    painting = make(0, texture)
    kept = make(1, pinned, pinned=True)
    assert show_image(bpy.context, image) == "shown in the Image Editor"
    assert painting.image == image and kept.image == pinned  # a pinned editor is never used
    # an editor that shows nothing (or this preview, or a Render Result) before one in use
    painting.image = texture
    empty = make(2)
    assert show_image(bpy.context, image) == "shown in the Image Editor"
    assert empty.image == image and painting.image == texture and kept.image == pinned
    # only a pinned one: as if there were none
    painting.use_image_pin = True
    empty.use_image_pin = True
    assert show_image(bpy.context, image) == ""


# --------------------------------------------------------------------------------------------
# engines, the quick preset, reuse, views one after the other


def test_eevee_renders_only_where_there_is_a_gpu(bpy_scene, extension, tmp_path):
    """EEVEE is refused, with nothing changed, on a machine without a GPU (this one: OpenGL on
    llvmpipe, or a Blender that cannot tell); with a GPU it renders the rasteriser's layout."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    errors = _module(extension, "addon.errors")
    camera_obj, centres = _scene_with_blobs(bpy, tmp_path, PINHOLE, _spots(PINHOLE))
    scene = bpy.context.scene
    _users_settings(bpy, scene)
    before, settings = data_snapshot(bpy), _settings(scene)
    device = _module(extension, "blender.compat").gpu_device()
    if device is None or device[0] == "SOFTWARE":
        with pytest.raises(errors.CalibrationError, match="EEVEE needs a GPU") as refused:
            preview_render.render_preview(scene, camera_obj, samples=4, engine="EEVEE")
        assert refused.value.path == "engine"
        assert data_snapshot(bpy) == before and _settings(scene) == settings
        return
    result = preview_render.render_preview(scene, camera_obj, samples=16, engine="EEVEE")
    errors_px = _errors(blob_centroids(result.pixels), result.model.project(centres))
    assert errors_px.max() < TOLERANCE_PX and np.median(errors_px) < MEDIAN_TOLERANCE_PX


def test_unknown_engine_and_missing_gpu_are_refused(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    errors = _module(extension, "addon.errors")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, PINHOLE, [])
    before = data_snapshot(bpy)
    with pytest.raises(errors.CalibrationError, match="unknown render engine 'LUXCORE'"):
        preview_render.render_preview(bpy.context.scene, camera_obj, engine="LUXCORE")
    with pytest.raises(errors.CalibrationError, match="perspective views only"):
        preview_render.render_preview(bpy.context.scene, camera_obj, engine="WORKBENCH", kinds=(core.FISHEYE,))
    prefs = bpy.context.preferences.addons["cycles"].preferences
    if prefs.compute_device_type == "NONE":  # this machine: Cycles has no GPU in the preferences
        with pytest.raises(errors.CalibrationError, match="no GPU is enabled for Cycles") as refused:
            preview_render.render_preview(bpy.context.scene, camera_obj, device="GPU")
        assert refused.value.path == "device"
    assert data_snapshot(bpy) == before


def test_quick_preset_is_half_size_few_samples_denoised(bpy_scene, extension, tmp_path):
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, centres = _scene_with_blobs(bpy, tmp_path, PINHOLE, _spots(PINHOLE), blob_px=4.8)
    scene = bpy.context.scene
    _users_settings(bpy, scene)
    before = _settings(scene)
    result = preview_render.render_preview(scene, camera_obj, quick=True)
    assert result.pixels.shape == (50, 80, 4)
    assert result.details["denoised"] and result.details["samples"] == preview_render.QUICK["samples"]
    assert result.pixels[:, :, :3].max() > 0.5  # the spheres, through the denoiser
    assert _settings(scene) == before  # the denoiser and samples are the user's again
    # an explicit option wins over the preset
    assert preview_render.render_preview(scene, camera_obj, quick=True, scale=0.25).pixels.shape == (25, 40, 4)


def test_repeated_previews_of_a_camera_reuse_its_layout(bpy_scene, extension, tmp_path):
    """A moving rig renders the same camera frame after frame: the layout and remap are made
    once (the same objects come back); a changed coefficient or setting makes new ones."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, _spots(FISHEYE_190)[:2])
    scene = bpy.context.scene
    first = preview_render.render_preview(scene, camera_obj, samples=1, scale=0.5)
    camera_obj.location.x += 0.3  # the rig moved: the layout is in the camera's own frame
    job = preview_render.prepare(scene, camera_obj, samples=1, scale=0.5)
    try:
        assert job.layout is first.layout and job.layout_table.tables[0].map_x is job.table.map_x
    finally:
        job.cleanup()
    other = preview_render.render_preview(scene, camera_obj, samples=1, scale=0.5, supersample=1.3)
    assert other.layout is not first.layout and other.layout.density == pytest.approx(1.3)
    cameras = _module(extension, "blender.binding").camera_entry(camera_obj).to_json()
    model = _module(extension, "addon.synthetic.preview")
    changed = dict(cameras, distortionCoefficients=[-0.02, 0.002, 0.0, 0.0])
    key_layout = model.cached_layout(changed, 0.5, 1.0, model.DEFAULT_MAX_PIXELS, model.ALL_KINDS)[1]
    assert key_layout is not first.layout


def test_tiles_render_one_after_the_other_with_progress(bpy_scene, extension, tmp_path):
    """A layout of several views, both ways: blocking, with one progress report per view, and
    as Blender's render jobs (start_render, render_status starting each next view): the same
    image, and the scene as it was."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, _spots(FISHEYE_190)[:4])
    scene = bpy.context.scene
    _flat_white_on_black(bpy, scene)
    _users_settings(bpy, scene)
    before, settings, handlers = data_snapshot(bpy), _settings(scene), _handlers(bpy)
    reports = []
    blocking = preview_render.render_preview(scene, camera_obj, engine="WORKBENCH", samples=5,
                                             progress=lambda f, text: reports.append((f, text)))
    views = len(blocking.layout.views)
    assert views >= 2 and blocking.layout.kind == core.TILES
    rendering = [text for _f, text in reports if text.startswith("rendering view")]
    assert rendering == [f"rendering view {i} of {views}: {v.name} perspective {v.width}x{v.height}"
                         for i, v in enumerate(blocking.layout.views, 1)]
    fractions = [f for f, _text in reports]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    job = preview_render.prepare(scene, camera_obj, engine="WORKBENCH", samples=5)
    try:
        job.start_render()  # background mode: each view renders at once
        assert job.render_status() == preview_render.RENDERED and len(job.images) == views
        result = job.finish()
    finally:
        job.cleanup()
    assert np.array_equal(result.pixels, blocking.pixels)
    assert blocking.pixels[:, :, :3].max() > 0.5
    after = data_snapshot(bpy)
    after["images"] = [n for n in after["images"] if n != "cam0 preview"]
    assert after == before and _settings(scene) == settings and _handlers(bpy) == handlers


def test_a_cancel_between_views_leaves_the_scene_as_it_was(bpy_scene, extension, tmp_path):
    """Esc after the first view: the next is not started, and the scene is as it was."""
    bpy = bpy_scene
    preview_render = _module(extension, "blender.preview")
    camera_obj, _ = _scene_with_blobs(bpy, tmp_path, FISHEYE_190, [])
    scene = bpy.context.scene
    _users_settings(bpy, scene)
    before, settings, handlers = data_snapshot(bpy), _settings(scene), _handlers(bpy)
    job = preview_render.prepare(scene, camera_obj, engine="WORKBENCH", samples=5)
    job.watch()
    job.setup.render()  # the first view, as Blender's job would
    _blender_calls(bpy, "render_complete", handlers, scene)
    job.request_cancel()
    assert job.render_status() == preview_render.STOPPED and job.images == []
    job.cleanup_when_render_ended()
    assert data_snapshot(bpy) == before and _settings(scene) == settings and _handlers(bpy) == handlers


def test_operator_takes_the_engine_and_the_quick_preset(bpy_scene, extension, operator, tmp_path):
    bpy = bpy_scene
    assert bpy.ops.import_scene.calibration_json(filepath=str(write(tmp_path, example()))) == {"FINISHED"}
    engine = bpy.context.scene.render.engine
    assert operator(camera="cam0", engine="WORKBENCH", scale=0.05) == {"FINISHED"}
    assert tuple(bpy.data.images["cam0 preview"].size) == (64, 40)
    assert bpy.context.scene.render.engine == engine
    # the preferences' engine applies when the caller does not choose one
    prefs = bpy.context.preferences.addons[extension.__name__].preferences
    assert prefs.preview_engine == "CYCLES" and prefs.preview_supersample == 1.0
    prefs.preview_engine = "EEVEE"
    try:
        if _module(extension, "blender.compat").gpu_device() in (None,) or _module(extension, "blender.compat").gpu_device()[0] == "SOFTWARE":
            with pytest.raises(RuntimeError, match="EEVEE needs a GPU"):
                operator(camera="cam0", scale=0.05)
        assert operator(camera="cam1", quick=True, engine="WORKBENCH") == {"FINISHED"}
    finally:
        prefs.preview_engine = "CYCLES"
    assert tuple(bpy.data.images["cam1 preview"].size) == (640, 400)


def test_eevee_engine_id_is_the_one_this_blender_accepts(bpy_scene, extension):
    bpy = bpy_scene
    compat = _module(extension, "blender.compat")
    scene = bpy.context.scene
    engine = scene.render.engine
    scene.render.engine = compat.eevee_engine()  # a TypeError if this release has no such id
    assert scene.render.engine == compat.eevee_engine()
    expected = "BLENDER_EEVEE" if bpy.app.version >= (5, 0, 0) else "BLENDER_EEVEE_NEXT"
    assert compat.eevee_engine() == expected
    scene.render.engine = engine


def test_cli_preview_engine_quick_and_progress(bpy_scene, extension, tmp_path, capfd):
    """``preview --engine``, ``--quick``: one JSON document on stdout, the progress (a line per
    view) on stderr; EEVEE without a GPU is refused (exit 1) with the field, nothing written."""
    path = write(tmp_path, example())
    handler = extension.blender.cli.cli_handler
    out = tmp_path / "cam0.png"
    code = handler(["preview", str(path), "--engine", "WORKBENCH", "--quick", "--scale", "0.05", "-o", str(out), "--json"])
    stdout, stderr = capfd.readouterr()
    report = json.loads(stdout)
    assert code == 0 and report["passed"], report
    details = report["files"][0]
    assert details["engine"] == "WORKBENCH" and details["denoised"] and out.is_file()
    assert "% rendering " in stderr and "% done" in stderr
    import cv2

    assert cv2.imread(str(out), cv2.IMREAD_UNCHANGED).shape[:2] == (40, 64)
    device = _module(extension, "blender.compat").gpu_device()
    if device is None or device[0] == "SOFTWARE":
        refused = tmp_path / "eevee.png"
        code = handler(["preview", str(path), "--engine", "EEVEE", "-o", str(refused), "--json"])
        report = json.loads(capfd.readouterr()[0])
        assert code == 1 and not report["passed"] and not refused.exists()
        assert report["files"][0]["error"]["path"] == "engine" and "EEVEE needs a GPU" in report["files"][0]["error"]["message"]
    assert handler(["preview", str(path), "--engine", "LUXCORE", "-o", str(out), "--json"]) == 2
    assert json.loads(capfd.readouterr()[0])["usage_error"]
