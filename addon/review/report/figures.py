"""The report's figures (no bpy), drawn with ``plots``: per camera the distortion heat map with
arrows and the valid-region outline, the radial curve and the outline over the image; per image
the target corners found and per camera their coverage; and the stereo check's figures, from
whatever dict ``stereo_check(...)`` returns (``stereo_section``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ...lenses import field_of_view
from .. import plots
from . import numbers as report
from ...lenses.camera_models import CameraModel, camera_model_from_json
from ...calibration.document import Calibration
from ...errors import CalibrationError
from .html import Figure

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def _ray_angles(model: CameraModel, pixels: np.ndarray) -> np.ndarray:
    rays = model.unproject(pixels)
    return np.degrees(np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2]))


def camera_figures(calibration: Calibration, index: int, images: Sequence[report.CameraImage] = ()) -> list[Figure]:
    camera = calibration.cameras[index]
    name = f"cam{index}"
    model = camera_model_from_json(camera.to_json(), f"cameras[{index}]")
    outline, _rays = field_of_view.outline(model, 256, f"cameras[{index}]")
    distortion = report.distortion_field(model)
    heat = plots.heat_map(distortion["field"], title=f"{name}: displacement from the pinhole part", unit="px",
                          arrows=(distortion["points"], distortion["vectors"]), outline=outline)
    curve = report.radial_curve(model)
    radial = plots.curves(curve["theta_degrees"], {"model, along +x": curve["model_x_px"],
                                                   "model, along +y": curve["model_y_px"],
                                                   "pinhole part, fx tan(theta)": curve["pinhole_px"]},
                          title=f"{name}: radius against ray angle", x_label="ray angle from the optical axis (deg)",
                          y_label="distance from the principal point (px)")
    own = [item for item in images if item.camera == index]
    if own:
        picture = own[0].image
        scale = picture.shape[1] / camera.image_width
        behind = f"over {os.path.basename(own[0].path)}"
    else:
        picture = np.full((camera.image_height, camera.image_width, 3), 235, np.uint8)
        scale = 1.0
        behind = "over the image frame (no image given)"
    region = plots.coloured_points(picture, (outline + 0.5) * scale - 0.5, _ray_angles(model, outline),
                                   title=f"{name}: the valid-region outline, {behind}", unit="deg", radius=2)
    limit = f"{report.PINHOLE_LIMIT_DEG:g}"
    return [
        Figure(f"{name}-distortion", f"{name}: distortion", plots.png_bytes(heat),
               "How far each pixel is from where the pinhole part of the model (the same fx, fy, cx, cy) puts its ray; "
               "arrows from the pinhole position to the real one; the line is the outline of what the image sees "
               f"(the image border, or the edge of the lens's valid region); grey: no ray, or a ray over {limit} deg "
               "off the axis (no pinhole image)."),
        Figure(f"{name}-radial", f"{name}: radial curve", plots.png_bytes(radial),
               "The distance from the principal point of rays at each angle from the optical axis, up to the widest "
               "ray of the image, against the pinhole part's fx tan(theta)."),
        Figure(f"{name}-valid-region", f"{name}: valid region", plots.png_bytes(region),
               "The loop of pixels that bounds what the lens sees (the image border, pulled in where a border pixel "
               "has no ray), coloured by the angle of its ray from the optical axis."),
    ]


def image_figures(calibration: Calibration, images: Sequence[report.CameraImage], numbers: dict) -> list[Figure]:
    """Each image with the target corners found (coloured by their ray angle), and per camera the
    corners per coverage bucket."""
    out = []
    for item, found in zip(images, numbers["images"]):
        camera = calibration.cameras[item.camera]
        model = camera_model_from_json(camera.to_json(), f"cameras[{item.camera}]")
        corners = np.asarray(found["corner_pixels"], dtype=np.float64).reshape(-1, 2)
        scale = item.image.shape[1] / camera.image_width
        picture = plots.coloured_points(item.image, (corners + 0.5) * scale - 0.5, _ray_angles(model, corners),
                                        title=f"{found['file']} (cam{item.camera}): {len(corners)} target corners",
                                        unit="deg")
        out.append(Figure(f"image-{len(out)}", found["file"], plots.png_bytes(picture),
                          f"camera {item.camera}; the target corners found, coloured by the angle of their ray "
                          "from the optical axis."))
    for name, cover in numbers["coverage"].items():
        # the SDK report's grey picture: each bucket's fill (its count over the full count, at most 1)
        columns, rows = cover["grid"]
        width, height = cover["grid_image"]
        fill = np.minimum(np.asarray(cover["counts"], dtype=np.float64), cover["bucketFullCount"]) / cover["bucketFullCount"]
        u = np.minimum((np.arange(width) / width * columns).astype(int), columns - 1)
        v = np.minimum((np.arange(height) / height * rows).astype(int), rows - 1)
        index = cover["in_image_of"]
        camera = calibration.cameras[index]
        outline = None
        if (camera.image_width, camera.image_height) == (width, height):
            model = camera_model_from_json(camera.to_json(), f"cameras[{index}]")
            outline, _rays = field_of_view.outline(model, 256, f"cameras[{index}]")
        what = (f"cam{index}" if len(cover["cameraInds"]) == 1 else
                f"corners seen by {' and '.join(f'cam{i}' for i in cover['cameraInds'])} in one frame, in cam{index}'s image")
        heat = plots.heat_map(fill[v][:, u], title=f"{name}: {cover['fullBuckets']} of {cover['buckets']} buckets full "
                              f"({cover['bucketsCoverage']:.2f}, passes at {cover['threshold']:.2f})",
                              unit="of full", outline=outline, value_range=(0.0, 1.0))
        out.append(Figure(f"coverage-{name}", f"{name}: target-corner coverage (SDK report)", plots.png_bytes(heat),
                          f"The SDK calibration report's measure: {what}, counted in {columns} x {rows} buckets of "
                          f"camera 0's {width} x {height} image; a bucket is full at {cover['bucketFullCount']} "
                          "corners."))
    return out


# --------------------------------------------------------------------------------------------
# the stereo check's figures (issue 9's ``stereo_check(...)``): the hook


def _picture(value: Any, key: str) -> np.ndarray | None:
    """An image from a figure value: an array, PNG/JPEG bytes, or a path to an image file."""
    import cv2

    if isinstance(value, np.ndarray) and value.ndim in (2, 3) and min(value.shape[:2]) > 1:
        return value
    if isinstance(value, (bytes, bytearray)):
        picture = cv2.imdecode(np.frombuffer(bytes(value), np.uint8), cv2.IMREAD_COLOR)
        if picture is None:
            raise CalibrationError("not an encoded image", f"stereo_check.{key}")
        return picture
    if isinstance(value, (str, os.PathLike)) and Path(value).suffix.lower() in IMAGE_SUFFIXES:
        picture = cv2.imread(os.fspath(value), cv2.IMREAD_COLOR)
        if picture is None:
            raise CalibrationError(f"cannot read the image {os.fspath(value)!r}", f"stereo_check.{key}")
        return picture
    return None


def stereo_section(result: dict) -> tuple[dict, list[Figure]]:
    """What the page and the JSON show of a stereo check, from the dict ``stereo_check(...)``
    returns: every image in it (a figure: an array, encoded bytes or a path to an image file,
    at any depth of nesting, e.g. ``{"figures": {"pair": array}, "images": {"matches": "m.png"}}``)
    and every number, boolean and short text at its top level or under ``"numbers"`` (a table:
    ``vertical_disparity_rms_px``, ``matches``, ``passed``). A ``"passed"`` of False fails the
    report's verdict. ``"made_by"`` (text), if given, is printed under its figures instead of
    the report's own command."""
    if not isinstance(result, dict):
        raise CalibrationError(f"must be a dict, not {type(result).__name__}", "stereo_check")
    numbers: dict[str, Any] = {}
    figures: list[Figure] = []

    def walk(value, key: str, top: bool):
        picture = _picture(value, key)
        if picture is not None:
            title = key.split(".")[-1].replace("_", " ")
            figures.append(Figure(f"stereo-{len(figures)}", title, plots.png_bytes(picture),
                                  f"from the stereo check ({key})"))
        elif isinstance(value, dict):
            for name, inner in value.items():
                walk(inner, f"{key}.{name}", top=key == "numbers")
        elif isinstance(value, (list, tuple)) and value and all(_is_picture_like(v) for v in value):
            for number, inner in enumerate(value):
                walk(inner, f"{key}[{number}]", top=False)
        elif top and isinstance(value, (bool, int, float, np.floating, np.integer)):
            numbers[key.split(".")[-1]] = report.json_ready(value)
        elif top and isinstance(value, str) and len(value) <= 200 and key != "made_by":
            numbers[key.split(".")[-1]] = value

    for name, value in result.items():
        walk(value, str(name), top=True)
    section = {"numbers": numbers, "figures": [f.title for f in figures]}
    if isinstance(result.get("passed"), bool):
        section["passed"] = result["passed"]
    if isinstance(result.get("made_by"), str):
        section["made_by"] = result["made_by"]
    return section, figures


def _is_picture_like(value) -> bool:
    return isinstance(value, (np.ndarray, bytes, bytearray, str, os.PathLike))
