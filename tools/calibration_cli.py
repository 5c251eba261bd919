"""Entry point of bin/calibration: enable the add-on in the bpy module, run its command line.

``calibration_cli.py [--prog=NAME] ARGS``: ``NAME`` (what the user typed, ``bin/calibration``
passes its ``$0``) names the command in usage lines and ``--help``; default: this script's.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_session  # noqa: E402


def run(argv) -> int:
    argv = list(argv)
    prog = argv.pop(0)[len("--prog="):] if argv and argv[0].startswith("--prog=") else sys.argv[0]
    _bpy, package = blender_session.enable(blender_session.prepare_user_folder(private_temp=True))
    return package.blender.cli.main(argv, prog)


def flush_quietly() -> None:
    """Flush stdout and stderr before ``os._exit``; a reader that went away (a closed pipe) is no
    error here: the command line already said what it had to, or could not."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass


if __name__ == "__main__":
    code = run(sys.argv[1:])
    blender_session.cleanup()  # os._exit below skips atexit
    flush_quietly()
    os._exit(code)  # skip Blender's slow teardown at exit
