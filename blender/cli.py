"""Blender's side of the command line: ``blender -b -c calibration SUBCOMMAND ...`` (and
``bin/calibration``, which runs it through the bpy module).

The parser and the work of every subcommand that needs no scene are the core's
(``addon/cli.py``, also the pip package's ``camera-imu-calibration``); here is the work of the
subcommands that need Blender (``SCENE_WORK``, passed to the core's ``run``) and the registration.
"""

from __future__ import annotations

import os
import sys
from typing import Sequence

from ..addon import batch, cli as core
from ..addon.calibration import files
from ..addon.errors import CalibrationError

COMMAND = "calibration"
#: how Blender runs the command line; ``bin/calibration`` passes its own name (``main(prog=)``)
BLENDER_PROG = core.BLENDER_PROG

_handle = None


def main(argv: Sequence[str], prog: str = BLENDER_PROG) -> int:
    """The core's command line (``addon/cli.py``'s ``run``: exit codes, ``--json``, usage lines
    naming ``prog``) with the work of the subcommands that need Blender."""
    return core.run(argv, prog, SCENE_WORK)


# --------------------------------------------------------------------------------------------
# subcommands that need Blender


def _preview(args) -> list[batch.FileResult]:
    from . import preview as preview_render

    return [preview_render.preview_file(args.input, args.camera, args.scene, args.output, args.samples, args.scale,
                                        args.supersample, args.fill, progress=_progress_on_stderr,
                                        engine=args.engine, quick=args.quick, device=args.device)]


def _occlusion(args) -> list[batch.FileResult]:
    from . import occlusion as occlusion_render

    return [occlusion_render.occlusion_file(args.input, args.camera, args.step, args.max_distance, args.output,
                                            args.max_fraction, args.rig)]


def _record(args) -> list[batch.FileResult]:
    from . import recording

    return [recording.record_file(args.input, args.target, args.output, args.scene, args.length, args.fps,
                                  args.imu_rate, args.seed, args.imu_noise, args.time_offset, args.frames,
                                  args.samples, args.supersample, progress=_progress_on_stderr,
                                  formation=recording.formation_options(args.exposure, args.readout,
                                                                        args.read_noise, args.gain,
                                                                        args.subframes, args.quick),
                                  room=args.room, quick=args.quick)]


def _import_command(args) -> list[batch.FileResult]:
    return _import(batch.expand_inputs(args.inputs), args.output)


def _export_command(args) -> list[batch.FileResult]:
    paths = batch.expand_inputs(args.inputs)
    into_folder = core.into_folder(args.inputs, paths, args.output, (".json",)) or not args.output.lower().endswith(".json")
    return _export(paths, args.output, args.rig, args.reformat, into_folder)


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


#: the work of the subcommands the core leaves to Blender (``addon/cli.py``'s ``WORK``)
SCENE_WORK = {
    "preview": _preview,
    "occlusion": _occlusion,
    "record": _record,
    "import": _import_command,
    "export": _export_command,
}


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
