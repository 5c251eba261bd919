"""The command line: ``blender -b -c calibration SUBCOMMAND ...`` (and ``bin/calibration``).

Every subcommand takes many inputs (files, globs, directories), prints one line per file (or,
with ``--json``, one JSON report), goes on past a bad file and exits non-zero if any failed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import sys
from typing import Sequence

from ..addon import batch
from ..addon.calibration import files
from ..addon.errors import CalibrationError

COMMAND = "calibration"
#: how Blender runs the command line; ``bin/calibration`` passes its own name (``main(prog=)``)
BLENDER_PROG = f"blender -b -c {COMMAND}"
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

_handle = None


class _UsageError(Exception):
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
        raise _UsageError(message, self.format_usage(), self.prog)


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


def _parser(prog: str = BLENDER_PROG) -> argparse.ArgumentParser:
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


def main(argv: Sequence[str], prog: str = BLENDER_PROG) -> int:
    """Exit 0 when every file passed, 1 when any failed or any check did not pass, 2 for a usage
    error, ``EXIT_READER_GONE`` (quietly) when stdout's reader closed it early. With ``--json``,
    stdout holds one JSON document and nothing else: whatever Blender or the work prints goes to
    stderr. ``prog`` is the name the user typed, for usage lines and ``--help``."""
    try:
        code = _run(list(argv), prog)
        sys.stdout.flush()
        sys.stderr.flush()
        return code
    except BrokenPipeError:
        _drop_closed_streams()
        return EXIT_READER_GONE


def _run(argv: list[str], prog: str) -> int:
    as_json = "--json" in argv
    try:
        args = _parser(prog).parse_args(argv)
    except SystemExit as exit_:  # --help
        return int(exit_.code or 0) if not isinstance(exit_.code, str) else 2
    except _UsageError as err:
        return _usage_failure(err, as_json, f"{err.usage}{err.prog}")
    batch.DEBUG = args.debug
    args.command_line = " ".join([prog, *(shlex.quote(a) for a in argv)])  # what made a report's figures
    files.MAX_INPUT_BYTES = args.max_size
    try:
        with _stdout_to_stderr():
            results = _dispatch(args)
    except _UsageError as err:
        return _usage_failure(err, args.json, f"{prog} {args.command}")
    except CalibrationError as err:
        results = [batch.FileResult("", False, error=err)]
    except Exception as err:  # noqa: BLE001  (a bug of ours: one line, not a traceback)
        results = [batch.FileResult("", False, error=batch.internal_error(err))]
    finally:
        files.MAX_INPUT_BYTES = DEFAULT_MAX_INPUT_BYTES  # the next run in this process starts afresh
    _print(results, args.json, results[0].details if args.command == "stereo-check" and results else None)
    return 0 if results and all(r.ok for r in results) else 1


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


def _usage_failure(err: _UsageError, as_json: bool, where: str) -> int:
    """Exit 2: the usage error as the one JSON document of ``--json``, else on stderr."""
    if as_json:
        print(json.dumps({"passed": False, "usage_error": str(err), "files": []}, indent=2))
    else:
        print(f"{where}: error: {err}", file=sys.stderr)
    return 2


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send everything written to stdout (Python's and, at the descriptor, Blender's own C-level
    log lines such as "Read blend" or render progress) to stderr while the work runs."""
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


def _dispatch(args) -> list[batch.FileResult]:
    if args.command == "validate":
        return batch.validate(batch.expand_inputs(args.inputs), args.format)
    if args.command == "convert":
        paths, output, into_folder = _inputs_and_output(args)
        return batch.convert(paths, output, args.to, args.format, args.camera, into_folder)
    if args.command == "compose":
        return [batch.compose(args.device, args.designed, args.output, args.reference, args.to)]
    if args.command == "check":
        return [batch.check(path, args.reference, args.indoor) for path in batch.expand_inputs(args.inputs)]
    if args.command == "rectify":
        from ..addon.review import rectification

        paths, output, into_folder = _inputs_and_output(args)
        root = batch.common_folder(paths)

        def plan(path):
            target = batch.output_path_for(path, output, args.to or "json", "-rectified", root) if into_folder else output
            return batch.Planned([target], lambda: rectification.rectify_file(path, target, args.left, args.right,
                                                                              args.alpha, args.to))

        return batch.run_planned(paths, plan, into_folder)
    if args.command == "undistort":
        from ..addon.review import stereo_check

        _into_folder(args.images, args.images, args.output, stereo_check.IMAGE_EXTENSIONS, always=True)
        return stereo_check.undistort_files(args.input, args.camera, args.images, args.output)
    if args.command == "stereo-check":
        from ..addon.review import stereo_check

        return [stereo_check.stereo_check_files(args.input, args.left, args.right, args.output, left=args.left_camera,
                                                right=args.right_camera, alpha=args.alpha, method=args.method,
                                                threshold_px=args.threshold, ratio=args.ratio)]
    if args.command == "preview":
        from . import preview as preview_render

        return [preview_render.preview_file(args.input, args.camera, args.scene, args.output, args.samples, args.scale,
                                            args.supersample, args.fill, progress=_progress_on_stderr,
                                            engine=args.engine, quick=args.quick, device=args.device)]
    if args.command == "occlusion":
        from . import occlusion as occlusion_render

        return [occlusion_render.occlusion_file(args.input, args.camera, args.step, args.max_distance, args.output,
                                                args.max_fraction, args.rig)]
    if args.command == "record":
        from . import recording

        return [recording.record_file(args.input, args.target, args.output, args.scene, args.length, args.fps,
                                      args.imu_rate, args.seed, args.imu_noise, args.time_offset, args.frames,
                                      args.samples, args.supersample, progress=_progress_on_stderr,
                                      formation=recording.formation_options(args.exposure, args.readout,
                                                                            args.read_noise, args.gain,
                                                                            args.subframes, args.quick),
                                      room=args.room, quick=args.quick)]
    if args.command == "target":
        return [batch.make_target(args.kind, args.cols, args.rows, args.output, tag_size=args.tag_size,
                                  measured_width=args.measured_width, spacing=args.spacing, row_spacing=args.row_spacing)]
    if args.command == "frd":
        return [batch.frd(args.recording, args.camera, args.pixel, args.output, args.rest)]
    if args.command == "report":
        from ..addon.review.report import command as report_command

        return [report_command.report_command(args)]
    if args.command == "poses":
        return batch.run_each([args.input], lambda path: _poses(path, args.output, args.orientation_only))
    if args.command == "import":
        return _import(batch.expand_inputs(args.inputs), args.output)
    if args.command == "export":
        paths = batch.expand_inputs(args.inputs)
        into_folder = _into_folder(args.inputs, paths, args.output, (".json",)) or not args.output.lower().endswith(".json")
        return _export(paths, args.output, args.rig, args.reformat, into_folder)
    raise CalibrationError(f"unknown subcommand {args.command!r}")


