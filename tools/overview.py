"""A picture of a calibration rig: each camera's frustum and OpenCV axes, the IMU and the
output frame, as stand-in geometry rendered with Workbench (the README's screenshot).

Used by tools/demo.py; the stand-ins live in their own scene, so the rig's scene is untouched.
"""

from __future__ import annotations

AXIS_COLOURS = ((0.9, 0.15, 0.15, 1.0), (0.2, 0.75, 0.2, 1.0), (0.2, 0.35, 0.95, 1.0))


def _link(scene, obj, colour):
    scene.collection.objects.link(obj)
    obj.color = colour
    return obj


def _bar(bpy, scene, start, end, radius, colour, name):
    """A thin box from ``start`` to ``end``."""
    from mathutils import Vector

    start, end = Vector(start), Vector(end)
    length = (end - start).length
    mesh = bpy.data.meshes.new(name)
    r = radius
    verts = [(x, y, z) for z in (0.0, length) for x, y in ((-r, -r), (r, -r), (r, r), (-r, r))]
    faces = [(0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    direction = (end - start).normalized()
    obj.matrix_world = direction.to_track_quat("Z", "Y").to_matrix().to_4x4()
    obj.matrix_world.translation = start
    return _link(scene, obj, colour)


def _axes(bpy, scene, matrix, size, name, thickness):
    origin = matrix.translation
    tips = []
    for i, colour in enumerate(AXIS_COLOURS):
        tip = origin + matrix.col[i].xyz.normalized() * size
        _bar(bpy, scene, origin, tip, thickness, colour, f"{name}_{'xyz'[i]}")
        tips.append(tip)
    return tips


def _label(bpy, scene, text, location, size, view_rotation):
    curve = bpy.data.curves.new(text, "FONT")
    curve.body = text
    curve.size = size
    curve.align_x = "CENTER"
    obj = bpy.data.objects.new(f"label_{text}", curve)
    obj.location = location
    obj.rotation_euler = view_rotation
    obj.show_in_front = True
    return _link(scene, obj, (0.05, 0.05, 0.05, 1.0))


def render_overview(bpy, source_scene, filepath, width=960, height=600, parts=()):
    """Render the calibration rigs of ``source_scene`` from above and aside into ``filepath``;
    ``parts``: mesh objects (CAD parts) drawn with them, solid and grey."""
    import importlib

    from mathutils import Matrix, Vector

    import blender_session

    picture = importlib.import_module(blender_session.PACKAGE + ".blender.report")
    compat = importlib.import_module(blender_session.PACKAGE + ".blender.compat")

    rig = [o for o in source_scene.objects if o.calibration.role in ("IMU", "CAMERA", "OUTPUT")]
    if not rig:
        raise ValueError("no calibration rig in the scene")
    scene = bpy.data.scenes.new("rig overview")
    try:
        points = [o.matrix_world.translation for o in rig]
        centre = sum(points, Vector()) / len(points)
        extent = max(max((p - centre).length for p in points), 0.02)
        size = extent * 0.5
        thickness = size * 0.03
        cameras = sorted((o for o in rig if o.calibration.role == "CAMERA"), key=lambda o: o.calibration.index)
        # a three-quarter view from behind and above the first camera, its up (-Y of OpenCV) up
        reference = cameras[0].matrix_world.normalized() if cameras else Matrix.Identity(4)
        view_matrix, _view_direction, view_up = picture.three_quarter_view(reference)
        view_rotation = view_matrix.to_euler()
        drawn = []
        for obj in rig:
            matrix = obj.matrix_world.normalized()
            role = obj.calibration.role
            if role == "CAMERA":
                data = obj.data
                frame = [matrix @ (Vector(c) * (size * 1.2 / abs(c[2]))) for c in data.view_frame(scene=source_scene)]
                apex = matrix.translation
                for corner in frame:
                    _bar(bpy, scene, apex, corner, thickness * 0.5, (0.2, 0.2, 0.2, 1.0), f"{obj.name}_edge")
                for a, b in zip(frame, frame[1:] + frame[:1]):
                    _bar(bpy, scene, a, b, thickness * 0.5, (0.2, 0.2, 0.2, 1.0), f"{obj.name}_rim")
                drawn += frame + [apex]
                # OpenCV axes: X right, Y down, Z forward
                drawn += _axes(bpy, scene, matrix @ Matrix.Diagonal((1.0, -1.0, -1.0, 1.0)), size * 0.7, obj.name, thickness)
                label_at = matrix.translation + view_up * size * 0.2
            else:
                drawn += _axes(bpy, scene, matrix, size * (1.2 if role == "OUTPUT" else 1.0), obj.name, thickness * 1.3)
                drawn.append(matrix.translation)
                label_at = matrix.translation - view_up * size * 0.35 - view_matrix.col[0].xyz * size * 0.3
            _label(bpy, scene, obj.name, label_at, size * 0.28, view_rotation)
        for part in parts:
            copy = bpy.data.objects.new(f"{part.name} overview", part.data)
            scene.collection.objects.link(copy)
            copy.matrix_world = part.matrix_world
            copy.color = (0.55, 0.55, 0.58, 1.0)
        # the true field-of-view cones (calibration.show_field_of_view), drawn as they are
        for fov in (o for o in source_scene.objects if "calibration_fov" in o.keys() and o.type == "MESH"):
            points = [fov.matrix_world @ v.co for v in fov.data.vertices]
            apex, rim = points[0], points[1:]
            blue = (0.1, 0.35, 0.85, 1.0)
            for i, (a, b) in enumerate(zip(rim, rim[1:] + rim[:1])):
                _bar(bpy, scene, a, b, thickness * 0.4, blue, f"{fov.name}_rim")
                if i % max(1, len(rim) // 16) == 0:
                    _bar(bpy, scene, apex, a, thickness * 0.25, blue, f"{fov.name}_ray")
            drawn += rim[::8]
        # frame everything drawn (the extension's own framing, as in the review report's picture)
        picture.frame_in_workbench(scene, drawn, centre, view_matrix, extent, width, height, name="overview",
                                   margin=1.25, background=(0.92, 0.92, 0.9))
        scene.render.filepath = str(filepath)
        compat.render_still(scene)
    finally:
        picture.remove_scene(scene)
