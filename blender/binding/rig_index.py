"""The rig index: finding a rig's objects fast in big scenes, kept current by the handlers."""

from __future__ import annotations

from typing import Iterable

import bpy

from ...addon.errors import CalibrationError
from .cameras import ROLE_CAMERA, ROLE_IMU, role


def rig_cameras(scene: bpy.types.Scene, imu: bpy.types.Object) -> list[bpy.types.Object]:
    """The rig's camera objects in ``cameras[]`` order; refused unless their indices are 0..n-1."""
    cameras = _sorted_cameras(rig_members(scene, imu))
    if [o.calibration.index for o in cameras] != list(range(len(cameras))):
        names = ", ".join(f"{o.name} ({o.calibration.index})" for o in cameras)
        raise CalibrationError(f"rig {imu.name!r}: camera indices are not 0, 1, ...: {names}")
    return cameras


# --------------------------------------------------------------------------------------------
# finding and reading a rig


def _imu_above(obj: bpy.types.Object) -> bpy.types.Object | None:
    parent = obj.parent
    while parent is not None:
        if role(parent) == ROLE_IMU:
            return parent
        parent = parent.parent
    return None


# --------------------------------------------------------------------------------------------
# finding rigs: an index of the scene's rig objects, so that nothing scans a CAD scene's
# tens of thousands of objects on a draw, an export or an operator call


class _RigIndex:
    """The rig objects of one scene, by rig id: found by one pass over ``scene.objects``, and
    found again only when that may have changed: this module made or removed rig objects
    (``rig_objects_changed``), a depsgraph update showed a rig object the index does not hold
    (a duplicate, a link) or a change of collections, an undo or a new file, or an entry no
    longer resolves to the object it was (a rename, a deletion, a new rig id). Nothing here is
    proportional to the scene but the pass itself (even ``len(bpy.data.objects)`` counts them)."""

    def __init__(self):
        self.by_rig: dict[str, list[tuple[str, str | None]]] = {}
        self.stale = True

    def rebuild(self, scene: bpy.types.Scene) -> None:
        self.by_rig = {}
        for obj in scene.objects:
            if role(obj) != "NONE":
                self.by_rig.setdefault(obj.calibration.rig_id, []).append(_key(obj))
        self.stale = False

    def objects(self, scene: bpy.types.Scene, rig_id: str | None = None) -> list[bpy.types.Object]:
        """The rig objects (of ``rig_id``, or of every rig), each still what it was indexed as."""
        for attempt in (0, 1):
            if self.stale:
                self.rebuild(scene)
            keys = self.by_rig.get(rig_id, []) if rig_id is not None else [k for ks in self.by_rig.values() for k in ks]
            found = [_resolve(key) for key in keys]
            if all(obj is not None and role(obj) != "NONE" and (rig_id is None or obj.calibration.rig_id == rig_id)
                   for obj in found):
                return found
            self.stale = True  # renamed, removed or re-identified since: index again, once
        return [obj for obj in found if obj is not None and role(obj) != "NONE"]


_indexes: dict[int, _RigIndex] = {}


def _key(obj: bpy.types.Object) -> tuple[str, str | None]:
    return obj.name, obj.library.filepath if obj.library is not None else None


def _resolve(key: tuple[str, str | None]) -> bpy.types.Object | None:
    name, library = key
    return bpy.data.objects.get(name if library is None else (name, library))  # a hash lookup, not a scan


def _index(scene: bpy.types.Scene) -> _RigIndex:
    return _indexes.setdefault(scene.as_pointer(), _RigIndex())


def notice_new_objects(depsgraph: bpy.types.Depsgraph) -> None:
    """After a depsgraph update: a change of collections (objects linked to or unlinked from the
    scene), or a rig object the index does not hold (a duplicate, an undo, a link), makes its
    scene's index stale. Costs what the update holds, not the scene (a move changes nothing)."""
    index = _indexes.get(depsgraph.scene.as_pointer())
    if index is None or index.stale:
        return
    if depsgraph.id_type_updated("COLLECTION"):  # objects linked to or unlinked from the scene
        index.stale = True
        return
    if not depsgraph.id_type_updated("OBJECT"):
        return
    known = None
    for update in depsgraph.updates:
        obj = update.id
        if isinstance(obj, bpy.types.Object) and role(obj) != "NONE":
            if known is None:
                known = {k for keys in index.by_rig.values() for k in keys}
            if _key(obj) not in known:
                index.stale = True
                return


def forget_rig_indexes() -> None:
    """A new file (load_post), an undo or a redo: every scene is new."""
    _indexes.clear()


def rig_objects_changed() -> None:
    """Rig objects were made, given a role or removed here: index every scene again when asked."""
    for index in _indexes.values():
        index.stale = True


