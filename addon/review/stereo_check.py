"""Review a calibration against images: undistorted photos, rectified pairs, vertical disparity.

* :func:`undistort_image` takes a photo of one camera to the pinhole its Blender camera shows
  (``intrinsics.pinhole_part``: the calibration's fx, fy, cx, cy), so that a CAD model seen
  through that Blender camera overlays it.
* :func:`stereo_check` rectifies image pairs with the exact maps of ``rectification``, matches
  features between the rectified images (OpenCV SIFT or ORB, Lowe's ratio test, then RANSAC on
  the epipolar constraint of a fundamental matrix fitted to the matches themselves, so that
  wrong matches go and a wrong calibration does not hide), and measures how far the matches
  are from the same row: the vertical disparity ``dy = y_right - y_left``. For a vertical pair
  (epipolar lines are columns) it is the offset across the columns, ``x_right - x_left``.

No bpy here; OpenCV is imported by the functions that use it. Every output file is written
atomically, and only after every input was read and checked.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Sequence

import numpy as np

from ..lenses import camera_models, intrinsics
from ..calibration import files
from . import rectification
from ..calibration.document import Calibration
from ..errors import CalibrationError, join_path

__all__ = [
    "read_image",
    "undistort_image",
    "undistort_files",
    "stereo_check",
    "disparity_statistics",
    "match_features",
    "rectification_figures",
    "kept_fraction",
    "DEFAULT_THRESHOLD_PX",
    "LINE_SPACING_PX",
    "METHODS",
]

#: a pair passes when the RMS vertical disparity of its matches is at most this (pixels)
DEFAULT_THRESHOLD_PX = 0.5
#: the pair image shows epipolar lines this far apart
LINE_SPACING_PX = 32
METHODS = ("SIFT", "ORB")
#: Lowe's ratio test: best match / second best distance
DEFAULT_RATIO = 0.75
#: RANSAC on the fundamental matrix of the matches: inlier distance to the epipolar line (px)
RANSAC_THRESHOLD_PX = 1.0
#: OpenCV's RNG seed for matching (the same figures for the same pair, run after whatever else)
MATCH_SEED = 20260611
#: features detected per image at most
MAX_FEATURES = 5000
#: fewer matches than this measure nothing (the fundamental matrix needs 8)
MIN_MATCHES = 8
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


# --------------------------------------------------------------------------------------------
# images in and out


def read_image(path, field: str = "image") -> np.ndarray:
    """An 8- or 16-bit PNG, JPEG or TIFF as it is stored (grey, BGR or BGRA). Raises
    CalibrationError naming the file and ``field`` when it is missing or not an image."""
    import cv2

    path = os.fspath(path)
    name = os.path.basename(path)
    if not os.path.isfile(path):
        raise CalibrationError("no such file", field, name)
    data = np.frombuffer(files.read_input(path), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None or image.ndim not in (2, 3) or image.size == 0:
        raise CalibrationError("cannot read it as an image (PNG, JPEG or TIFF, 8 or 16 bits)", field, name)
    if image.dtype not in (np.uint8, np.uint16):
        raise CalibrationError(f"{image.dtype} pixels: only 8- and 16-bit images", field, name)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    return image


def write_image(path, image: np.ndarray) -> None:
    """Write ``image`` (the format from the extension; PNG and TIFF keep 16 bits) so that an
    existing file is only replaced by a complete new one (``files.write_image``)."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    files.write_image(path, image, "an image")


def _check_size(image: np.ndarray, camera, camera_path: str, name: str) -> None:
    height, width = image.shape[:2]
    if (width, height) != (camera.image_width, camera.image_height):
        raise CalibrationError(
            f"the image is {width}x{height}, the calibration's camera is {camera.image_width}x{camera.image_height}",
            join_path(camera_path, "imageWidth" if width != camera.image_width else "imageHeight"), name)


def _grey8(image: np.ndarray) -> np.ndarray:
    """8-bit grey for the feature detectors (16 bits scaled down)."""
    import cv2

    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return image