def _inputs_and_output(args) -> tuple[list[str], str, bool]:
    """``IN OUT`` or ``IN... -o OUT``: the expanded inputs, the output, and whether the output
    is a folder (:func:`_into_folder`)."""
    inputs, output = list(args.inputs), args.output
    if output is None:
        if len(inputs) != 2:
            raise _UsageError("give IN OUT, or IN... -o OUT")
        inputs, output = inputs[:1], inputs[1]
    paths = batch.expand_inputs(inputs)
    return paths, output, _into_folder(inputs, paths, output, CALIBRATION_FILE_SUFFIXES)


def _into_folder(patterns: Sequence[str], paths: Sequence[str], output: str, file_suffixes: tuple[str, ...],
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
        raise _UsageError(f"-o {output} {what}, but the outputs of {source} go into a folder: give a folder")
    return True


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


def _poses(path: str, output: str, orientation_only: bool) -> batch.FileResult:
    from ..addon.geometry import output_frame

    count = output_frame.convert_pose_file(path, output, orientation_only)
    what = ", orientation only" if orientation_only else ""
    return batch.FileResult(path, True, "poses", outputs=[output],
                            details={"summary": f"{count} poses ENU to NED{what}", "poses": count})


# --------------------------------------------------------------------------------------------
# subcommands that need Blender


def _progress_on_stderr(fraction: float, text: str) -> None:
    print(f"{fraction * 100:5.1f} % {text}", file=sys.stderr, flush=True)


def _import(inputs: list[str], output: str) -> list[batch.FileResult]:
    import bpy

    from . import binding

    files.check_output(output, makes_folder=True)  # before the work
    bpy.ops.wm.read_homefile(use_empty=True)

    def work(path):
        calibration, found, text = batch.load_any_with_text(path)
        name = os.path.splitext(os.path.basename(path))[0]
        binding.build_rig(bpy.context, calibration, name, os.path.abspath(path), source_text=text)
        return batch.FileResult(path, True, found, details={"summary": batch.summary(calibration)})

    results = batch.run_each(inputs, work)
    if any(r.ok for r in results):
        batch.make_folder(os.path.dirname(os.path.abspath(output)))
        binding.save_blend_copy(output)
        for r in results:
            if r.ok:
                r.outputs.append(output)
    return results


def _export(inputs: list[str], output: str, rig: str, reformat: bool, into_folder: bool) -> list[batch.FileResult]:
    """Every .blend is read (its rigs held as calibrations) before any output is written, so two
    rigs that would write one file both fail (``batch.run_planned``)."""
    from . import binding
    from ..addon.calibration import json_text

    root = batch.common_folder(inputs)
    if into_folder:
        files.check_output_folder(output)  # before the work
    else:
        files.check_output(output, (".json",))

    def plan(path):
        name = os.path.basename(path)
        scene = binding.open_blend(path)
        imus = [binding.find_rig(scene, None, rig)] if rig else binding.rigs(scene)
        if not imus:
            raise CalibrationError(f"scene {scene.name!r} has no calibration rig", file=name)
        if not into_folder and len(imus) > 1:
            raise CalibrationError(f"has {len(imus)} rigs: give --rig, or a folder as -o", file=name)
        writes = []
        for imu in imus:
            if into_folder:
                stem = os.path.splitext(name)[0]
                collection = imu.users_collection[0].name if imu.users_collection else imu.name
                collection = collection.replace("/", "_").replace("\\", "_")  # a name, not a path out of -o
                target = batch.output_in_folder(path, output, f"{stem}.json" if len(imus) == 1 else
                                                f"{stem}_{collection}.json", root)
            else:
                target = output
            writes.append((target, binding.read_rig(imu, scene), None if reformat else binding.export_text_of(imu)))

        def finish():
            for target, calibration, text in writes:
                json_text.dump(calibration, target, keep_text=text)
            return batch.FileResult(path, True, "blend", outputs=[w[0] for w in writes],
                                    details={"summary": f"{len(imus)} rig(s)"})

        return batch.Planned([w[0] for w in writes], finish)

    return batch.run_planned(inputs, plan, into_folder)


# --------------------------------------------------------------------------------------------
# registration


def cli_handler(argv: list[str]) -> int:
    """What Blender calls for ``blender -b -c calibration ARGS``."""
    return main(argv)


def register():
    global _handle
    import bpy

    _handle = bpy.utils.register_cli_command(COMMAND, cli_handler)


def unregister():
    global _handle
    import bpy

    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None
