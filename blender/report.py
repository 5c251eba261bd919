"""The report's picture of a rig rendered with Workbench, for the sidebar's Write Report: the
core's layout (``addon/review/report/rig_picture.py``: the IMU, each camera with its OpenCV axes
and its true field-of-view cone from its own camera model, the output frame, the labels, the
view) made of stand-in geometry in a scene of its own, which is removed again: the rig's scene is
left as it was. The command line's report draws the same layout with OpenCV, without Blender.
"""

from __future__ import annotations

import os
import tempfile

import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import binding, compat
from ..addon.lenses import camera_models
from ..addon.review.report import rig_picture as layout_of
from ..addon.errors import CalibrationError

AXIS_COLOURS = ((0.9, 0.15, 0.15, 1.0), (0.2, 0.7, 0.2, 1.0), (0.2, 0.35, 0.95, 1.0))
CONE_COLOUR = (0.1, 0.45, 0.9, 1.0)
INK = (0.1, 0.1, 0.1, 1.0)
#: the layout's kinds of bar (``rig_picture.AXES``, ``rig_picture.CONE_KINDS``) in Workbench's colours
COLOURS = dict(zip(layout_of.AXES, AXIS_COLOURS)) | {kind: CONE_COLOUR for kind in layout_of.CONE_KINDS}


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
    """``rig_picture.three_quarter_view`` of the Blender camera (or object) ``reference`` (its world
    matrix: it looks down its -Z, its Y up), as Blender's types: ``(view, view_direction,
    view_up)``, ``view``'s columns the view's right, up and the direction towards the viewer."""
    view, direction, up = layout_of.three_quarter_view(-np.array(reference.col[2].xyz), np.array(reference.col[1].xyz))
    return Matrix(view.tolist()), Vector(direction.tolist()), Vector(up.tolist())


def frame_in_workbench(scene: bpy.types.Scene, drawn, centre: Vector, view: Matrix, extent: float, width: int,
                       height: int, *, name: str, margin: float, background) -> None:
    """Make ``scene`` render everything ``drawn`` (world points) from ``view``
    (``three_quarter_view``): an orthographic camera ``name`` framing the points as
    ``rig_picture.framing`` does with ``margin`` (1.2: a fifth more than they span), Workbench
    with studio light, object colours and no shadows, 8 anti-aliasing samples, the world
    ``background`` colour, ``width`` x ``height``."""
    middle, per_pixel = layout_of.framing([tuple(p) for p in drawn], tuple(centre), [list(row) for row in view],
                                          width, height, margin)
    camera_data = bpy.data.cameras.new(name)
    camera_data.type = "ORTHO"
    camera_data.sensor_fit = "AUTO"  # the ortho scale spans the larger side
    camera_data.ortho_scale = per_pixel * max(width, height)
    camera_data.clip_end = extent * 40
    camera = bpy.data.objects.new(camera_data.name, camera_data)
    scene.collection.objects.link(camera)
    camera.matrix_world = Matrix.Translation(Vector(middle.tolist()) + view.col[2].xyz * extent * 10) @ view.to_4x4()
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


def layout(scene: bpy.types.Scene, imu: bpy.types.Object, cone_rays: int = 96) -> layout_of.RigLayout:
    """The core's layout of the rig of ``imu`` as it is in ``scene`` (world units, each camera's
    model from its object)."""
    members = binding.rig_members(scene, imu)
    cameras = sorted((o for o in members if binding.role(o) == binding.ROLE_CAMERA), key=lambda o: o.calibration.index)
    outputs = [o for o in members if binding.role(o) == binding.ROLE_OUTPUT]
    pictured = [layout_of.PicturedCamera(
        obj.name, binding.to_numpy(obj.matrix_world.normalized()) @ binding.OPENCV_TO_BLENDER_CAMERA,
        camera_models.camera_model_from_json(binding.camera_entry(obj).to_json(), obj.name), obj.name)
        for obj in cameras]
    return layout_of.layout(binding.to_numpy(imu.matrix_world.normalized()), pictured,
                            [binding.to_numpy(o.matrix_world.normalized()) for o in outputs],
                            min_extent=0.03 / binding.metres_per_unit(scene), cone_rays=cone_rays)


def rig_picture(scene: bpy.types.Scene, imu: bpy.types.Object, width: int = 640, height: int = 400,
                cone_rays: int = 96) -> np.ndarray:
    """The rig of ``imu`` in ``scene`` as a BGR uint8 image of ``width`` x ``height``, rendered
    with Workbench (``layout``)."""
    import cv2

    drawing = layout(scene, imu, cone_rays)
    view = Matrix(drawing.view.tolist())
    had_render_result = "Render Result" in bpy.data.images
    fonts_before = set(bpy.data.fonts)
    picture = bpy.data.scenes.new("rig report picture")
    handle, path = tempfile.mkstemp(suffix=".png", prefix="rig-report-")
    os.close(handle)
    try:
        bars = _Bars()
        for bar in drawing.bars:
            bars.add(Vector(bar.start.tolist()), Vector(bar.end.tolist()), bar.radius, COLOURS[bar.kind])
        bars.objects(picture)
        for label in drawing.labels:
            _label(picture, label.text, Vector(label.position.tolist()), label.size, view.to_euler())
        frame_in_workbench(picture, drawing.drawn, Vector(drawing.centre.tolist()), view, drawing.extent, width,
                           height, name="rig report picture", margin=drawing.margin, background=(0.96, 0.96, 0.95))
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
