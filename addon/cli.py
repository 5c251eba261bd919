"""The command line, bpy-free: its one parser and the work of every subcommand that needs no scene.

Three ways in, one parser (the same arguments, ``--help``, output and exit codes):

- ``camera-imu-calibration SUBCOMMAND ...``, the console script of the pip package (:func:`main`);
- ``blender -b -c calibration SUBCOMMAND ...`` in a Blender with the extension installed, and
  ``bin/calibration ...`` from the repository (``blender/cli.py``, which passes :func:`run` the
  work of the subcommands that need Blender: import, export, preview, occlusion, record).

Without Blender, those subcommands are refused (exit 2) with the command that runs them.

Every subcommand takes many inputs (files, globs, directories), prints one line per file (or,
with ``--json``, one JSON report), goes on past a bad file and exits non-zero if any failed.
Imports are lazy: ``validate`` loads no OpenCV.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import shutil
import sys
from typing import Callable, Mapping, Sequence

from . import batch
from .calibration import files
from .errors import CalibrationError

#: the console script (``pyproject.toml``'s ``[project.scripts]``)
CONSOLE_SCRIPT = "camera-imu-calibration"
#: how Blender runs the command line (``blender/cli.py`` registers ``calibration``)
BLENDER_PROG = "blender -b -c calibration"
#: the repository's launcher: Blender's command line through the bpy module
LAUNCHER = "bin/calibration"
#: the exit code when the reader of stdout went away early (``... | head``): 128 + SIGPIPE, what
#: a shell reports for ``cat`` there; nothing is printed about it
EXIT_READER_GONE = 141
MIB = 1 << 20
#: ``--max-size`` (MiB) when not given, and its ceiling: a calibration is a few kB, and the reader
#: sets aside the limit's bytes
DEFAULT_MAX_INPUT_BYTES = files.MAX_INPUT_BYTES
MAX_INPUT_CEILING_MIB = 1024
#: names of one file, per subcommand: such an ``-o`` with several inputs is a usage error
CALIBRATION_FILE_SUFFIXES = (".json", ".yaml", ".yml")
#: ``--help`` of convert, rectify, undistort and export (and of the command)
OUTPUT_RULE = (
    "Several inputs, or a folder or glob: -o is a folder and the inputs' tree is mirrored under it, relative to "
    "the inputs' common folder (as cp --parents, rsync -R), so a/calibration.json and b/calibration.json write "
    "DIR/a/... and DIR/b/...; inputs that would still write one file (rig.json and rig.yaml) both fail, before "
    "anything is written, naming each other. Such an -o that names a file (an existing file, or a name ending in "
    "the output's suffix: .json, .yaml, .yml; an image's for undistort) is a usage error. "
)
EXIT_CODES = "Exit codes: 0 all passed, 1 a file failed, 2 usage error, 141 stdout closed early (... | head), quietly."

#: a subcommand's work: the parsed arguments -> one result per file
Work = Callable[[argparse.Namespace], "list[batch.FileResult]"]


class UsageError(Exception):
    """The command line is wrong (exit 2); ``usage`` is the subcommand's usage line, ``prog``
    the name of the (sub)command that refused it."""

    def __init__(self, message: str, usage: str = "", prog: str = ""):
        super().__init__(message)
        self.usage = usage
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of printing and exiting, so that ``--json`` can
    report a usage error as JSON too."""

    def error(self, message):
        raise UsageError(message, self.format_usage(), self.prog)


#: the SDK calibration report's limits ``report`` takes as ``--sdk-...``, with the SDK's defaults
#: for the help (the numbers themselves: ``addon/review/report/numbers.py``'s ``SdkThresholds``,
#: not imported here to keep every command's start light)
SDK_REPORT_OPTIONS = {
    # name: (the SDK's default, what it limits, the values it takes)
    "camera_max_rel_position_change": (0.05, "each pair's cam1ToCam0 translation change, a fraction of the base "
                                       "baseline"),
    "imu_max_rel_position_change": (0.2, "each camera's position change in the IMU frame, a fraction of its base "
                                    "distance from the IMU"),
    "camera_max_angle_change_degrees": (1.0, "each camera's and each pair's angle change, degrees"),
    "coverage_threshold_monocular": (0.8, "the coverage one camera needs (with --images)"),
    "coverage_threshold_stereo": (0.7, "the coverage a pair needs (with --images)"),
}


