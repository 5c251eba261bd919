"""The report, start to end (no bpy): the numbers (``report``), the figures (``report_figures``)
and the page (``report_html``), written atomically. The rig's picture comes in as an image: drawn
with OpenCV by ``rig_picture.py`` (the command line), or rendered with Workbench by
``blender/report.py`` (the sidebar's Write Report).
"""

from __future__ import annotations

import os
import time
from typing import Callable, Sequence

import numpy as np

from ... import batch
from ...calibration import files
from .. import plots
from . import numbers as report, figures as report_figures, html as report_html
from ...calibration.document import Calibration
from ...errors import CalibrationError


#: how the rig's picture was made, for its caption: by ``rig_picture.py``, by ``blender/report.py``
DRAWN_WITH_OPENCV = "drawn with OpenCV"
RENDERED_WITH_WORKBENCH = "rendered with Blender's Workbench"


def made_by(command: str, blender: str = "") -> dict:
    """What made the report and its figures: the command, this extension's, OpenCV's and
    Blender's versions, and when (UTC)."""
    import cv2

    versions = [f"Camera-IMU Calibration {report.extension_version()}", f"OpenCV {cv2.__version__}"]
    if blender:
        versions.append(f"Blender {blender}")
    return {"command": command, "versions": versions, "text": f"{command} ({', '.join(versions)})",
            "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def make(calibration: Calibration, *, source: str, command: str, blender: str = "", base: Calibration | None = None,
         base_name: str = "", thresholds: report.Thresholds = report.Thresholds(),
         images: Sequence[report.CameraImage] = (), target=None, rig_picture: np.ndarray | None = None,
         no_picture: str = "", stereo_check: dict | None = None,
         picture_made: str = DRAWN_WITH_OPENCV) -> tuple[dict, str]:
    """``(numbers, page)``: the report's numbers (JSON-ready, what ``--json`` prints) and the HTML.
    ``no_picture`` says why there is no ``rig_picture``, ``picture_made`` how it was made
    (``DRAWN_WITH_OPENCV``, ``RENDERED_WITH_WORKBENCH``)."""
    numbers = report.compute(calibration, base=base, thresholds=thresholds, images=images, target=target,
                             source=source, base_name=base_name)
    numbers["made_by"] = made_by(command, blender)
    numbers["rig"]["no_picture"] = no_picture or None
    figures: dict[str, list[report_html.Figure]] = {}
    if rig_picture is not None:
        figures["rig"] = [report_html.Figure(
            "rig", "The rig", plots.png_bytes(rig_picture),
            "The IMU, each camera with its OpenCV axes (X red, Y green, Z blue) and its true field-of-view cone "
            "(blue: the rays of the image border or the lens's valid-region edge, from the camera model), and the "
            f"output frame; {picture_made}.")]
    for index in range(len(calibration.cameras)):
        figures[f"cam{index}"] = report_figures.camera_figures(calibration, index, images)
    if numbers["images"] is not None:
        figures["images"] = report_figures.image_figures(calibration, images, numbers["images"])
    numbers["stereo_check"] = None
    if stereo_check is not None:
        numbers["stereo_check"], figures["stereo"] = report_figures.stereo_section(stereo_check)
        if numbers["stereo_check"].get("passed") is False:
            numbers["passed"] = False
    numbers = report.json_ready(numbers)
    return numbers, report_html.render(numbers, figures)


def for_json(numbers: dict) -> dict:
    """The numbers without the per-image corner positions (the page shows their counts)."""
    out = dict(numbers)
    if out.get("images"):
        out["images"] = dict(out["images"], images=[{k: v for k, v in item.items() if k != "corner_pixels"}
                                                    for item in out["images"]["images"]])
    return out


def verdict_text(numbers: dict) -> str:
    changes = numbers["changes"]
    parts = []
    if changes is None:
        parts.append("no base")
    elif changes["passed"]:
        parts.append(f"PASS against {changes['base']}")
    else:
        parts.append(f"FAIL against {changes['base']}: {', '.join(changes['failed'])}")
    if numbers.get("stereo_check") and "passed" in numbers["stereo_check"]:
        parts.append("stereo check " + ("passed" if numbers["stereo_check"]["passed"] else "FAILED"))
    sdk = numbers.get("sdk_report") or {}
    if sdk.get("passed") is not None:
        failed = sdk_failures(sdk)
        parts.append("SDK report checks " + ("PASS" if sdk["passed"] else "FAIL: " + ", ".join(failed)))
    rig = numbers["rig"]
    if rig["baseline_mm"] is not None:
        parts.append(f"baseline {rig['baseline_mm']:.3f} mm, vergence {rig['vergence_degrees']:.4f} deg")
    return "; ".join(parts)


