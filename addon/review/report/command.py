"""The command line's ``report`` (no bpy): the options the parser gives (``args``) to
``page.report_file``, with the rig's picture drawn by the core (``rig_picture``), so the report
needs no Blender and is the same whichever command line runs it."""

from __future__ import annotations

from typing import Callable

import numpy as np

from ... import batch
from ...calibration.document import Calibration
from . import numbers as report, page as report_page, rig_picture

#: how the picture of the rig is made: ``picture(calibration, name, width, height)``, a BGR image
Picture = Callable[[Calibration, str, int, int], np.ndarray]


def opencv_picture(calibration: Calibration, _name: str, width: int, height: int) -> np.ndarray:
    """The rig's picture drawn with OpenCV (``rig_picture.rig_picture``)."""
    return rig_picture.rig_picture(calibration, width, height)


def thresholds_of(args) -> report.Thresholds:
    """The verdict's limits the options give: the manual's (``--indoor``, ``--max-...``) and the
    SDK report's (``--sdk-...``, ``--require-sdk-report``)."""
    sdk = {name: getattr(args, f"sdk_{name}") for name in report.SdkThresholds.__dataclass_fields__
           if getattr(args, f"sdk_{name}", None) is not None}
    return report.Thresholds(indoor=args.indoor, max_rotation_deg=args.max_rotation_deg,
                             max_translation_mm=args.max_translation_mm,
                             max_pair_rotation_deg=args.max_pair_rotation_deg,
                             max_pair_translation_mm=args.max_pair_translation_mm,
                             sdk=report.SdkThresholds(**sdk), require_sdk_report=args.require_sdk_report)


def report_command(args, picture: Picture | None = None, *,
                   picture_made: str = report_page.DRAWN_WITH_OPENCV, blender: str = "") -> batch.FileResult:
    """``report``: the page of ``args.input`` written to ``args.output``. ``picture`` makes the
    rig's picture (default ``opencv_picture``; ``blender.report.rig_picture_of`` renders it with
    Workbench), ``picture_made``
    says how for its caption; ``blender`` is the Blender version that made the report, when one
    did (for what made it)."""
    width, height = args.picture_size
    picture = picture or opencv_picture
    return report_page.report_file(
        args.input, args.output, command=args.command_line, base_path=args.base, image_paths=args.images,
        target_path=args.target, thresholds=thresholds_of(args), stereo_left=args.left, stereo_right=args.right,
        blender=blender, picture=lambda calibration, name: picture(calibration, name, width, height),
        picture_made=picture_made)
