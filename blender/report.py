"""The report's picture of a rig: the IMU, each camera with its OpenCV axes and its true
field-of-view cone (from its own camera model), and the output frame, rendered small with
Workbench from stand-in geometry in a scene of its own, which is removed again: the rig's scene
is left as it was.
"""

from __future__ import annotations

import os
import tempfile

import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import binding, compat
from ..addon.lenses import camera_models, field_of_view
from ..addon.errors import CalibrationError

AXIS_COLOURS = ((0.9, 0.15, 0.15, 1.0), (0.2, 0.7, 0.2, 1.0), (0.2, 0.35, 0.95, 1.0))
CONE_COLOUR = (0.1, 0.45, 0.9, 1.0)
INK = (0.1, 0.1, 0.1, 1.0)


class _Bars:
    """Thin boxes gathered per colour into one mesh each (a few objects, however many bars)."""

    def __init__(self):
        self.by_colour: dict[tuple, tuple[list, list]] = {}

    def add(self, start: Vector, end: Vector, radius: float, colour: tuple) -> None:
        direction = end - start
        length = direction.length
        if length <= 0:
            return
        basis = direction.normalized().to_track_quat("Z", "Y").to_matrix()
        verts, faces = self.by_colour.setdefault(colour, ([], []))
        first = len(verts)
        r = radius
        for z in (0.0, length):
            for x, y in ((-r, -r), (r, -r), (r, r), (-r, r)):
                verts.append(tuple(start + basis @ Vector((x, y, z))))
        for face in ((0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)):
            faces.append(tuple(first + i for i in face))

    def objects(self, scene) -> None:
        for number, (colour, (verts, faces)) in enumerate(self.by_colour.items()):
            mesh = bpy.data.meshes.new(f"report bars {number}")
            mesh.from_pydata(verts, [], faces)
            obj = bpy.data.objects.new(mesh.name, mesh)
            obj.color = colour
            scene.collection.objects.link(obj)


def _axes(bars: _Bars, matrix: Matrix, size: float, thickness: float) -> list[Vector]:
    origin = matrix.translation
    tips = []
    for i, colour in enumerate(AXIS_COLOURS):
        tip = origin + matrix.col[i].xyz.normalized() * size
        bars.add(origin, tip, thickness, colour)
        tips.append(tip)
    return tips


def _label(scene, text: str, location: Vector, size: float, rotation) -> None:
    curve = bpy.data.curves.new(f"report label {text}", "FONT")
    curve.body = text
    curve.size = size
    curve.align_x = "CENTER"
    obj = bpy.data.objects.new(curve.name, curve)
    obj.location = location
    obj.rotation_euler = rotation
    obj.color = INK
    scene.collection.objects.link(obj)


def three_quarter_view(reference: Matrix) -> tuple[Matrix, Vector, Vector]:
    """A view from behind, beside and above the camera ``reference`` (its world matrix), with its
    up up: ``(view, view_direction, view_up)``; ``view``'s columns are the view's right, up and
    the direction towards the viewer."""
    forward, up = -reference.col[2].xyz, reference.col[1].xyz
    side = forward.cross(up)
    view_direction = (-forward * 0.9 + side * 0.7 + up * 0.8).normalized()
    view_up = (up - view_direction * up.dot(view_direction)).normalized()
    view = Matrix((view_up.cross(view_direction), view_up, view_direction)).transposed()
    return view, view_direction, view_up


def frame_in_workbench(scene: bpy.types.Scene, drawn, centre: Vector, view: Matrix, extent: float, width: int,
                       height: int, *, name: str, margin: float, background) -> None:
    """Make ``scene`` render everything ``drawn`` (world points) from ``view``
    (``three_quarter_view``): an orthographic camera ``name`` framing the points with ``margin``
    (1.2: a fifth more than they span), Workbench with studio light, object colours and no
    shadows, 8 anti-aliasing samples, the world ``background`` colour, ``width`` x ``height``."""
    to_view = view.transposed()
    flat = [to_view @ (p - centre) for p in drawn]
    low = Vector((min(p.x for p in flat), min(p.y for p in flat)))
    high = Vector((max(p.x for p in flat), max(p.y for p in flat)))
    middle = centre + view @ Vector(((low.x + high.x) / 2, (low.y + high.y) / 2, 0.0))
    camera_data = bpy.data.cameras.new(name)
    camera_data.type = "ORTHO"
    camera_data.ortho_scale = margin * max(high.x - low.x, (high.y - low.y) * width / height, 1e-6)
    camera_data.clip_end = extent * 40
    camera = bpy.data.objects.new(camera_data.name, camera_data)
    scene.collection.objects.link(camera)
    camera.matrix_world = Matrix.Translation(middle + view.col[2].xyz * extent * 10) @ view.to_4x4()
    scene.camera = camera
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "OBJECT"
    scene.display.shading.show_shadows = False
    scene.display.render_aa = "8"
    world = bpy.data.worlds.new(name)
    world.color = background
    scene.world = world
    scene.render.resolution_x, scene.render.resolution_y = int(width), int(height)
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"


