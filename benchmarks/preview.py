"""Distortion previews against Blender's own render of the same camera's pinhole view, in one run.

Run from the repository root:

    .venv/bin/python benchmarks/preview.py --repeats 2 --psnr-scale 0.1          # the demo set
    .venv/bin/python benchmarks/preview.py --scene room --engines CYCLES --scale 0.5 --no-quick

(each about 15 minutes on 2 busy cores, the first time: the references are cached after).

The scene is the one ``make demo`` builds (tools/demo.py: a checkerboard wall, a floor, four
shapes, a sun) around the manual's example rig, or (``--scene room``) a closed textured room
around it, where every pixel of any view costs the same: there a wide lens' preview does not
see cheaper sky or dearer floor than its pinhole view, so the ratio is the pipeline's alone.
``cam0`` gets each lens below in turn. For
each lens and engine it times, alternating, Blender's render of ``cam0``'s pinhole view (the
Blender camera, at the preview's size and samples, on the CPU) and the distortion preview
(``render_preview``, end to end: the ideal views, reading them, the remap), and keeps the best of
``--repeats``: the machine is shared, so wall-clock timings are noisy. It also prints the CPU
seconds of the same calls (every thread of this process): the work itself, which other processes
slow down far less than the wall clock, and the ratio to read on a busy machine.

Quality: the noise of each image against a 1024-sample reference of the same view (PSNR, dB,
over the pixels with a ray; Workbench: against its 32-sample anti-aliasing), measured at
``--psnr-scale`` (smaller: the references are slow) and cached in ``benchmarks/.cache``.
First, the quick preset (half size, 4 samples, denoised) on the demo's own ``cam0``, with
Cycles and with Workbench.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "benchmarks"))

CACHE = ROOT / "benchmarks" / ".cache"

LENSES = {  # cam0's intrinsics, 1280 x 800 (benchmarks/camera_models.py has the same ones)
    "pinhole (k1, k2, k3)": ("pinhole", [-0.30, 0.11, -0.018], 760.0, 640.3, 399.7),
    "brown-conrady 5": ("brown-conrady", [-0.30, 0.11, 4e-4, -3e-4, -0.018], 760.0, 640.3, 399.7),
    "kannala-brandt4 (the demo's cam0)": ("kannala-brandt4", [-0.042199872, -0.0024873, -0.0156296, 0.008040966],
                                          689.9600212721717, 625.7728119663589, 406.30847173743695),
    "omnidir": ("omnidir", [-0.2, 0.05, 0.3, 1.0, 4e-4, -2e-4], 900.0, 640.3, 399.7),
}


def _room(bpy, centre):
    """A closed room: the camera inside a textured sphere (every ray hits the same material, lit
    by a point light beside the camera), so that every pixel of any view costs the same."""
    import demo

    bpy.ops.mesh.primitive_uv_sphere_add(radius=2.5, location=centre, segments=48, ring_count=24)
    room = bpy.context.active_object
    room.data.materials.append(demo._material(bpy, "room", (1, 1, 1), checker=True))
    light = bpy.data.objects.new("lamp", bpy.data.lights.new("lamp", "POINT"))
    light.data.energy = 400.0
    light.location = (centre[0] + 0.3, centre[1], centre[2] + 0.5)
    bpy.context.scene.collection.objects.link(light)


def _scene(bpy, lens, where="demo"):
    """The demo scene (or the room) with cam0 given ``lens``; returns cam0."""
    import demo

    doc = json.loads((ROOT / "examples" / "calibration.json").read_text())
    if lens is not None:
        model, coefficients, f, cx, cy = lens
        doc["cameras"][0].update({"model": model, "distortionCoefficients": coefficients, "focalLengthX": f,
                                  "focalLengthY": f * 1.001, "principalPointX": cx, "principalPointY": cy})
    path = Path(tempfile.mkdtemp(prefix="preview-bench-")) / "calibration.json"
    path.write_text(json.dumps(doc))
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    scene = bpy.context.scene
    cam0 = next(o for o in scene.objects if o.calibration.role == "CAMERA" and o.calibration.index == 0)
    matrix = cam0.matrix_world
    if where == "room":
        _room(bpy, tuple(matrix.translation))
    else:
        demo.build_set(bpy, -matrix.col[2].xyz, matrix.col[1].xyz, matrix.translation)
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.use_denoising = False
    return scene, cam0


def _read(path):
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA if image.shape[2] == 4 else cv2.COLOR_BGR2RGBA)
    return image.astype(np.float32) / np.float32(65535.0 if image.dtype == np.uint16 else 255.0)


def pinhole_render(bpy, scene, cam0, engine, samples, scale, out):
    """Blender's render of cam0's pinhole view (its Blender camera); seconds and RGBA pixels."""
    from bl_ext.user_default.camera_imu_calibration.blender import compat, preview as preview_render

    assert bpy.ops.calibration.look_through(camera=cam0.name) == {"FINISHED"}
    render = scene.render
    render.engine = "CYCLES" if engine == "CYCLES" else "BLENDER_WORKBENCH"
    render.resolution_percentage = 100
    full = (render.resolution_x, render.resolution_y)
    render.resolution_x, render.resolution_y = (max(1, round(v * scale)) for v in full)
    scene.cycles.samples = samples
    scene.display.render_aa = preview_render._workbench_aa(samples)
    compat.set_still_image_format(render.image_settings, "PNG")
    render.image_settings.color_mode, render.image_settings.color_depth = "RGBA", "16"
    render.image_settings.compression = 0
    render.filepath = str(out)
    started, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render(write_still=True)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    render.resolution_x, render.resolution_y = full
    CPU.append(cpu)
    return seconds, _read(out)


#: the CPU seconds (every thread of this process) of the last timed calls: the work itself, which
#: other processes on the machine do not slow down the way they slow the wall clock
CPU = []


def preview(scene, cam0, engine, samples, scale, **options):
    from bl_ext.user_default.camera_imu_calibration.blender import preview as preview_render

    started, cpu = time.perf_counter(), time.process_time()
    result = preview_render.render_preview(scene, cam0, samples=samples, scale=scale, engine=engine, device="CPU",
                                           **options)
    CPU.append(time.process_time() - cpu)
    return time.perf_counter() - started, result


def psnr(image, reference, mask=None):
    a, b = image[:, :, :3], reference[:, :, :3]
    if mask is not None:
        a, b = a[mask], b[mask]
    mse = float(np.mean((a.astype(np.float64) - b) ** 2))
    return math.inf if mse == 0 else 10 * math.log10(1.0 / mse)


def _cached(key: dict, make):
    CACHE.mkdir(exist_ok=True)
    name = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    path = CACHE / f"{name}.npy"
    if path.exists():
        return np.load(path)
    image = make()
    np.save(path, image)
    return image


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scale", type=float, default=1.0, help="image size for the timings (1: 1280x800)")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many, alternating")
    parser.add_argument("--psnr-scale", type=float, default=0.2, help="image size for the PSNR (references are slow)")
    parser.add_argument("--engines", default="CYCLES,WORKBENCH")
    parser.add_argument("--lenses", default=";".join(LENSES), help="names separated by ; (default: all)")
    parser.add_argument("--scene", choices=("demo", "room"), default="demo",
                        help="the demo set, or a closed textured room (every pixel the same work)")
    parser.add_argument("--no-quick", action="store_true", help="skip the quick preset")
    args = parser.parse_args(argv)
    import blender_session

    bpy, _package = blender_session.start()
    out = Path(tempfile.mkdtemp(prefix="preview-bench-"))
    rows = []
    # the quick preset on the demo scene's own cam0 (kannala-brandt4), Cycles on the CPU; the
    # first run also chooses the layout
    scene, cam0 = _scene(bpy, None)
    quick, quick_workbench = [], []
    for _ in range(0 if args.no_quick else args.repeats):
        started = time.perf_counter()
        from bl_ext.user_default.camera_imu_calibration.blender import preview as preview_render

        quick_result = preview_render.render_preview(scene, cam0, quick=True, device="CPU")
        quick.append(time.perf_counter() - started)
        started = time.perf_counter()
        preview_render.render_preview(scene, cam0, quick=True, engine="WORKBENCH")
        quick_workbench.append(time.perf_counter() - started)

    print(f"  quick preset: {quick}, Workbench {quick_workbench}", file=sys.stderr, flush=True)
    for name in args.lenses.split(";"):
        lens = LENSES[name]
        scene, cam0 = _scene(bpy, lens, args.scene)
        for engine in args.engines.split(","):
            # timings, alternating; the preview's first run also chooses its layout (reused after)
            pinhole_times, preview_times, first, pinhole_cpu, preview_cpu = [], [], None, [], []
            for _ in range(args.repeats):
                pinhole_times.append(pinhole_render(bpy, scene, cam0, engine, args.samples, args.scale, out / "p.png")[0])
                pinhole_cpu.append(CPU[-1])
                seconds, result = preview(scene, cam0, engine, args.samples, args.scale)
                preview_cpu.append(CPU[-1])
                first = seconds if first is None else first
                preview_times.append(seconds)
            # quality, at the PSNR size, against cached references
            reference_samples = 1024 if engine == "CYCLES" else 32
            key = {"lens": name, "engine": engine, "scale": args.psnr_scale, "version": list(bpy.app.version),
                   "scene": args.scene}
            scene.cycles.use_adaptive_sampling = False  # the references: every sample
            ref_pinhole = _cached(dict(key, what="pinhole", samples=reference_samples), lambda: pinhole_render(
                bpy, scene, cam0, engine, reference_samples, args.psnr_scale, out / "r.png")[1])
            ref_preview = _cached(dict(key, what="preview", samples=reference_samples), lambda: preview(
                scene, cam0, engine, reference_samples, args.psnr_scale)[1].pixels)
            scene.cycles.use_adaptive_sampling = True
            small_pinhole = pinhole_render(bpy, scene, cam0, engine, args.samples, args.psnr_scale, out / "s.png")[1]
            small = preview(scene, cam0, engine, args.samples, args.psnr_scale)[1]
            valid = small.valid  # the pixels with a ray
            rows.append((name, engine, result.layout.describe().split(" (")[0].split(",")[0],
                         result.layout.rendered_pixels / (result.model.width * result.model.height),
                         min(pinhole_times), min(preview_times), first,
                         psnr(small_pinhole, ref_pinhole), psnr(small.pixels, ref_preview, valid),
                         f"{result.model.width}x{result.model.height}", min(pinhole_cpu), min(preview_cpu)))
            print(f"  {rows[-1]}", file=sys.stderr, flush=True)
    print(f"{args.scene} scene, {os.cpu_count()} cores, {args.samples} samples, best of {args.repeats} (first preview run in brackets: "
          f"it also chooses the layout); PSNR at {args.psnr_scale:g} scale against a 1024-sample reference "
          f"(Workbench: 32 AA samples)")
    print("| camera | engine | size | ideal views | rendered px per output px | pinhole render s | preview s "
          "| ratio | pinhole CPU s | preview CPU s | CPU ratio | PSNR pinhole dB | PSNR preview dB |")
    print("| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, engine, what, pixels, pin, pre, first, q_pin, q_pre, size, cpu_pin, cpu_pre in rows:
        print(f"| {name} | {engine.capitalize()} | {size} | {what} | {pixels:.2f} | {pin:.2f} | {pre:.2f} ({first:.2f}) "
              f"| {pre / pin:.2f}x | {cpu_pin:.1f} | {cpu_pre:.1f} | {cpu_pre / cpu_pin:.2f}x | {q_pin:.1f} | {q_pre:.1f} |")
    if quick:
        size = f"{quick_result.model.width}x{quick_result.model.height}"
        print(f"quick preset, demo cam0, {size}: Cycles CPU, 4 samples, OpenImageDenoise: best {min(quick):.2f} s "
              f"(first {quick[0]:.2f} s); Workbench: best {min(quick_workbench):.2f} s (first {quick_workbench[0]:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