def _bgr8(image: np.ndarray) -> np.ndarray:
    import cv2

    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


# --------------------------------------------------------------------------------------------
# undistortion to the Blender camera's pinhole


def _camera(calibration: Calibration, index, what: str = "camera"):
    cameras = calibration.cameras
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(cameras):
        raise CalibrationError(f"no {what} {index!r} (the calibration has {len(cameras)})", "cameras")
    return cameras[int(index)]


def blender_pinhole(camera):
    """The undistorted pinhole model of a ``Camera`` entry's Blender camera."""
    part = intrinsics.pinhole_part(camera)
    return camera_models.pinhole(part.width, part.height, part.fx, part.fy, part.cx, part.cy)


def undistort_map(camera, path: str = "camera") -> np.ndarray:
    """The remap table from a ``Camera`` entry's image to its Blender camera's pinhole
    (``path``, e.g. ``cameras[0]``, names it in errors)."""
    from ..lenses.maps import undistort_rectify_map

    model = camera_models.camera_model_from_json(camera.to_json(), path)
    return undistort_rectify_map(model, blender_pinhole(camera))


def undistort_image(camera, image: np.ndarray, name: str = "image", table: np.ndarray | None = None,
                    path: str = "camera") -> np.ndarray:
    """``image`` (taken by the ``Camera`` entry ``camera``, at its calibrated size) at the Blender
    camera's pinhole; same type and channels, black where the lens saw nothing."""
    import cv2

    _check_size(image, camera, path, name)
    table = undistort_map(camera, path) if table is None else table
    return cv2.remap(image, table, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def undistort_files(calibration_path, camera_index: int, image_paths: Sequence[str], out_dir: str):
    """``calibration undistort CALIB --camera N IMAGE... -o DIR``: one ``FileResult`` per image,
    each written to ``DIR/<name>`` (PNG keeps 16 bits), in the image's folder mirrored under DIR
    (``batch.output_in_folder``); two images that would write one file both fail. A bad
    calibration or camera fails all."""
    from .. import batch

    try:
        files.check_output_folder(out_dir)
        calibration, _ = batch.load_any(calibration_path)
        camera = _camera(calibration, camera_index)
        camera_path = join_path("cameras", int(camera_index))
        table = undistort_map(camera, camera_path)
        paths = images_in(image_paths, "IMAGE", sort=False)
    except CalibrationError as err:
        return [batch.FileResult(os.fspath(calibration_path), False,
                                 error=err.with_file(os.path.basename(os.fspath(calibration_path))))]
    root = batch.common_folder(paths)

    def plan(path):
        name = os.path.basename(path)
        target = batch.output_in_folder(path, out_dir, name, root)

        def finish():
            image = read_image(path, "IMAGE")
            out = undistort_image(camera, image, name, table, camera_path)
            write_image(target, out)
            height, width = out.shape[:2]
            return batch.FileResult(path, True, "image", outputs=[target],
                                    details={"summary": f"camera {camera_index}, {width}x{height}, {out.dtype}",
                                             "camera": camera_index})

        return batch.Planned([target], finish)

    return batch.run_planned(paths, plan, into_folder=True)


# --------------------------------------------------------------------------------------------
# matching and measuring


def match_features(left: np.ndarray, right: np.ndarray, method: str = "SIFT", ratio: float = DEFAULT_RATIO,
                   ransac_px: float = RANSAC_THRESHOLD_PX, refine: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Matched points ``(N, 2)`` in the left and right image: ``method`` features, nearest
    neighbours passing Lowe's ratio test, with ``refine`` each right point refined to
    where the left point's patch matches (``_refine``), then the RANSAC inliers of a fundamental
    matrix fitted to them (an empty pair of arrays when fewer than 8 survive)."""
    import cv2

    if method not in METHODS:
        raise CalibrationError(f"method must be one of {', '.join(METHODS)}, not {method!r}", "method")
    # FLANN's randomised trees and RANSAC draw from OpenCV's RNG, whose state is whatever ran
    # before in this thread: seeded, one pair gives the same matches in every process
    cv2.setRNGSeed(MATCH_SEED)
    if method == "SIFT":
        detector = cv2.SIFT_create(nfeatures=MAX_FEATURES)
        # FLANN's k-d trees: a tenth of the brute-force time for thousands of SIFT descriptors
        matcher = cv2.FlannBasedMatcher({"algorithm": 1, "trees": 4}, {"checks": 64})
    else:
        detector = cv2.ORB_create(nfeatures=MAX_FEATURES, fastThreshold=10)
        matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    grey = [_grey8(left), _grey8(right)]
    (kl, dl), (kr, dr) = (detector.detectAndCompute(g, None) for g in grey)
    empty = np.zeros((0, 2))
    if dl is None or dr is None or len(kl) < 2 or len(kr) < 2:
        return empty, empty
    pairs = [(m.queryIdx, m.trainIdx) for m, *rest in (f for f in matcher.knnMatch(dl, dr, k=2) if f)
             if rest and m.distance < ratio * rest[0].distance]
    if len(pairs) < MIN_MATCHES:
        return empty, empty
    pl = np.array([kl[i].pt for i, _ in pairs], dtype=np.float64)
    pr = np.array([kr[j].pt for _, j in pairs], dtype=np.float64)
    if refine:
        pl, pr = _refine(grey[0], grey[1], pl, pr)
        if len(pl) < MIN_MATCHES:
            return empty, empty
    _, inliers = cv2.findFundamentalMat(pl, pr, cv2.FM_RANSAC, ransac_px, 0.9999, 5000)
    if inliers is None:
        return empty, empty
    keep = inliers.ravel().astype(bool)
    return pl[keep], pr[keep]


def _refine(left, right, points_left, points_right):
    """The right point of each match where the patch around the left point matches best
    (Lucas-Kanade from the feature match, 1/1000 px): a descriptor match locates a feature to
    a tenth of a pixel or so, a patch to a few hundredths. Tracked back to the left image, a
    match whose patch does not return within 0.1 px is dropped (an edge, an occlusion)."""
    import cv2

    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-3)
    options = dict(winSize=(15, 15), maxLevel=0, criteria=criteria, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    start_left = points_left.astype(np.float32).reshape(-1, 1, 2)
    start_right = points_right.astype(np.float32).reshape(-1, 1, 2)
    forward, ok_forward, _ = cv2.calcOpticalFlowPyrLK(left, right, start_left, start_right.copy(), **options)
    back, ok_back, _ = cv2.calcOpticalFlowPyrLK(right, left, forward, start_left.copy(), **options)
    forward, back = forward.reshape(-1, 2).astype(np.float64), back.reshape(-1, 2).astype(np.float64)
    keep = (ok_forward.ravel() == 1) & (ok_back.ravel() == 1)
    keep &= np.linalg.norm(back - points_left, axis=1) < 0.1
    keep &= np.linalg.norm(forward - points_right, axis=1) < 2.0  # the patch stayed on the matched feature
    return points_left[keep], forward[keep]


def disparity_statistics(offsets: np.ndarray, threshold_px: float = DEFAULT_THRESHOLD_PX) -> dict[str, Any]:
    """The report's figures for the offsets across the epipolar lines (``dy``, px)."""
    d = np.asarray(offsets, dtype=np.float64).reshape(-1)
    if d.size == 0:
        return {"matches": 0, "vertical_disparity_rms_px": None, "vertical_disparity_median_px": None,
                "vertical_disparity_p95_px": None, "vertical_disparity_mean_px": None,
                "vertical_disparity_max_px": None, "passed": False}
    rms = float(np.sqrt(np.mean(d * d)))
    return {
        "matches": int(d.size),
        "vertical_disparity_rms_px": rms,
        "vertical_disparity_median_px": float(np.median(d)),
        "vertical_disparity_p95_px": float(np.percentile(np.abs(d), 95)),
        "vertical_disparity_mean_px": float(np.mean(d)),
        "vertical_disparity_max_px": float(np.max(np.abs(d))),
        "passed": bool(rms <= threshold_px),
    }


# --------------------------------------------------------------------------------------------
# what the rectification did


def kept_fraction(result: rectification.StereoRectification, k: int, step: int = 4) -> float:
    """Fraction of camera k's pixels (every ``step``-th, across and down) that land inside the
    rectified image."""
    model = result.source_models[k]
    u = np.arange(0.0, model.width, step)
    v = np.arange(0.0, model.height, step)
    grid = np.column_stack([np.tile(u, v.size), np.repeat(v, u.size)])
    with np.errstate(invalid="ignore"):
        p = result.source_to_rectified(k, grid)
        inside = ((p[:, 0] >= -0.5) & (p[:, 0] <= result.width - 0.5)
                  & (p[:, 1] >= -0.5) & (p[:, 1] <= result.height - 0.5))
    return float(np.count_nonzero(inside)) / float(len(grid))


def rectification_figures(result: rectification.StereoRectification) -> dict[str, Any]:
    """What a reviewer reads off a rectification: each ``R_i`` as angle and axis (degrees), the
    rectified baseline, ``f_pin``, the fraction of each camera's pixels kept."""
    rotations = []
    for k, rotation in enumerate(result.rotations):
        vector = rectification.rotation_vector(rotation)
        angle = float(np.linalg.norm(vector))
        axis = (vector / angle).tolist() if angle > 0 else [0.0, 0.0, 1.0]
        rotations.append({"camera": (result.left, result.right)[k], "angle_deg": math.degrees(angle), "axis": axis,
                          "matrix": np.asarray(rotation).tolist()})
    return {
        "left": result.left,
        "right": result.right,
        "alpha": result.alpha,
        "rotations": rotations,
        "baseline_m": result.baseline,
        "translation": np.asarray(result.translation).tolist(),
        "focal_px": result.focal,
        "principal_point_px": [result.cx, result.cy],
        "image_size": [result.width, result.height],
        "kept_fraction": [kept_fraction(result, 0), kept_fraction(result, 1)],
        "epipolar_lines": "columns" if result.vertical else "rows",
        "summary": result.summary(),
    }


# --------------------------------------------------------------------------------------------
# figures


def pair_figure(left: np.ndarray, right: np.ndarray, vertical: bool = False,
                spacing: int = LINE_SPACING_PX) -> np.ndarray:
    """The rectified pair side by side (above each other for a vertical pair) with an epipolar
    line every ``spacing`` px: rows for a horizontal pair, columns for a vertical one."""
    import cv2

    from . import plots

    images = [_bgr8(left), _bgr8(right)]
    if vertical:  # side by side after a transpose: the lines become columns, the pair stacked
        figure = plots.side_by_side([np.ascontiguousarray(i.transpose(1, 0, 2)) for i in images])
    else:
        figure = plots.side_by_side(images)
    figure = np.ascontiguousarray(figure)
    for y in range(spacing // 2, figure.shape[0], spacing):
        cv2.line(figure, (0, y), (figure.shape[1] - 1, y), (0, 255, 0), 1, cv2.LINE_AA)
    if vertical:
        figure = np.ascontiguousarray(figure.transpose(1, 0, 2))
    return figure


def _offset_name(vertical: bool) -> tuple[str, str]:
    """(symbol, definition) of the offset across the epipolar lines."""
    return ("dx", "dx = x_right - x_left") if vertical else ("dy", "dy = y_right - y_left")


def matches_figure(left: np.ndarray, points: np.ndarray, offsets: np.ndarray, threshold_px: float,
                   title: str = "", vertical: bool = False) -> np.ndarray:
    """The matches coloured by |dy| over the left rectified image, beside the histogram of dy
    (dx for a vertical pair)."""
    from . import plots

    symbol, _ = _offset_name(vertical)
    magnitude = np.abs(offsets)
    vmax = max(float(np.percentile(magnitude, 99)) if magnitude.size else 0.0, 2.0 * threshold_px)
    dots = plots.coloured_points(_bgr8(left), points, magnitude, vmax=vmax,
                                 title=title or f"|{symbol}| of {len(points)} matches", unit="px")
    limit = max(float(np.max(magnitude)) if magnitude.size else 0.0, threshold_px) * 1.05
    histogram = histogram_figure(offsets, threshold_px, limit, size=(max(480, dots.shape[0] * 8 // 5), dots.shape[0]),
                                 vertical=vertical)
    return plots.side_by_side([dots, histogram])


def histogram_figure(offsets: np.ndarray, threshold_px: float, limit: float | None = None,
                     size=(640, 400), vertical: bool = False) -> np.ndarray:
    """The histogram of the offsets across the epipolar lines, the threshold marked."""
    from . import plots

    _, definition = _offset_name(vertical)
    if limit is None:
        limit = max(float(np.max(np.abs(offsets))) if len(offsets) else 0.0, threshold_px) * 1.05
    rms = float(np.sqrt(np.mean(np.square(offsets)))) if len(offsets) else float("nan")
    what = "offset across the epipolar columns" if vertical else "vertical disparity"
    return plots.histogram(offsets, bins=40, value_range=(-limit, limit),
                           title=f"{what}: RMS {rms:.3f} px, {len(offsets)} matches",
                           x_label=f"{definition} (px)", size=size, threshold=threshold_px)


# --------------------------------------------------------------------------------------------
# the check


def _pair_names(count: int, k: int) -> str:
    return "" if count == 1 else f"pair_{k + 1:03d}"


def stereo_check(calibration: Calibration, left_images: Sequence, right_images: Sequence,
                 out_dir: str | None = None, *, left: int = 0, right: int = 1, alpha: float = 0.0,
                 method: str = "SIFT", ratio: float = DEFAULT_RATIO, threshold_px: float = DEFAULT_THRESHOLD_PX,
                 names: Sequence[tuple[str, str]] | None = None, write_calibration: bool = True,
                 rectified: rectification.StereoRectification | None = None) -> dict[str, Any]:
    """Check ``calibration``'s stereo pair ``left``, ``right`` against image pairs.

    ``left_images`` and ``right_images`` are file paths or image arrays (as ``read_image``
    returns them), paired in order. Each pair is rectified with the exact maps, its features
    matched, and the offsets of the matches across the epipolar lines measured; the figures
    are over every pair's matches together. Returns a dict:

    * ``report``: JSON-able, ``passed`` (RMS at most ``threshold_px``), ``vertical_disparity_rms_px``,
      ``..._median_px`` (signed), ``..._p95_px`` (of |dy|), ``..._mean_px``, ``..._max_px``,
      ``matches``, ``threshold_px``, ``method``, ``rectification`` (``rectification_figures``),
      ``pairs`` (the same figures and the image paths of each pair), ``images`` (paths written),
      ``seconds``;
    * ``passed`` and ``numbers`` (the report's main figures), for a report page;
    * ``figures``: ``histogram`` (all matches), ``pair`` and ``matches`` (``pair_001_pair`` ... for
      several pairs); per pair, in ``pairs[k]["figures"]``: ``left_rectified``, ``right_rectified``,
      ``pair`` (with the lines), ``matches`` (images as uint8 / uint16 BGR arrays);
    * ``rectification``: the ``StereoRectification``.

    With ``out_dir`` it writes there ``left_rectified.png``, ``right_rectified.png``,
    ``pair.png``, ``matches.png`` (in ``pair_001/`` ... when there are several pairs), the
    rectified ``calibration.json`` and ``report.json``, each atomically, after every input was
    read. Bad input raises CalibrationError naming the file and field, and writes nothing.
    """
    started = time.perf_counter()
    if method not in METHODS:
        raise CalibrationError(f"method must be one of {', '.join(METHODS)}, not {method!r}", "method")
    if not (isinstance(threshold_px, (int, float)) and math.isfinite(threshold_px) and threshold_px > 0):
        raise CalibrationError(f"the threshold must be a positive number of pixels, not {threshold_px!r}", "threshold")
    if not 0.0 < ratio <= 1.0:
        raise CalibrationError(f"the ratio test's ratio must be in (0, 1], not {ratio!r}", "ratio")
    left_images, right_images = list(left_images), list(right_images)
    if not left_images or len(left_images) != len(right_images):
        raise CalibrationError(f"{len(left_images)} left and {len(right_images)} right images: give one right image "
                               "for each left image", "right" if left_images else "left")
    cam_left, cam_right = _camera(calibration, left, "left camera"), _camera(calibration, right, "right camera")
    result = rectified or rectification.stereo_rectify(calibration, left, right, alpha)

    # every input read and checked before anything is computed or written
    pairs_in = []
    for k, (a, b) in enumerate(zip(left_images, right_images)):
        label = names[k] if names else None
        images = []
        for side, item, camera, index in (("left", a, cam_left, left), ("right", b, cam_right, right)):
            if isinstance(item, np.ndarray):
                name = (label[0] if side == "left" else label[1]) if label else f"{side} image {k + 1}"
                image = item
            else:
                name = os.path.basename(os.fspath(item))
                image = read_image(item, side)
            _check_size(image, camera, join_path("cameras", index), name)
            images.append((name, image))
        pairs_in.append(images)

    count = len(pairs_in)
    pairs, all_offsets = [], []
    axis = result.axis
    across = 1 - axis  # the coordinate that must agree: y for a horizontal pair, x for a vertical one
    for k, ((left_name, left_image), (right_name, right_image)) in enumerate(pairs_in):
        rect_left, rect_right = rectification.rectify_images(result, left_image, right_image)
        points_left, points_right = match_features(rect_left, rect_right, method, ratio)
        if len(points_left) < MIN_MATCHES:
            raise CalibrationError(
                f"{len(points_left)} feature matches between the rectified images of {left_name} and {right_name} "
                f"(at least {MIN_MATCHES} needed): too little texture, or the two images are not a pair",
                "matches", left_name)
        offsets = points_right[:, across] - points_left[:, across]
        all_offsets.append(offsets)
        stats = disparity_statistics(offsets, threshold_px)
        figures = {
            "left_rectified": rect_left,
            "right_rectified": rect_right,
            "pair": pair_figure(rect_left, rect_right, result.vertical),
            "matches": matches_figure(rect_left, points_left, offsets, threshold_px,
                                      f"|{_offset_name(result.vertical)[0]}| of {len(offsets)} matches, {left_name}",
                                      result.vertical),
        }
        pairs.append({"left": left_name, "right": right_name, **stats, "figures": figures,
                      "points_left": points_left, "points_right": points_right, "images": {}})

    offsets = np.concatenate(all_offsets)
    report: dict[str, Any] = disparity_statistics(offsets, threshold_px)
    report.update({
        "threshold_px": float(threshold_px),
        "method": method,
        "ratio": float(ratio),
        "epipolar_lines": "columns" if result.vertical else "rows",
        "rectification": rectification_figures(result),
    })
    figures = {"histogram": histogram_figure(offsets, threshold_px, vertical=result.vertical)}

    images: dict[str, str] = {}
    if out_dir is not None:
        out_dir = os.fspath(out_dir)
        for k, pair in enumerate(pairs):
            folder = os.path.join(out_dir, _pair_names(count, k))
            for key in ("left_rectified", "right_rectified", "pair", "matches"):
                target = os.path.join(folder, f"{key}.png")
                write_image(target, pair["figures"][key])
                pair["images"][key] = target
        if count > 1:
            images["histogram"] = os.path.join(out_dir, "histogram.png")
            write_image(images["histogram"], figures["histogram"])
        if write_calibration:
            from ..calibration import json_text

            images["calibration"] = os.path.join(out_dir, "calibration.json")
            json_text.dump(result.rectified, images["calibration"])
    report["pairs"] = [{k: v for k, v in p.items() if k not in ("figures", "points_left", "points_right")}
                       for p in pairs]
    report["images"] = images
    report["seconds"] = time.perf_counter() - started
    if out_dir is not None:
        import json

        images["report"] = os.path.join(out_dir, "report.json")
        report["seconds"] = time.perf_counter() - started
        files.write_text_atomic(images["report"], json.dumps(report, indent=2) + "\n")
    # the figures of every pair by name too, and the verdict and numbers at the top: what a
    # report page takes (addon.report_figures.stereo_section)
    for k, pair in enumerate(pairs):
        prefix = "" if count == 1 else f"{_pair_names(count, k)}_"
        figures[f"{prefix}pair"] = pair["figures"]["pair"]
        figures[f"{prefix}matches"] = pair["figures"]["matches"]
    numbers = {key: report[key] for key in ("matches", "vertical_disparity_rms_px", "vertical_disparity_median_px",
                                            "vertical_disparity_p95_px", "threshold_px", "method", "epipolar_lines")}
    return {"passed": report["passed"], "numbers": numbers, "report": report, "figures": figures, "pairs": pairs,
            "rectification": result}


def images_in(patterns: Sequence[str], field: str, sort: bool = True) -> list[str]:
    """Files of a ``--left`` / ``--right`` argument: globs expanded, folders' images; all sorted
    (the pairing order), or with ``sort=False`` in the order given (each glob sorted)."""
    import glob

    from .. import batch

    found = []
    for pattern in patterns:
        if os.path.isdir(pattern):
            expanded = sorted(os.path.join(pattern, n) for n in os.listdir(pattern)
                              if n.lower().endswith(IMAGE_EXTENSIONS) and not n.startswith("."))
        elif glob.has_magic(pattern):
            expanded = [p for p in batch.expand_inputs([pattern]) if os.path.isfile(p)]
        else:
            expanded = [pattern]  # a missing file is reported by read_image, naming it
        if not expanded:
            raise CalibrationError(f"no image matches {pattern!r}", field)
        found.extend(expanded)
    return sorted(found) if sort else found


def stereo_check_files(calibration_path: str, left_patterns: Sequence[str], right_patterns: Sequence[str],
                       out_dir: str, **options):
    """``calibration stereo-check CALIB --left L --right R -o DIR``: the report of
    :func:`stereo_check` as a ``FileResult`` (``ok`` only when the check passed)."""
    from .. import batch

    name = os.path.basename(calibration_path)
    try:
        files.check_output_folder(out_dir)
        calibration, found = batch.load_any(calibration_path)
        lefts, rights = images_in(left_patterns, "--left"), images_in(right_patterns, "--right")
        if len(lefts) != len(rights):
            raise CalibrationError(f"{len(lefts)} left and {len(rights)} right images: they are paired by sorted name",
                                   "--right")
        checked = stereo_check(calibration, lefts, rights, out_dir, **options)
    except CalibrationError as err:
        return batch.FileResult(calibration_path, False, error=err if err.file else err.with_file(name))
    except OSError as err:
        error = CalibrationError(f"cannot write: {err.strerror or err}", "-o", os.path.basename(out_dir))
        return batch.FileResult(calibration_path, False, error=error)
    report = checked["report"]
    verdict = "passed" if report["passed"] else "FAILED"
    summary = (f"{verdict}: vertical disparity RMS {report['vertical_disparity_rms_px']:.3f} px "
               f"(threshold {report['threshold_px']:g}), median {report['vertical_disparity_median_px']:+.3f} px, "
               f"p95 {report['vertical_disparity_p95_px']:.3f} px, {report['matches']} matches in "
               f"{len(lefts)} pair(s), {report['seconds']:.2f} s")
    outputs = [p for pair in report["pairs"] for p in pair["images"].values()] + list(report["images"].values())
    result = batch.FileResult(calibration_path, report["passed"], found, outputs=outputs,
                              details={"summary": summary, **report})
    if not report["passed"]:
        result.error = CalibrationError(summary, "vertical_disparity_rms_px", name)
    return result
