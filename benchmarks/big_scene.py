"""The add-on's cost in a big CAD scene, against the same work in an empty scene (and against
Blender's own cost where the add-on adds work to Blender's): prints the ratios the README quotes.

    .venv/bin/python benchmarks/big_scene.py              # 50,000 other objects, 100 rigs
    .venv/bin/python benchmarks/big_scene.py --objects 20000

Measured, each as the median of several runs:
- the sidebar panel's draw with the IMU, a camera and the output frame active;
- File > Export of the rig;
- import of the manual's example, against Blender adding the same six objects with one
  view-layer update;
- a depsgraph update after moving a camera, with the add-on enabled and disabled;
- export of one rig among 100 rigs, against export with one rig.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import blender_session  # noqa: E402

EXAMPLE = ROOT / "examples" / "calibration.json"


class _Layout:
    """A UI layout that draws nothing: the panel's own work is what is timed."""

    def __getattr__(self, name):
        def call(*args, **kwargs):
            return self
        return call


def median_ms(work, repeat: int = 7) -> float:
    """The median of ``repeat`` runs (after one to warm up), in milliseconds."""
    work()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000.0


def fill(bpy, count: int) -> None:
    """``count`` plain objects in their own collection, as a CAD import leaves them."""
    parts = bpy.data.collections.new("CAD parts")
    bpy.context.scene.collection.children.link(parts)
    for i in range(count):
        parts.objects.link(bpy.data.objects.new(f"part{i:06d}", None))
    bpy.context.view_layer.update()


def import_rig(bpy, path=EXAMPLE):
    bpy.ops.import_scene.calibration_json(filepath=str(path))
    return bpy.context.view_layer.objects.active


def draw_ms(bpy, active) -> float:
    """One draw of the sidebar panel (the median of 15 batches of 20 draws)."""
    panel = bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_sidebar")
    context = SimpleNamespace(scene=bpy.context.scene, active_object=active)
    owner = SimpleNamespace(layout=_Layout(), _draw_camera=lambda *a: panel._draw_camera(None, *a))

    def twenty():
        for _ in range(20):
            panel.draw(owner, context)
    return median_ms(twenty, 15) / 20


def export_ms(bpy, imu, folder) -> float:
    out = str(Path(folder) / "out.json")
    return median_ms(lambda: bpy.ops.export_scene.calibration_json(filepath=out, rig=imu.name))


def blender_adds_six_objects_ms(bpy) -> float:
    """Blender's own cost of what an import adds: six objects in a new collection, one update."""
    def work():
        collection = bpy.data.collections.new("plain rig")
        bpy.context.scene.collection.children.link(collection)
        for name in ("imu", "cam0", "cam1", "cam0_axes", "cam1_axes", "output"):
            data = bpy.data.cameras.new(name) if name.startswith("cam") and "axes" not in name else None
            collection.objects.link(bpy.data.objects.new(name, data))
        bpy.context.view_layer.update()
    return median_ms(work, 5)


def import_ms(bpy) -> float:
    return median_ms(lambda: import_rig(bpy), 5)


def depsgraph_update_ms(bpy, camera) -> float:
    def work():
        camera.location.x += 1e-3
        bpy.context.view_layer.update()
    return median_ms(work, 15)


def scene(bpy, objects: int, rigs: int = 1):
    bpy.ops.wm.read_homefile(use_empty=True)
    if objects:
        fill(bpy, objects)
    imus = [import_rig(bpy) for _ in range(rigs)]
    bpy.context.view_layer.update()
    return imus[0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", type=int, default=50_000)
    parser.add_argument("--rigs", type=int, default=100)
    args = parser.parse_args(argv)
    bpy, package = blender_session.start()
    folder = tempfile.mkdtemp()
    rows = []

    imu = scene(bpy, 0)
    members = {o.calibration.role: o for o in bpy.context.scene.objects}
    empty = {role: draw_ms(bpy, members[role]) for role in ("IMU", "CAMERA", "OUTPUT")}
    empty_export = export_ms(bpy, imu, folder)
    imu = scene(bpy, args.objects)
    members = {o.calibration.role: o for o in bpy.context.scene.objects if o.calibration.role != "NONE"}
    for role in ("IMU", "CAMERA", "OUTPUT"):
        big = draw_ms(bpy, members[role])
        rows.append((f"sidebar draw, {role.lower()} active", empty[role], big, "2x"))
    rows.append(("export", empty_export, export_ms(bpy, imu, folder), "2x"))
    big_import = import_ms(bpy)
    blender_import = blender_adds_six_objects_ms(bpy)
    rows.append(("import (against Blender adding the same 6 objects, one view-layer update)", blender_import, big_import, "1.5x"))
    with_addon = depsgraph_update_ms(bpy, members["CAMERA"])
    bpy.ops.preferences.addon_disable(module=package.__name__)
    without = depsgraph_update_ms(bpy, members["CAMERA"])
    bpy.ops.preferences.addon_enable(module=package.__name__)
    rows.append(("depsgraph update after a move (against the add-on disabled)", without, with_addon, "1.2x"))

    one = scene(bpy, 0, 1)
    one_export = export_ms(bpy, one, folder)
    first = scene(bpy, 0, args.rigs)
    rows.append((f"export one rig of {args.rigs} (against one rig alone)", one_export, export_ms(bpy, first, folder), "2x"))

    print(f"Camera-IMU Calibration in a scene of {args.objects} other objects (Blender {bpy.app.version_string}), "
          "median milliseconds")
    print(f"| what | reference ms | big scene ms | ratio | target |")
    print(f"| --- | ---: | ---: | ---: | ---: |")
    for what, reference, big, target in rows:
        print(f"| {what} | {reference:.3f} | {big:.3f} | {big / reference:.2f}x | {target} |")
    blender_session.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
