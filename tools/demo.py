"""The main job on the bundled example, headless: ``make demo``.

Imports the manual's example calibration (examples/calibration.json) into a small scene,
renders what each camera sees (Cycles, CPU), and writes into out/:

- ``out/calibration.json``: the rig exported again (bit-for-bit the input: checked here);
- ``out/demo.blend``: the scene, to open in Blender;
- ``out/overview.png``: the rig (camera frustums, OpenCV axes, the IMU and the output frame);
- ``out/fov.png``: the rig on the set with each lens's true field-of-view cone;
- ``out/cam0.png``, ``out/cam1.png``: each camera's pinhole view at its calibrated resolution;
- ``out/cam0_distorted.png``, ``out/cam1_distorted.png``: what each camera sees with its
  distortion (half size);
- ``out/report.html``: the review report of the rig against ``examples/as-designed.json``
  (indoor limits), one self-contained page.

``--scene-only`` saves the scene (``demo.blend``: the rig in front of its set) and renders
nothing: a scene to try ``preview --scene`` on in seconds.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import blender_session  # noqa: E402
import overview  # noqa: E402

ROOT = blender_session.ROOT


def _material(bpy, name, color, checker=False):
    material = bpy.data.materials.new(name)
    if material.node_tree is None:  # Blender < 5 makes materials without nodes
        material.use_nodes = True
    nodes = material.node_tree.nodes
    shader = nodes.get("Principled BSDF")
    shader.inputs["Base Color"].default_value = (*color, 1.0)
    shader.inputs["Roughness"].default_value = 0.6
    if checker:
        texture = nodes.new("ShaderNodeTexChecker")
        texture.inputs["Scale"].default_value = 8.0
        texture.inputs["Color1"].default_value = (0.9, 0.9, 0.9, 1.0)
        texture.inputs["Color2"].default_value = (0.05, 0.05, 0.05, 1.0)
        material.node_tree.links.new(texture.outputs["Color"], shader.inputs["Base Color"])
    return material


def _add(bpy, mesh_op, location, material, **kwargs):
    mesh_op(location=location, **kwargs)
    obj = bpy.context.active_object
    obj.data.materials.append(material)
    return obj


def build_set(bpy, forward, up, origin):
    """A checkerboard wall, a floor and a few shapes in front of the rig."""
    from mathutils import Vector

    forward, up, origin = Vector(forward).normalized(), Vector(up).normalized(), Vector(origin)
    right = forward.cross(up).normalized()
    up = right.cross(forward).normalized()
    wall = _add(bpy, bpy.ops.mesh.primitive_plane_add, origin + forward * 3.0, _material(bpy, "checker", (1, 1, 1), True), size=4.0)
    wall.rotation_euler = forward.to_track_quat("Z", "Y").to_euler()
    floor = _add(bpy, bpy.ops.mesh.primitive_plane_add, origin - up * 0.8 + forward * 1.5, _material(bpy, "floor", (0.35, 0.3, 0.25)), size=8.0)
    floor.rotation_euler = up.to_track_quat("Z", "Y").to_euler()
    colours = [(0.8, 0.1, 0.1), (0.1, 0.6, 0.2), (0.1, 0.3, 0.9), (0.9, 0.7, 0.1)]
    for i, (side, depth, height) in enumerate([(-0.7, 1.2, -0.3), (0.5, 1.6, 0.2), (0.0, 2.2, -0.5), (1.1, 2.5, 0.6)]):
        location = origin + right * side + forward * depth + up * height
        if i % 2:
            _add(bpy, bpy.ops.mesh.primitive_uv_sphere_add, location, _material(bpy, f"shape{i}", colours[i]), radius=0.2)
        else:
            _add(bpy, bpy.ops.mesh.primitive_cube_add, location, _material(bpy, f"shape{i}", colours[i]), size=0.3)
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    bpy.context.scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("world")
    if world.node_tree is None:
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.55, 0.65, 0.8, 1.0)
    bpy.context.scene.world = world


def _housing(bpy, cameras):
    """A CAD part for the picture: a box behind and around the lenses, along their baseline."""
    import bmesh
    from mathutils import Matrix

    first, last = cameras[0].matrix_world, cameras[-1].matrix_world
    centre = (first.translation + last.translation) / 2
    along = last.translation - first.translation
    forward = -first.col[2].xyz.normalized()
    up = first.col[1].xyz.normalized()
    side = forward.cross(up).normalized()
    length = max(along.length, 0.05) + 0.06
    mesh = bpy.data.meshes.new("housing")
    shape = bmesh.new()
    bmesh.ops.create_cube(shape, size=1.0)
    shape.to_mesh(mesh)
    shape.free()
    housing = bpy.data.objects.new("housing", mesh)
    bpy.context.scene.collection.objects.link(housing)
    basis = Matrix((side * length, up * 0.04, forward * 0.03)).transposed().to_4x4()
    housing.matrix_world = Matrix.Translation(centre - forward * 0.017) @ basis
    return housing


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("calibration", nargs="?", default=str(ROOT / "examples" / "calibration.json"))
    parser.add_argument("-o", "--output", default=str(ROOT / "out"))
    parser.add_argument("--samples", type=int, default=16, help="Cycles samples per pixel")
    parser.add_argument("--scene-only", action="store_true", help="save demo.blend (the rig and its set), render nothing")
    args = parser.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    bpy, package = blender_session.start()
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    if bpy.ops.import_scene.calibration_json(filepath=args.calibration) != {"FINISHED"}:
        return 1
    cameras = sorted((o for o in scene.objects if o.calibration.role == "CAMERA"), key=lambda o: o.calibration.index)
    cam0 = cameras[0].matrix_world
    forward = -cam0.col[2].xyz
    up = cam0.col[1].xyz
    if args.scene_only:
        build_set(bpy, forward, up, cam0.translation)
        bpy.ops.wm.save_as_mainfile(filepath=str(out / "demo.blend"))
        print(f"saved {out / 'demo.blend'} (the rig in front of its set)")
        return 0
    overview.render_overview(bpy, scene, out / "overview.png")
    print(f"rendered {out / 'overview.png'} (the rig: camera frustums, OpenCV axes, IMU, output frame)")
    build_set(bpy, forward, up, cam0.translation)
    # what each lens really sees, on a CAD part: a housing behind the lenses, and the true
    # field-of-view cones (guides: not rendered by the cameras)
    housing = _housing(bpy, cameras)
    bpy.context.view_layer.objects.active = next(o for o in scene.objects if o.calibration.role == "IMU")
    assert bpy.ops.calibration.show_field_of_view(distance=0.6, display="WIRE") == {"FINISHED"}
    overview.render_overview(bpy, scene, out / "fov.png", parts=[housing])
    print(f"rendered {out / 'fov.png'} (the rig on its housing, with its true field-of-view cones)")
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.samples
    scene.cycles.use_denoising = False
    scene.render.image_settings.file_format = "PNG"
    for camera in cameras:
        started = time.perf_counter()
        assert bpy.ops.calibration.look_through(camera=camera.name) == {"FINISHED"}
        scene.render.filepath = str(out / f"{camera.name}.png")
        bpy.ops.render.render(write_still=True)
        print(f"rendered {scene.render.filepath} ({scene.render.resolution_x}x{scene.render.resolution_y}, {time.perf_counter() - started:.1f} s)")
    for camera in cameras:  # what each camera really sees: its distortion applied
        started = time.perf_counter()
        target = out / f"{camera.name}_distorted.png"
        assert bpy.ops.calibration.render_preview(camera=camera.name, filepath=str(target), samples=args.samples, scale=0.5) == {"FINISHED"}
        print(f"rendered {target} (distortion preview at half size, {time.perf_counter() - started:.1f} s)")
    bpy.ops.calibration.look_through(camera=cameras[0].name)
    exported = out / "calibration.json"
    bpy.context.view_layer.objects.active = cameras[0]
    assert bpy.ops.export_scene.calibration_json(filepath=str(exported)) == {"FINISHED"}
    identical = package.addon.calibration.document.same_values(json.loads(exported.read_text()), json.loads(Path(args.calibration).read_text()))
    print(f"exported {exported}: {'bit-for-bit identical to' if identical else 'DIFFERENT from'} {args.calibration}")
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "demo.blend"))
    print(f"saved {out / 'demo.blend'}")
    # the review report of the rig as it is in the scene, against the as-designed calibration
    designed = ROOT / "examples" / "as-designed.json"
    bpy.context.view_layer.objects.active = next(o for o in scene.objects if o.calibration.role == "IMU")
    report = out / "report.html"
    assert bpy.ops.calibration.write_report(filepath=str(report), base=str(designed), indoor=True) == {"FINISHED"}
    print(f"wrote {report} (the review report against {designed.name}, indoor limits)")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