def sdk_failures(sdk: dict) -> list[str]:
    """What failed of the SDK report's checks, in words."""
    return (sdk.get("extrinsics") or {}).get("failed", []) + [
        f"{c['name']} coverage {c['bucketsCoverage']:.3f}, not >= {c['threshold']:.2f}"
        for c in sdk.get("coverage") or () if not c["passed"]]


def _failed_path(numbers: dict) -> str:
    """The JSON path of the first thing that failed: ``cameras[1].imuToCamera``, the pair, the
    stereo check, or (when it is required) the SDK report's checks."""
    changes = numbers["changes"]
    if changes is not None:
        for camera in changes["cameras"]:
            if not camera["passed"]:
                return f"cameras[{camera['camera']}].imuToCamera"
        if any(not pair["passed"] for pair in changes["pairs"]):
            return "cameras[1].imuToCamera"  # T_0->1 = imuToCamera_1 . imuToCamera_0^-1
    if (numbers.get("stereo_check") or {}).get("passed") is False:
        return "stereo_check"
    sdk = numbers.get("sdk_report") or {}
    for entry in (sdk.get("extrinsics") or {}).get("pairs", []):
        if not entry["passed"]:
            return f"cameras[{entry['cameraInds'][-1]}].imuToCamera"  # a pair: its second camera's
    return "images"  # the SDK report's coverage


def report_file(path: str, output: str, *, command: str, base_path: str | None = None,
                image_paths: Sequence[str] = (), target_path: str | None = None,
                thresholds: report.Thresholds = report.Thresholds(),
                picture: Callable[[Calibration, str], np.ndarray] | None = None, blender: str = "",
                stereo_check: dict | None = None, stereo_left: Sequence[str] = (),
                stereo_right: Sequence[str] = (), picture_made: str = DRAWN_WITH_OPENCV) -> batch.FileResult:
    """The command line's ``report``: read everything, write the page to ``output``; the result
    is ok when the verdict passed (the page is written either way). ``stereo_left`` and
    ``stereo_right`` (files or globs, paired by sorted name) are checked with
    ``stereo_check.stereo_check`` and the check's figures and numbers shown on the page.
    ``picture(calibration, name)`` makes the rig's picture (``picture_made`` says how)."""
    def work(_):
        files.check_output(output)
        calibration, _fmt = batch.load_any(path)
        name = os.path.basename(path)
        base = base_name = None
        if base_path:
            base, _fmt = batch.load_any(base_path)
            base_name = os.path.basename(base_path)
        target = None
        if target_path:
            from ...calibration.formats import kalibr_target

            target = kalibr_target.load(target_path)
        images = report.assign_images(calibration, list(image_paths))
        stereo = stereo_check
        if stereo_left or stereo_right:
            stereo = _stereo_check_of(calibration, stereo_left, stereo_right)
        rig_picture, no_picture = None, ""
        if picture is not None:
            try:
                rig_picture = picture(calibration, os.path.splitext(name)[0])
            except CalibrationError as err:  # a rig it cannot picture: the rest of the report still holds
                no_picture = err.message if not err.path else f"{err.path}: {err.message}"
        numbers, page = make(calibration, source=name, command=command, blender=blender, base=base,
                             base_name=base_name or "", thresholds=thresholds, images=images, target=target,
                             rig_picture=rig_picture, no_picture=no_picture, stereo_check=stereo,
                             picture_made=picture_made)
        files.write_text_atomic(output, page)
        result = batch.FileResult(path, bool(numbers["passed"]), "report", outputs=[output],
                                  details={"summary": verdict_text(numbers), "passed": bool(numbers["passed"]),
                                           "report": for_json(numbers)})
        if not numbers["passed"]:
            result.error = CalibrationError(f"verdict FAIL: {verdict_text(numbers)}", _failed_path(numbers), name)
        return result

    return batch.run_each([path], work)[0]


def _stereo_check_of(calibration: Calibration, lefts: Sequence[str], rights: Sequence[str]) -> dict:
    """What the page shows of a stereo check of these image pairs: its verdict, main numbers
    and the figures over all pairs (the rectified pair with its lines, the matches, the
    histogram)."""
    from .. import stereo_check as check

    left_files, right_files = check.images_in(lefts, "--left"), check.images_in(rights, "--right")
    if len(left_files) != len(right_files):
        raise CalibrationError(f"{len(left_files)} left and {len(right_files)} right images: they are paired "
                               "by sorted name", "--right")
    checked = check.stereo_check(calibration, left_files, right_files)
    shown = {"passed": checked["passed"], "numbers": checked["numbers"]}
    shown["figures"] = {name: checked["figures"][name] for name in ("pair", "matches", "histogram")
                        if name in checked["figures"]}
    return shown

