"""Why an operator is unavailable: what its ``poll()`` says (a greyed-out button's tooltip, the
error of a script's call).

Each check returns the reason, or ``""`` when the operator can run. Operators that take an
object's name (``camera=``) can only check what every call needs (a rig camera in the scene):
``poll()`` does not see the operator's options, so the active object is checked in ``execute``.
"""

from __future__ import annotations

import bpy

from ..blender import binding
from ..addon.errors import CalibrationError

NO_RIG = "no calibration rig in the scene"
NO_RIG_CAMERA = "no camera of a calibration rig in the scene"
NO_CAMERA = "no camera in the scene"
NOT_IMU = "the active object is not the IMU of a rig"


def answer(cls, reason: str) -> bool:
    """``poll()``'s result: ``True`` without a reason, else ``False`` with the reason shown."""
    if reason:
        cls.poll_message_set(reason)
        return False
    return True


def object_mode(context: bpy.types.Context) -> str:
    """Import selects the new rig and makes its IMU active: only in Object Mode."""
    return "" if context.mode == "OBJECT" else "switch to Object Mode to import a calibration"


def rig(context: bpy.types.Context) -> str:
    return "" if context.scene is not None and binding.rigs(context.scene) else NO_RIG


def rig_camera(context: bpy.types.Context) -> str:
    if context.scene is None or not any(binding.role(o) == binding.ROLE_CAMERA for o in binding.rig_objects(context.scene)):
        return NO_RIG_CAMERA
    return ""


def chosen_rig_camera(context: bpy.types.Context, name: str, hint: str = "") -> tuple[bpy.types.Object | None, str]:
    """The calibration camera an operator's ``camera`` option names in this scene (the active
    object when it is empty), and ``""``; or ``None`` and why not (``hint`` appended: what to
    select). ``poll()`` cannot check this: it does not see the options."""
    scene = context.scene
    if name:
        if name not in bpy.data.objects:
            return None, f"no object named {name!r}"
        obj = binding.object_in_scene(scene, name)
        what = repr(name)
    else:
        obj, what = context.active_object, "the active object"
    if obj is None or binding.role(obj) != binding.ROLE_CAMERA:
        where = f" in scene {scene.name!r}" if name else ""
        return None, f"{what} is not a camera of a calibration rig{where}" + (f": {hint}" if hint else "")
    return obj, ""


def camera(context: bpy.types.Context) -> str:
    # camera data-blocks, not the scene's objects: a CAD scene has tens of thousands of those
    if context.scene is None or not any(True for _ in bpy.data.cameras):
        return NO_CAMERA
    return ""


def new_rig(context: bpy.types.Context) -> str:
    """Make Rig from Selection: an empty outside a rig active, cameras outside a rig selected."""
    active = context.active_object
    if active is None:
        return "no active object: make the IMU's empty active, with the cameras selected"
    if active.type != "EMPTY":
        return "the active object is not an empty: make the IMU's empty active, with the cameras selected"
    if binding.role(active) != "NONE":
        return "the active object is part of a calibration rig already"
    if not any(o.type == "CAMERA" for o in context.selected_objects):
        return "no camera is selected: select the rig's cameras, with the IMU's empty active"
    return ""


def imu_without_output(context: bpy.types.Context) -> str:
    """Add Output Frame: the active object is the IMU of a rig with no output frame."""
    reason = rig(context)
    if reason:
        return reason
    imu = context.active_object
    if binding.role(imu) != binding.ROLE_IMU:
        return NOT_IMU
    try:
        if any(binding.role(o) == binding.ROLE_OUTPUT for o in binding.rig_members(context.scene, imu)):
            return f"rig {imu.name!r} has an output frame already"
    except CalibrationError as err:
        return str(err)
    return ""


def not_rendering(context: bpy.types.Context | None = None) -> str:
    """A preview sets the scene up for its own render: not while another render reads it."""
    return "Blender is rendering: wait for the render to end (Esc stops it)" if bpy.app.is_job_running("RENDER") else ""