def make_parser(prog: str = CONSOLE_SCRIPT) -> argparse.ArgumentParser:
    """The one parser of every entry point; ``prog`` names the command in usage lines and ``--help``."""
    parser = _Parser(
        prog=prog,
        description="Validate, convert and combine camera-IMU calibrations (Spectacular AI calibration.json, "
        "Kalibr camchain, ROS camera_info, OpenCV stereo YAML); build and export Blender rigs.",
        epilog=OUTPUT_RULE + EXIT_CODES,
    )
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)

    def add(name, help_text, many_to_folder=False):
        epilog = OUTPUT_RULE + EXIT_CODES if many_to_folder else EXIT_CODES
        p = sub.add_parser(name, help=help_text, description=help_text, epilog=epilog)
        p.add_argument("--json", action="store_true", help="print one JSON report on stdout, and nothing else there")
        p.add_argument("--debug", action="store_true", help="print the traceback of an internal error (on stderr)")
        p.add_argument("--max-size", type=_mebibytes, default=DEFAULT_MAX_INPUT_BYTES, metavar="MIB",
                       help=f"refuse input files larger than this many MiB (2^20 bytes; default "
                       f"{DEFAULT_MAX_INPUT_BYTES / MIB:g} MiB, at most {MAX_INPUT_CEILING_MIB})")
        return p

    p = add("validate", "check calibration files, one line per file")
    p.add_argument("inputs", nargs="+", metavar="FILE", help="files, globs or directories")
    p.add_argument("--format", choices=batch.FORMATS, help="read every input as this format (default: by name and content)")

    p = add("convert", "convert calibration files between formats (by extension or --to)", many_to_folder=True)
    p.add_argument("inputs", nargs="+", metavar="IN", help="IN OUT, or IN... -o DIR")
    p.add_argument("-o", "--output", help="output file, or folder for many inputs (their tree mirrored there)")
    p.add_argument("--to", choices=batch.FORMATS, help=f"output format (default: from the output name: {batch.OUTPUT_NAME_RULE})")
    p.add_argument("--format", choices=batch.FORMATS, help="input format (default: by name and content)")
    p.add_argument("--camera", type=int, help="for ROS camera_info output: which camera (default: one file each)")

    p = add("compose", "per-device intrinsics and stereo extrinsics + as-designed IMU extrinsics (the manual's identities)")
    p.add_argument("device", metavar="DEVICE", help="per-device calibration: intrinsics and camera-to-camera extrinsics")
    p.add_argument("designed", metavar="DESIGNED", help="as-designed calibration (e.g. exported from CAD): reference camera's imuToCamera and imuToOutput")
    p.add_argument("-o", "--output", required=True, help="output file")
    p.add_argument("--reference", type=int, default=0, help="the camera whose imuToCamera comes from DESIGNED (default 0)")
    p.add_argument("--to", choices=batch.FORMATS, help=f"output format (default: from the output name: {batch.OUTPUT_NAME_RULE})")

    p = add("check", "compare IMU-to-camera extrinsics with a reference against the manual's accuracy requirements")
    p.add_argument("inputs", nargs="+", metavar="FILE", help="calibrations to check")
    p.add_argument("--reference", required=True, help="the reference calibration (e.g. the per-device one)")
    p.add_argument("--indoor", action="store_true", help="indoor limits: 3 degrees instead of 1")

    p = add("rectify", "stereo-rectify a calibration: one pinhole for the pair, imuToCamera' = g(R_i) imuToCamera_i",
            many_to_folder=True)
    p.add_argument("inputs", nargs="+", metavar="IN", help="IN OUT, or IN... -o DIR")
    p.add_argument("-o", "--output", help="output file, or folder for many inputs (their tree mirrored there)")
    p.add_argument("--left", type=int, default=0, help="the left camera (default 0)")
    p.add_argument("--right", type=int, default=1, help="the right camera (default 1)")
    p.add_argument("--alpha", type=float, default=0.0, help="0: only valid pixels (no black borders), 1: every source pixel")
    p.add_argument("--to", choices=batch.FORMATS, help=f"output format (default: from the output name: {batch.OUTPUT_NAME_RULE})")

    p = add("undistort", "undistort photos of one camera to its Blender camera's pinhole (the calibration's fx, fy, cx, cy)",
            many_to_folder=True)
    p.add_argument("input", metavar="CALIB", help="the calibration")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="8- or 16-bit PNG, JPEG or TIFF files or globs, at the calibrated size")
    p.add_argument("--camera", type=int, required=True, help="the camera that took them")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the undistorted images (same names, their folders mirrored)")

    p = add("stereo-check", "rectify image pairs of a stereo camera and measure the vertical disparity of matched features")
    p.add_argument("input", metavar="CALIB", help="the calibration")
    p.add_argument("--left", nargs="+", required=True, metavar="L", help="left images (files, globs, folders; sorted)")
    p.add_argument("--right", nargs="+", required=True, metavar="R", help="right images, paired with the left ones in sorted order")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the rectified images, figures, "
                   "calibration.json (rectified) and report.json")
    p.add_argument("--left-camera", type=int, default=0, help="the left camera of the calibration (default 0)")
    p.add_argument("--right-camera", type=int, default=1, help="the right camera (default 1)")
    p.add_argument("--alpha", type=float, default=0.0, help="0: only valid pixels (no black borders), 1: every source pixel")
    p.add_argument("--method", choices=("SIFT", "ORB"), default="SIFT", help="feature detector (default SIFT)")
    p.add_argument("--threshold", type=float, default=0.5, metavar="PX",
                   help="pass when the RMS vertical disparity is at most PX pixels (default 0.5)")
    p.add_argument("--ratio", type=float, default=0.75, help="Lowe's ratio test (default 0.75)")

    p = add("preview", "render what a calibrated camera sees, with its distortion (Cycles, Workbench or EEVEE)")
    p.add_argument("input", metavar="IN", help="the calibration")
    p.add_argument("--camera", type=int, default=0, help="which camera (default 0)")
    p.add_argument("--scene", help="the .blend to render in (default: an empty scene); its rig is used if it has one")
    p.add_argument("-o", "--output", required=True, help="the image to write (.png)")
    p.add_argument("--engine", choices=("CYCLES", "WORKBENCH", "EEVEE"), default="CYCLES",
                   help="render engine (default CYCLES; WORKBENCH: geometry only, in about a second; EEVEE needs a GPU)")
    p.add_argument("--device", choices=("AUTO", "CPU", "GPU"), default="AUTO",
                   help="Cycles device (default AUTO: the GPU when Cycles has one in the preferences)")
    p.add_argument("--quick", action="store_true",
                   help="a quick look: half size, 4 samples, denoised (OpenImageDenoise); explicit options win")
    p.add_argument("--samples", type=int, help="samples per pixel (Cycles, EEVEE; default 32, 4 with --quick)")
    p.add_argument("--scale", type=float, help="scale the calibrated resolution (0.5: half size; default 1, 0.5 with --quick)")
    p.add_argument("--supersample", type=float,
                   help="ideal-render pixels per preview pixel, at least, everywhere (sharpness; default 1)")
    p.add_argument("--fill", type=_colour, default=(0.0, 0.0, 0.0, 1.0), metavar="R,G,B[,A]",
                   help="colour of pixels that see nothing (beyond the lens' valid region), 0..1 (default 0,0,0,1)")

    p = add("occlusion", "the fraction of a camera's view that geometry near it covers (the device's own parts), "
            "from the rays of its exact lens model")
    p.add_argument("input", metavar="SCENE", help="the .blend with the rig (and the device's geometry)")
    p.add_argument("--camera", type=int, default=0, help="which camera of the rig (default 0)")
    p.add_argument("--rig", default="", help="the rig (an object of it) when the scene has several")
    p.add_argument("--step", type=int, default=4, help="cast the ray of every K-th pixel, across and down (default 4)")
    p.add_argument("--max-distance", type=float, default=0.5, metavar="M",
                   help="geometry nearer than M metres along the ray is occluding (default 0.5)")
    p.add_argument("-o", "--output", help="write the mask here (8-bit PNG: white occluded, grey no ray, black free)")
    p.add_argument("--max-fraction", type=float, metavar="F",
                   help="fail (exit 1) when more than F (0..1) of the pixels with a ray are occluded; default: only report")

    p = add("record", "render a synthetic calibration recording: the rig moving in front of a stationary target, "
            "every camera through its exact lens model, IMU from the trajectory's derivatives (SDK and EuRoC layouts)")
    recording_arguments(p)

    p = add("target", "write a Kalibr calibration target YAML (AprilGrid tag size from a measured width)")
    p.add_argument("kind", choices=("aprilgrid", "checkerboard"))
    p.add_argument("--cols", type=int, required=True, help="AprilGrid: tags across; checkerboard: inner corners across")
    p.add_argument("--rows", type=int, required=True, help="AprilGrid: tags down; checkerboard: inner corners down")
    p.add_argument("--tag-size", type=float, help="AprilGrid: tag size in metres, edge to edge of one tag")
    p.add_argument("--measured-width", type=float, help="AprilGrid: measured width of the whole grid in metres (instead of --tag-size)")
    p.add_argument("--spacing", type=float, help="AprilGrid: gap / tag size (default 0.3); checkerboard: square size in metres")
    p.add_argument("--row-spacing", type=float, help="checkerboard: square height in metres when not square")
    p.add_argument("-o", "--output", required=True)

    p = add("poses", "convert output poses (JSON lines, T_Out->ENU) from ENU to NED world coordinates (the manual's T_ENU->NED)")
    p.add_argument("input", metavar="IN", help='JSON lines, each {"pose": 4x4} or {"position": [x, y, z], '
                   '"orientation": {"w", "x", "y", "z"}}; other fields (time) are kept')
    p.add_argument("-o", "--output", required=True, help="the converted JSON lines, in the same form as each input line")
    p.add_argument("--orientation-only", action="store_true",
                   help="R_Out->NED = R_ENU->NED . R_Out->ENU, positions kept (default: the whole pose)")

    p = add("frd", "the FRD output frame from a recording, as sai-cli calibrate-frd makes it: down from the mean "
            "accelerometer while the device is at rest at the start, forward from the ray of a pixel that looks "
            "forward (made level), the origin at the IMU; writes the recording's calibration.json with imuToOutput "
            "(and imuForward) and says how far forward and down are from the camera's Z and Y")
    p.add_argument("recording", metavar="RECORDING", help="the recording's folder (data.jsonl and calibration.json, "
                   "the SDK's layout)")
    p.add_argument("--camera", type=int, default=0, help="the camera whose pixel looks forward (default 0)")
    p.add_argument("--pixel", type=float, nargs=2, required=True, metavar=("X", "Y"),
                   help="the pixel that looks forward (pixel centres at whole numbers, 0,0 the top left one)")
    p.add_argument("--rest", type=float, default=1.0, metavar="SECONDS",
                   help="the device is at rest for the first SECONDS of the IMU data (default %(default)g); "
                   "refused when the gyroscope or accelerometer says it moved")
    p.add_argument("-o", "--output", required=True, help="the calibration.json to write (.json)")

    p = add("report", "one self-contained HTML page reviewing a calibration: per camera the model, field of view and "
            "distortion plots; the rig's picture, extrinsics, baseline and vergence; changes against --base with the "
            "verdict (exit 1 when it fails)")
    p.add_argument("input", metavar="CALIB", help="the calibration (any format validate reads)")
    p.add_argument("-o", "--output", required=True, help="the page to write (.html)")
    p.add_argument("--base", help="the base calibration to check the changes against (as-designed, last month's)")
    p.add_argument("--images", nargs="+", default=[], metavar="IMAGE",
                   help="frames or distortion previews, each for the camera its name says (cam1_...), else in turn")
    p.add_argument("--target", help="a Kalibr target YAML: a checkerboard's corners are found (default: AprilTag 36h11)")
    p.add_argument("--left", nargs="+", default=[], metavar="IMAGE",
                   help="left images (files or globs) of cameras 0 and 1: the page shows their stereo check "
                   "(a failed check fails the verdict)")
    p.add_argument("--right", nargs="+", default=[], metavar="IMAGE", help="the right images, paired with --left by sorted name")
    p.add_argument("--indoor", action="store_true", help="the manual's indoor limit: 3 degrees instead of 1")
    for name, what in (("max-rotation-deg", "each camera's imuToCamera rotation change, degrees"),
                       ("max-translation-mm", "each camera's position change, mm"),
                       ("max-pair-rotation-deg", "T_0->1's rotation change, degrees (the manual gives no limit)"),
                       ("max-pair-translation-mm", "T_0->1's translation change, mm (the manual gives no limit)")):
        p.add_argument(f"--{name}", type=_positive, metavar="X", help=f"fail above X: {what}")
    for name, (default, what) in SDK_REPORT_OPTIONS.items():
        p.add_argument(f"--sdk-{name.replace('_', '-')}", dest=f"sdk_{name}", metavar="X",
                       type=_fraction if name.startswith("coverage") else _positive,
                       help=f"the SDK report's --{name} (its default {default:g}): {what}")
    p.add_argument("--require-sdk-report", action="store_true",
                   help="the SDK report's checks decide the verdict too (default: the manual's limits decide it, "
                   "the SDK report's verdict is shown beside, sdk_report.passed)")
    p.add_argument("--picture-size", type=_size, default=(640, 400), metavar="WxH",
                   help="the rig picture's size in pixels (default 640x400)")

    p = add("import", "import calibrations into a new scene and save it as a .blend")
    p.add_argument("inputs", nargs="+", metavar="IN")
    p.add_argument("-o", "--output", required=True, help="the .blend to write (all inputs in one scene)")

    p = add("export", "export the calibration rigs of .blend files as calibration.json", many_to_folder=True)
    p.add_argument("inputs", nargs="+", metavar="BLEND")
    p.add_argument("-o", "--output", required=True, help="output .json (one rig), or a folder (any other name): "
                   "BLEND.json, or BLEND_COLLECTION.json per rig, the inputs' tree mirrored there")
    p.add_argument("--rig", default="", help="the rig to export (an object of it); default: every rig")
    p.add_argument("--reformat", action="store_true",
                   help="write this add-on's own layout; default: every unchanged value as the imported file spelled it")
    return parser