def rig_objects(scene: bpy.types.Scene, rig_id: str | None = None) -> list[bpy.types.Object]:
    """The scene's objects that belong to a rig (with ``rig_id``: to that rig id), from the index."""
    return _index(scene).objects(scene, rig_id)


def object_in_scene(scene: bpy.types.Scene, name: str) -> bpy.types.Object | None:
    """The rig object named ``name`` in ``scene`` (None if there is none), without a scan."""
    obj = bpy.data.objects.get(name)
    if obj is None or role(obj) == "NONE":
        return None
    return obj if any(o == obj for o in rig_objects(scene, obj.calibration.rig_id)) else None


def rig_members(scene: bpy.types.Scene, imu: bpy.types.Object) -> list[bpy.types.Object]:
    """The objects of ``imu``'s rig: its sensors below it, and those re-parented elsewhere.

    A duplicated rig (Shift+D) shares the original's id: its objects belong to the IMU they
    hang under; an object re-parented away from a duplicated rig cannot be told apart.
    """
    same_id = rig_objects(scene, imu.calibration.rig_id)
    imus = [obj for obj in same_id if role(obj) == ROLE_IMU]
    members = []
    for obj in same_id:
        owner = obj if role(obj) == ROLE_IMU else _imu_above(obj)
        if owner is None and len(imus) > 1:
            names = ", ".join(sorted(i.name for i in imus))
            raise CalibrationError(
                f"{obj.name!r} belongs to a rig that was duplicated ({names}): parent it under one of them"
            )
        if owner is None or owner == imu:
            members.append(obj)
    return members


def rigs(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    """The IMU empty of every rig in the scene."""
    return [obj for obj in rig_objects(scene) if role(obj) == ROLE_IMU]


def imu_of(obj: bpy.types.Object | None, scene: bpy.types.Scene) -> bpy.types.Object | None:
    if obj is None or role(obj) == "NONE":
        return None
    if role(obj) == ROLE_IMU:
        return obj
    above = _imu_above(obj)
    if above is not None and above.calibration.rig_id == obj.calibration.rig_id:
        return above
    for candidate in rig_objects(scene, obj.calibration.rig_id):
        if role(candidate) == ROLE_IMU:
            return candidate
    return None


def find_rig(scene: bpy.types.Scene, active: bpy.types.Object | None = None, name: str = "",
             collection: str = "") -> bpy.types.Object:
    """The rig to work on: the one named, else the one in ``collection``, else the active
    object's, else the only one."""
    if name:
        obj = object_in_scene(scene, name)
        imu = imu_of(obj, scene)
        if imu is None:
            raise CalibrationError(f"no calibration rig named {name!r} in scene {scene.name!r}")
        return imu
    if collection:
        return _rig_in_collection(scene, collection, active)
    imu = imu_of(active, scene)
    if imu is not None:
        return imu
    found = rigs(scene)
    if not found:
        raise CalibrationError(f"scene {scene.name!r} has no calibration rig (import a calibration.json first)")
    if len(found) > 1:
        names = ", ".join(sorted(o.name for o in found))
        raise CalibrationError(f"scene {scene.name!r} has {len(found)} rigs ({names}): select an object of the one to export")
    return found[0]


def rigs_in_collection(scene: bpy.types.Scene, collection: bpy.types.Collection) -> list[bpy.types.Object]:
    """The IMUs of the rigs that have objects in ``collection`` (or its children) in ``scene``."""
    in_scene = set(rig_objects(scene))
    imus = {imu_of(obj, scene) for obj in collection.all_objects if role(obj) != "NONE" and obj in in_scene}
    return sorted((imu for imu in imus if imu is not None), key=lambda imu: imu.name)


def _rig_in_collection(scene: bpy.types.Scene, name: str, active: bpy.types.Object | None) -> bpy.types.Object:
    collection = bpy.data.collections.get(name)
    if collection is None:
        raise CalibrationError(f"no collection named {name!r}")
    found = rigs_in_collection(scene, collection)
    if not found:
        raise CalibrationError(f"collection {name!r} holds no calibration rig in scene {scene.name!r}")
    if len(found) > 1:
        imu = imu_of(active, scene)
        if imu in found:
            return imu
        names = ", ".join(o.name for o in found)
        raise CalibrationError(f"collection {name!r} holds {len(found)} rigs ({names}): select an object of the one to export")
    return found[0]


def _sorted_cameras(objects: Iterable[bpy.types.Object]) -> list[bpy.types.Object]:
    return sorted((o for o in objects if role(o) == ROLE_CAMERA), key=lambda o: (o.calibration.index, o.name))