def rig_picture(scene: bpy.types.Scene, imu: bpy.types.Object, width: int = 640, height: int = 400,
                cone_rays: int = 96) -> np.ndarray:
    """The rig of ``imu`` in ``scene`` as a BGR uint8 image of ``width`` x ``height``."""
    import cv2

    members = binding.rig_members(scene, imu)
    cameras = sorted((o for o in members if binding.role(o) == binding.ROLE_CAMERA), key=lambda o: o.calibration.index)
    outputs = [o for o in members if binding.role(o) == binding.ROLE_OUTPUT]
    points = [imu.matrix_world.translation] + [o.matrix_world.translation for o in cameras + outputs]
    centre = sum(points, Vector()) / len(points)
    extent = max(max((p - centre).length for p in points), 0.03 / binding.metres_per_unit(scene))
    size, thickness = extent * 0.5, extent * 0.012
    reference = cameras[0].matrix_world.normalized() if cameras else imu.matrix_world.normalized()
    view, _view_direction, view_up = three_quarter_view(reference)
    had_render_result = "Render Result" in bpy.data.images
    fonts_before = set(bpy.data.fonts)
    picture = bpy.data.scenes.new("rig report picture")
    handle, path = tempfile.mkstemp(suffix=".png", prefix="rig-report-")
    os.close(handle)
    try:
        bars = _Bars()
        drawn = list(points)
        for obj in cameras:
            matrix = obj.matrix_world.normalized()
            model = camera_models.camera_model_from_json(binding.camera_entry(obj).to_json(), obj.name)
            _pixels, rays = field_of_view.outline(model, cone_rays, obj.name)
            # OpenCV camera frame (X right, Y down, Z forward) to the Blender camera's
            rim = [matrix @ (Vector((float(x), -float(y), -float(z))) * size * 1.6) for x, y, z in rays]
            apex = matrix.translation
            for i, (a, b) in enumerate(zip(rim, rim[1:] + rim[:1])):
                bars.add(a, b, thickness * 0.5, CONE_COLOUR)
                if i % max(1, len(rim) // 12) == 0:
                    bars.add(apex, a, thickness * 0.3, CONE_COLOUR)
            drawn += rim[::4]
            drawn += _axes(bars, matrix @ Matrix.Diagonal((1.0, -1.0, -1.0, 1.0)), size * 0.6, thickness)
            _label(picture, obj.name, apex + view_up * size * 0.25, size * 0.3, view.to_euler())
        for obj, scale in [(imu, 0.8)] + [(o, 1.0) for o in outputs]:
            matrix = obj.matrix_world.normalized()
            drawn += _axes(bars, matrix, size * scale, thickness * 1.4)
            name = "output" if obj in outputs else "imu"
            below = -0.4 if obj is imu else 0.25  # the output frame often sits near the IMU: labels apart
            _label(picture, name, matrix.translation + view_up * size * below - view.col[0].xyz * size * 0.3,
                   size * 0.3, view.to_euler())
        bars.objects(picture)
        frame_in_workbench(picture, drawn, centre, view, extent, width, height, name="rig report picture",
                           margin=1.2, background=(0.96, 0.96, 0.95))
        picture.view_settings.view_transform = "Standard"  # the background as given, not tone-mapped grey
        picture.render.image_settings.color_mode = "RGB"
        picture.render.filepath = path
        compat.render_still(picture)
        image = cv2.imread(path, cv2.IMREAD_COLOR)
        if image is None:
            raise CalibrationError("the rig picture was not rendered", imu.name)
        return image
    finally:
        remove_scene(picture)
        # what the render and the labels added: the Render Result, Blender's built-in font
        if not had_render_result and "Render Result" in bpy.data.images:
            bpy.data.images.remove(bpy.data.images["Render Result"])
        for font in set(bpy.data.fonts) - fonts_before:
            if not font.users:
                bpy.data.fonts.remove(font)
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass


def remove_scene(scene) -> None:
    """Remove ``scene``, made for a picture: its objects, their data no one else uses (meshes,
    curves, cameras), its own world."""
    for obj in list(scene.objects):
        data = obj.data
        bpy.data.objects.remove(obj)
        if data is None or data.users:
            continue
        if isinstance(data, bpy.types.Mesh):
            bpy.data.meshes.remove(data)
        elif isinstance(data, bpy.types.Curve):
            bpy.data.curves.remove(data)
        elif isinstance(data, bpy.types.Camera):
            bpy.data.cameras.remove(data)
    if scene.world is not None and scene.world.users <= 1:
        world = scene.world
        scene.world = None
        bpy.data.worlds.remove(world)
    bpy.data.scenes.remove(scene)


def rig_picture_of(calibration, name: str, width: int = 640, height: int = 400) -> np.ndarray:
    """The picture of a calibration not in any scene (the command line): the rig is built in an
    empty main file, pictured, and the file is left empty again."""
    bpy.ops.wm.read_homefile(use_empty=True)
    imu = binding.build_rig(bpy.context, calibration, name, "")
    try:
        return rig_picture(bpy.context.scene, imu, width, height)
    finally:
        bpy.ops.wm.read_homefile(use_empty=True)


def report_command(args):
    """The command line's ``report`` (``blender/cli.py`` parses the options)."""
    from ..addon.review.report import numbers as report, page as report_page

    sdk = {name: getattr(args, f"sdk_{name}") for name in report.SdkThresholds.__dataclass_fields__
           if getattr(args, f"sdk_{name}", None) is not None}
    thresholds = report.Thresholds(indoor=args.indoor, max_rotation_deg=args.max_rotation_deg,
                                   max_translation_mm=args.max_translation_mm,
                                   max_pair_rotation_deg=args.max_pair_rotation_deg,
                                   max_pair_translation_mm=args.max_pair_translation_mm,
                                   sdk=report.SdkThresholds(**sdk), require_sdk_report=args.require_sdk_report)
    width, height = args.picture_size
    return report_page.report_file(
        args.input, args.output, command=args.command_line, base_path=args.base, image_paths=args.images,
        target_path=args.target, thresholds=thresholds, stereo_left=args.left, stereo_right=args.right,
        blender=bpy.app.version_string,
        picture=lambda calibration, name: rig_picture_of(calibration, name, width, height))