def recording_arguments(p) -> None:
    """The options of ``record`` (the operator calibration.record has the same)."""
    p.add_argument("input", metavar="CALIB", help="the calibration (any format import reads)")
    p.add_argument("--target", required=True, help="Kalibr target YAML (aprilgrid or checkerboard)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="the recording's folder")
    p.add_argument("--scene", help="a .blend to record in (its rig from CALIB, its CAD parts occluding); default: empty")
    p.add_argument("--length", type=float, default=10.0, help="seconds (default %(default)g)")
    p.add_argument("--fps", type=_fps, default=None, metavar="F|auto",
                   help="frames per second (default auto: the lowest of 10, 15, 20, 30, 40, 60 at which the "
                        "target moves at most 12 px between frames, what the SDK's VIO tracks)")
    p.add_argument("--imu-rate", type=float, default=500.0, help="IMU samples per second (default %(default)g)")
    p.add_argument("--seed", type=int, default=0, help="the trajectory's (and the noise's) seed (default 0)")
    p.add_argument("--imu-noise", metavar="IMU.yaml", help="Kalibr imu.yaml: white noise and bias random walk "
                   "(default: noise-free)")
    p.add_argument("--time-offset", type=float, default=0.0, metavar="S",
                   help="frame stamps = exposure midpoints + S, in the IMU's clock (default 0)")
    p.add_argument("--frames", metavar="A:B", help="render frames A to B-1 only (a shard); the rest is written too")
    p.add_argument("--samples", type=int, default=None,
                   help="Cycles samples per pixel of each frame, split over its sub-frames (default 4; --quick: 1)")
    p.add_argument("--supersample", type=float, default=1.0, help="ideal-render pixels per frame pixel (default %(default)g)")
    p.add_argument("--no-room", dest="room", action="store_false",
                   help="no room around the target (default: a textured room with furniture, without --scene)")
    p.add_argument("--exposure", type=float, default=None, metavar="S",
                   help="exposure time: motion blur over it (default 0.005; --quick: 0)")
    p.add_argument("--readout", type=float, default=None, metavar="S",
                   help="rolling shutter readout, first row to last (default 0: global shutter)")
    p.add_argument("--read-noise", type=float, default=None, metavar="LEVELS",
                   help="read noise, standard deviation in 8-bit levels (default 1; --quick: 0)")
    p.add_argument("--gain", type=float, default=None, metavar="LEVELS",
                   help="8-bit levels per electron: shot noise of variance gain * level (default 0.1; --quick: 0)")
    p.add_argument("--subframes", type=int, default=0, metavar="N",
                   help="renders per frame over the exposure and readout (default 0: enough that the image moves at most 2 px between two)")
    p.add_argument("--quick", action="store_true",
                   help="for tries: 1 sample, no motion blur, no noise (explicit options win)")


def _fps(text: str) -> float | None:
    if text == "auto":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of frames per second or auto") from None


def _colour(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not R,G,B or R,G,B,A") from None
    if len(values) not in (3, 4) or not all(0.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: give 3 or 4 values from 0 to 1")
    return values + (1.0,) * (4 - len(values))


def _mebibytes(text: str) -> int:
    """``--max-size``: MiB, more than 0 and at most ``MAX_INPUT_CEILING_MIB``, as bytes."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of MiB") from None
    if not (0 < value <= MAX_INPUT_CEILING_MIB) or int(value * MIB) < 1:  # also nan, inf, 1e400
        raise argparse.ArgumentTypeError(f"{text!r}: give more than 0 and at most {MAX_INPUT_CEILING_MIB} MiB")
    return int(value * MIB)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (0 < value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: give a positive number")
    return value


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give a fraction from 0 to 1")
    return value


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WxH") from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise argparse.ArgumentTypeError(f"{text!r}: 16 to 4096 pixels each way")
    return width, height




# --------------------------------------------------------------------------------------------
# running


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """The console script ``camera-imu-calibration``: :func:`run` without Blender, so that the
    subcommands that need it are refused (exit 2) with the command that runs them."""
    if argv is None:
        argv = sys.argv[1:]
    return run(argv, prog or prog_as_typed(sys.argv[0] if sys.argv and sys.argv[0] else CONSOLE_SCRIPT))


def prog_as_typed(argv0: str) -> str:
    """The command's name as the user typed it: its bare name when the shell found it on the PATH
    (``argv[0]`` is then the full path), else the path as given."""
    name = os.path.basename(argv0)
    if os.path.isabs(argv0):
        found = shutil.which(name)
        try:
            if found and os.path.samefile(found, argv0):
                return name
        except OSError:
            pass
    return argv0


def run(argv: Sequence[str], prog: str, scene_work: Mapping[str, Work] | None = None) -> int:
    """Exit 0 when every file passed, 1 when any failed or any check did not pass, 2 for a usage
    error, ``EXIT_READER_GONE`` (quietly) when stdout's reader closed it early. With ``--json``,
    stdout holds one JSON document and nothing else: whatever Blender or the work prints goes to
    stderr. ``prog`` is the name the user typed, for usage lines and ``--help``. ``scene_work``:
    the work of the subcommands that need Blender (``blender/cli.py``'s); without it they are
    refused with the command that runs them (exit 2)."""
    try:
        code = _run(list(argv), prog, scene_work or {})
        sys.stdout.flush()
        sys.stderr.flush()
        return code
    except BrokenPipeError:
        _drop_closed_streams()
        return EXIT_READER_GONE


def _run(argv: list[str], prog: str, scene_work: Mapping[str, Work]) -> int:
    as_json = "--json" in argv
    try:
        args = make_parser(prog).parse_args(argv)
    except SystemExit as exit_:  # --help
        return int(exit_.code or 0) if not isinstance(exit_.code, str) else 2
    except UsageError as err:
        return _usage_failure(err, as_json, f"{err.usage}{err.prog}")
    work = WORK[args.command]
    if isinstance(work, str):  # why it needs Blender
        if args.command not in scene_work:
            return _needs_blender(args.command, work, argv, prog, args.json)
        work = scene_work[args.command]
    batch.DEBUG = args.debug
    args.command_line = " ".join([prog, *(shlex.quote(a) for a in argv)])  # what made a report's figures
    files.MAX_INPUT_BYTES = args.max_size
    try:
        with _stdout_to_stderr():
            results = work(args)
    except UsageError as err:
        return _usage_failure(err, args.json, f"{prog} {args.command}")
    except CalibrationError as err:
        results = [batch.FileResult("", False, error=err)]
    except Exception as err:  # noqa: BLE001  (a bug of ours: one line, not a traceback)
        results = [batch.FileResult("", False, error=batch.internal_error(err))]
    finally:
        files.MAX_INPUT_BYTES = DEFAULT_MAX_INPUT_BYTES  # the next run in this process starts afresh
    _print(results, args.json, results[0].details if args.command == "stereo-check" and results else None)
    return 0 if results and all(r.ok for r in results) else 1


def _needs_blender(command: str, why: str, argv: list[str], prog: str, as_json: bool) -> int:
    """Exit 2: a subcommand that needs Blender, run without it; says how to run it, with the
    user's arguments."""
    arguments = " ".join(shlex.quote(a) for a in argv)
    ways = [f"{BLENDER_PROG} {arguments}", f"{LAUNCHER} {arguments}"]
    message = (f"{command} needs Blender ({why}): run it in a Blender with the extension installed as\n"
               f"    {ways[0]}\nor, in a clone of the repository, as\n    {ways[1]}")
    if as_json:
        print(json.dumps({"passed": False, "usage_error": message, "run_with": ways, "files": []}, indent=2))
    else:
        print(f"{prog} {command}: error: {message}", file=sys.stderr)
    return 2


def _drop_closed_streams() -> None:
    """After a write to a closed pipe: point stdout (and stderr, if its pipe is closed too) at
    the null device, so that what is still buffered, flushed now or at exit, goes nowhere
    instead of raising again."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except OSError:
            try:
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, stream.fileno())
                os.close(null)
                stream.flush()
            except (OSError, ValueError):  # no descriptor (an embedded console): nothing more to do
                pass


def _usage_failure(err: UsageError, as_json: bool, where: str) -> int:
    """Exit 2: the usage error as the one JSON document of ``--json``, else on stderr."""
    if as_json:
        print(json.dumps({"passed": False, "usage_error": str(err), "files": []}, indent=2))
    else:
        print(f"{where}: error: {err}", file=sys.stderr)
    return 2


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send everything written to stdout (Python's and, at the descriptor, C-level output such as
    Blender's own log lines, "Read blend" or render progress) to stderr while the work runs."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # no usable descriptors (an embedded console): Python's stream only
        saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)


def _print(results: list[batch.FileResult], as_json: bool, top: dict | None = None) -> None:
    """``top``: a report's figures for the top level of the JSON too (stereo-check's)."""
    if as_json:
        passed = bool(results) and all(r.ok for r in results)
        report = {"passed": passed, "ok": passed, "failed": sum(not r.ok for r in results)}
        report.update({k: v for k, v in (top or {}).items() if k not in ("summary", "passed")})
        report["files"] = [r.to_json() for r in results]
        print(json.dumps(report, indent=2))
        return
    for result in results:
        print(result.line() if result.path else batch.one_line(f"FAIL {result.error}"))
    sys.stdout.flush()  # before the count: when the lines found no reader (a closed pipe), nor does the count
    failed = sum(not r.ok for r in results)
    if len(results) > 1 or failed:
        print(f"{len(results) - failed} ok, {failed} failed", file=sys.stderr)


def inputs_and_output(args) -> tuple[list[str], str, bool]:
    """``IN OUT`` or ``IN... -o OUT``: the expanded inputs, the output, and whether the output
    is a folder (:func:`into_folder`)."""
    inputs, output = list(args.inputs), args.output
    if output is None:
        if len(inputs) != 2:
            raise UsageError("give IN OUT, or IN... -o OUT")
        inputs, output = inputs[:1], inputs[1]
    paths = batch.expand_inputs(inputs)
    return paths, output, into_folder(inputs, paths, output, CALIBRATION_FILE_SUFFIXES)


def into_folder(patterns: Sequence[str], paths: Sequence[str], output: str, file_suffixes: tuple[str, ...],
                always: bool = False) -> bool:
    """Whether ``output`` is a folder for one output per input: it is one already, ends with a
    separator, or the inputs are several or name a set (a folder or glob, ``batch.names_many``),
    or the subcommand writes into a folder ``always``. Then an ``output`` that names a file (an
    existing one, or a name ending in one of ``file_suffixes``) is a usage error, not a new
    folder: the user meant one file, and several outputs cannot all be it."""
    if os.path.isdir(output):
        return True
    if not (always or len(paths) > 1 or batch.names_many(patterns)):
        return output.endswith(os.sep) or bool(os.altsep and output.endswith(os.altsep))
    if os.path.lexists(output) or output.lower().endswith(file_suffixes):
        what = "is a file" if os.path.lexists(output) else "names a file"
        source = (f"{len(paths)} inputs" if len(paths) > 1 else "a folder or glob" if batch.names_many(patterns)
                  else "this subcommand")
        raise UsageError(f"-o {output} {what}, but the outputs of {source} go into a folder: give a folder")
    return True


# --------------------------------------------------------------------------------------------
# the subcommands that need no scene


def _validate(args) -> list[batch.FileResult]:
    return batch.validate(batch.expand_inputs(args.inputs), args.format)


def _convert(args) -> list[batch.FileResult]:
    paths, output, folder = inputs_and_output(args)
    return batch.convert(paths, output, args.to, args.format, args.camera, folder)


def _compose(args) -> list[batch.FileResult]:
    return [batch.compose(args.device, args.designed, args.output, args.reference, args.to)]


def _check(args) -> list[batch.FileResult]:
    return [batch.check(path, args.reference, args.indoor) for path in batch.expand_inputs(args.inputs)]


def _rectify(args) -> list[batch.FileResult]:
    from .review import rectification

    paths, output, folder = inputs_and_output(args)
    root = batch.common_folder(paths)

    def plan(path):
        target = batch.output_path_for(path, output, args.to or "json", "-rectified", root) if folder else output
        return batch.Planned([target], lambda: rectification.rectify_file(path, target, args.left, args.right,
                                                                          args.alpha, args.to))

    return batch.run_planned(paths, plan, folder)


def _undistort(args) -> list[batch.FileResult]:
    from .review import stereo_check

    into_folder(args.images, args.images, args.output, stereo_check.IMAGE_EXTENSIONS, always=True)
    return stereo_check.undistort_files(args.input, args.camera, args.images, args.output)


def _stereo_check(args) -> list[batch.FileResult]:
    from .review import stereo_check

    return [stereo_check.stereo_check_files(args.input, args.left, args.right, args.output, left=args.left_camera,
                                            right=args.right_camera, alpha=args.alpha, method=args.method,
                                            threshold_px=args.threshold, ratio=args.ratio)]


def _target(args) -> list[batch.FileResult]:
    return [batch.make_target(args.kind, args.cols, args.rows, args.output, tag_size=args.tag_size,
                              measured_width=args.measured_width, spacing=args.spacing, row_spacing=args.row_spacing)]


def _frd(args) -> list[batch.FileResult]:
    return [batch.frd(args.recording, args.camera, args.pixel, args.output, args.rest)]


def _report(args) -> list[batch.FileResult]:
    from .review.report.command import report_command

    return [report_command(args)]


def _poses(args) -> list[batch.FileResult]:
    def work(path):
        from .geometry import output_frame

        count = output_frame.convert_pose_file(path, args.output, args.orientation_only)
        what = ", orientation only" if args.orientation_only else ""
        return batch.FileResult(path, True, "poses", outputs=[args.output],
                                details={"summary": f"{count} poses ENU to NED{what}", "poses": count})

    return batch.run_each([args.input], work)


#: subcommand -> its work, or (a text) why it needs Blender: then ``blender/cli.py`` passes
#: :func:`run` its work, and the console script refuses it with the command that runs it
WORK: dict[str, Work | str] = {
    "validate": _validate,
    "convert": _convert,
    "compose": _compose,
    "check": _check,
    "rectify": _rectify,
    "undistort": _undistort,
    "stereo-check": _stereo_check,
    "target": _target,
    "poses": _poses,
    "frd": _frd,
    "preview": "it renders the scene",
    "occlusion": "it casts the camera's rays in a scene",
    "record": "it renders the recording's frames",
    "import": "it builds the rigs in a scene and saves it as a .blend",
    "export": "it reads the rigs of .blend files",
    "report": _report,
}
