"""Entry point of bin/calibration: enable the add-on in the bpy module, run its CLI handler."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_session  # noqa: E402


def run(argv) -> int:
    _bpy, package = blender_session.enable(blender_session.prepare_user_folder(private_temp=True))
    return package.cli.cli_handler(list(argv))


if __name__ == "__main__":
    code = run(sys.argv[1:])
    blender_session.cleanup()  # os._exit below skips atexit
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # skip Blender's slow teardown at exit
