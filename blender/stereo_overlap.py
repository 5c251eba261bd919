"""The stereo overlap of a locked pair in the scene: the mesh ``<rig>_overlap`` (what both
cameras see, up to the rig's overlap distance) under cam0, and its figures (volume, near
distance) cached on the rig's IMU object for the panel. The geometry is the core's
(``addon.stereo_overlap``, exact for the 64-ray cones).

``sync_overlaps`` runs after every depsgraph update (blender/handlers.py) and on the rig's own edits:
it recomputes only when what the overlap depends on changed (T_0->1, either camera's
intrinsics, the distance, the toggle, the scene unit), so a move of the locked pair costs
nothing here; the mesh rides along as cam0's child. Unlocked, the mesh and figures are removed.
"""

from __future__ import annotations

import json

import bpy

from . import binding
from ..addon.lenses import stereo_overlap
from ..addon.errors import CalibrationError

#: the rig's cached figures (JSON text: an ID property cannot hold None)
FIGURES_KEY = "calibration_overlap"
COLOUR = (1.0, 0.55, 0.1, 0.3)


def mesh_name(imu: bpy.types.Object) -> str:
    return f"{imu.name}_overlap"


def figures_of(imu: bpy.types.Object | None) -> dict | None:
    """The locked pair's overlap figures as last computed (``stereo_overlap.Overlap.figures``,
    or ``{"error": ...}``), None when the pair is not locked or not computed yet."""
    if imu is None or FIGURES_KEY not in imu:
        return None
    return json.loads(imu[FIGURES_KEY])


def _remove_mesh(imu: bpy.types.Object, cam0: bpy.types.Object | None) -> None:
    obj = bpy.data.objects.get(mesh_name(imu))
    if obj is not None and obj.type == "MESH" and (cam0 is None or obj.parent == cam0) and "calibration_overlap_of" in obj:
        mesh = obj.data
        bpy.data.objects.remove(obj)
        if mesh.users == 0:
            bpy.data.meshes.remove(mesh)


def sync_overlap(scene: bpy.types.Scene, imu: bpy.types.Object) -> None:
    """Bring the rig's overlap figures and mesh up to date (see the module's docstring)."""
    pair = None
    if imu.calibration.stereo_locked:
        try:
            pair = binding.stereo_pair(scene, imu)
        except CalibrationError:  # an ambiguous duplicate: export says so
            pair = None
    if pair is None:
        if FIGURES_KEY in imu:
            del imu[FIGURES_KEY]
        _remove_mesh(imu, None)
        return
    props = imu.calibration
    cam0, cam1 = pair
    show = props.show_overlap
    unit = binding.metres_per_unit(scene)
    key = json.dumps([props.stereo_json, cam0.calibration.data_json, cam1.calibration.data_json, props.overlap_distance,
                      stereo_overlap.DEFAULT_RAYS, show, unit, imu.name])
    cached = figures_of(imu)
    if cached is not None and cached.get("key") == key and (bpy.data.objects.get(mesh_name(imu)) is not None) == cached["mesh"]:
        return
    try:
        found = stereo_overlap.pair_overlap(json.loads(cam0.calibration.data_json), json.loads(cam1.calibration.data_json),
                                            binding.cam0_to_cam1(imu), props.overlap_distance, path=imu.name, mesh=show)
    except Exception as err:  # noqa: BLE001 - a guide: say why in the panel, once, not at every update
        message = str(err) if isinstance(err, CalibrationError) else f"cannot compute it: {type(err).__name__}: {err}"
        imu[FIGURES_KEY] = json.dumps({"key": key, "mesh": False, "error": message})
        _remove_mesh(imu, cam0)
        return
    built = bool(show and len(found.faces))
    if built:
        obj = binding.guide_mesh(mesh_name(imu), cam0, found.vertices / unit, found.faces.tolist(), "SOLID", COLOUR)
        obj["calibration_overlap_of"] = props.rig_id
    else:
        _remove_mesh(imu, cam0)
    imu[FIGURES_KEY] = json.dumps({"key": key, "mesh": built, **found.figures()})


def sync_overlaps(scene: bpy.types.Scene) -> None:
    """``sync_overlap`` for every rig of the scene."""
    for imu in binding.rigs(scene):
        sync_overlap(scene, imu)
