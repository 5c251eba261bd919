"""Scene handlers: the render resolution and pixel aspect follow the scene camera, the index
of rig objects (binding) hears of new objects, undo and new files, a locked stereo pair moves
as one and its overlap mesh and figures follow its T_0->1 and intrinsics (overlap_mesh).

They are per scene in Blender, so when the scene camera becomes another calibrated camera
(Look Through, Ctrl+Numpad0, a script), its resolution is applied once. Changes the user makes
afterwards (a lower resolution percentage for quick renders) are left alone.
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import binding, stereo_overlap as overlap_mesh

#: scene name -> name of the camera last applied
_last_camera: dict[str, str] = {}


@persistent
def follow_scene_camera(scene, _depsgraph=None):
    camera = scene.camera
    # only calibrated cameras count: a temporary camera (a preview render) and back changes nothing
    if camera is None or binding.role(camera) != binding.ROLE_CAMERA:
        return
    if _last_camera.get(scene.name) == camera.name:
        return
    _last_camera[scene.name] = camera.name
    try:
        binding.apply_scene_resolution(scene, camera)
    except Exception as err:  # a broken object must not break every depsgraph update
        print(f"Camera-IMU Calibration: cannot apply the resolution of {camera.name}: {err}")


@persistent
def notice_new_objects(_scene, depsgraph=None):
    if depsgraph is not None:
        binding.notice_new_objects(depsgraph)


def _guarded(what: str, work, *args) -> None:
    """``work(*args)``; a broken rig must not break every depsgraph update: say so instead."""
    try:
        work(*args)
    except Exception as err:
        print(f"Camera-IMU Calibration: cannot {what}: {err}")


@persistent
def keep_stereo_pairs_before_update(scene, *_args):
    _guarded("keep a stereo pair together", binding.keep_stereo_pairs_before_update, scene)


@persistent
def keep_stereo_pairs(_scene, depsgraph=None):
    if depsgraph is not None:
        _guarded("keep a stereo pair together", binding.keep_stereo_pairs, depsgraph)


@persistent
def keep_stereo_overlaps(scene, *_args):
    _guarded("update a stereo overlap", overlap_mesh.sync_overlaps, scene)


@persistent
def forget_cameras(*_args):
    _last_camera.clear()
    binding.forget_rig_indexes()


@persistent
def forget_rig_indexes(*_args):
    binding.forget_rig_indexes()


_HANDLERS = (("depsgraph_update_post", follow_scene_camera), ("depsgraph_update_post", notice_new_objects),
             ("depsgraph_update_pre", keep_stereo_pairs_before_update), ("depsgraph_update_post", keep_stereo_pairs),
             ("depsgraph_update_post", keep_stereo_overlaps),
             ("load_post", forget_cameras), ("undo_post", forget_rig_indexes), ("redo_post", forget_rig_indexes))


def register():
    for name, function in _HANDLERS:
        getattr(bpy.app.handlers, name).append(function)


def unregister():
    for name, function in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if function in handlers:
            handlers.remove(function)
    _last_camera.clear()
    binding.forget_rig_indexes()
