"""A rig in a CAD scene: found through the rig index (never a scan of the scene on a draw, an
export or an operator call), kept right when objects come and go, and exported the same when
its CAD parts come from a linked library (an override or an instanced collection). The costs are measured by
benchmarks/big_scene.py."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from blender_helpers import export_file, import_file
from samples import EXAMPLE, example, same_bits


def _binding(extension):
    return importlib.import_module(extension.__name__ + ".blender.binding")


def test_the_index_follows_duplicates_renames_deletions_and_collection_changes(bpy_scene, extension, tmp_path):
    bpy, binding = bpy_scene, _binding(extension)
    import_file(bpy, EXAMPLE)
    scene = bpy.context.scene
    imu = bpy.data.objects["imu"]
    assert sorted(o.name for o in binding.rig_members(scene, imu)) == ["cam0", "cam0_axes", "cam1", "cam1_axes", "imu", "output"]
    # a rename: found again
    bpy.data.objects["cam1"].name = "right camera"
    assert "right camera" in {o.name for o in binding.rig_members(scene, imu)}
    # a duplicate of the whole rig (Shift+D): two rigs, each exporting its own cameras
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    for obj in binding.rig_members(scene, imu):
        obj.select_set(True)
    bpy.context.view_layer.objects.active = imu
    bpy.ops.object.duplicate()
    bpy.context.view_layer.update()
    assert len(binding.rigs(scene)) == 2
    copy = next(i for i in binding.rigs(scene) if i != imu)
    copied = binding.rig_members(scene, copy)
    assert sorted(o.calibration.role for o in copied) == ["CAMERA", "CAMERA", "IMU", "OUTPUT"]  # the axes are not selectable
    assert not set(copied) & set(binding.rig_members(scene, imu))
    # a deletion: gone from the rig, no error
    bpy.data.objects.remove(bpy.data.objects["cam0_axes"])
    assert "cam0_axes" not in {o.name for o in binding.rig_members(scene, imu)}
    # a rig object made by a script, found without a depsgraph update
    bpy.ops.wm.read_homefile(use_empty=True)
    import_file(bpy, EXAMPLE)
    scene = bpy.context.scene
    assert len(binding.rigs(scene)) == 1
    assert binding.object_in_scene(scene, "cam0") == bpy.data.objects["cam0"]
    plain = bpy.data.objects.new("plain", None)
    scene.collection.objects.link(plain)
    assert binding.object_in_scene(scene, "plain") is None  # not a rig object
    # objects unlinked from the scene (a collection change) leave the scene's rigs
    bpy.context.scene.collection.children.unlink(bpy.data.collections["calibration"])
    bpy.context.view_layer.update()
    assert binding.rigs(scene) == []


def _library(bpy, path, mount_pose):
    """A CAD library: a collection "Housing" holding a part "mount" at ``mount_pose``."""
    bpy.ops.wm.read_homefile(use_empty=True)
    housing = bpy.data.collections.new("Housing")
    bpy.context.scene.collection.children.link(housing)
    mount = bpy.data.objects.new("mount", None)
    housing.objects.link(mount)
    mount.matrix_world = mount_pose
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def test_a_rig_on_a_linked_cad_part_exports_as_on_a_local_one(bpy_scene, extension, tmp_path):
    """CAD imports arrive as linked libraries: the IMU parented to a part of a library override
    exports the same imuToCamera and imuToOutput as when parented to a local copy of the part,
    after moving a camera of the rig."""
    from mathutils import Euler, Matrix

    bpy = bpy_scene
    mount_pose = Matrix.Translation((0.3, -0.2, 1.1)) @ Euler((0.2, -0.4, 1.3)).to_matrix().to_4x4()
    library = tmp_path / "housing.blend"
    _library(bpy, library, mount_pose)

    def rig_on(mount):
        import_file(bpy, EXAMPLE)
        assert bpy.ops.calibration.stereo_lock(lock=False) == {"FINISHED"}  # cam1 moves alone
        imu = bpy.data.objects["imu"]
        imu.parent = mount
        imu.matrix_parent_inverse = mount.matrix_world.inverted()
        bpy.context.view_layer.update()
        cam1 = bpy.data.objects["cam1"]
        cam1.rotation_euler.z += 0.01
        bpy.context.view_layer.update()
        return export_file(bpy, tmp_path / "out.json", rig="imu")

    # local part
    bpy.ops.wm.read_homefile(use_empty=True)
    local = bpy.data.objects.new("mount", None)
    bpy.context.scene.collection.objects.link(local)
    local.matrix_world = mount_pose
    bpy.context.view_layer.update()
    expected = rig_on(local)

    # the same part from the library, as a library override
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(library), link=True) as (source, target):
        target.collections = ["Housing"]
    linked = target.collections[0]
    bpy.context.scene.collection.children.link(linked)
    override = linked.override_hierarchy_create(bpy.context.scene, bpy.context.view_layer, do_fully_editable=True)
    bpy.context.view_layer.update()
    mount = next(o for o in override.all_objects if o.name.startswith("mount"))
    assert mount.override_library is not None
    overridden = rig_on(mount)

    # the same part as an instanced collection: the rig hangs under the instancing empty, which
    # stands where the part is (the instance's offset is the part's own pose here)
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(library), link=True) as (source, target):
        target.collections = ["Housing"]
    instance = bpy.data.objects.new("Housing instance", None)
    instance.instance_type = "COLLECTION"
    instance.instance_collection = target.collections[0]
    bpy.context.scene.collection.objects.link(instance)
    instance.matrix_world = mount_pose
    bpy.context.view_layer.update()
    assert instance.instance_collection.library is not None
    instanced = rig_on(instance)

    for exported in (overridden, instanced):
        for a, b in zip(exported["cameras"], expected["cameras"]):
            np.testing.assert_allclose(a["imuToCamera"], b["imuToCamera"], rtol=0, atol=1e-9)
        assert same_bits(exported["cameras"][0], example()["cameras"][0])  # untouched: exact
        assert same_bits(exported["imuToOutput"], example()["imuToOutput"])


def test_draws_exports_and_moves_do_not_index_the_scene_again(bpy_scene, extension, tmp_path, monkeypatch):
    """Once indexed, the rig's objects are found without a pass over the scene: the sidebar's
    draw for every role, an export, the operators' polls and a camera moved and exported
    again cost no scan of the 5,000 other objects."""
    from types import SimpleNamespace

    import big_scene

    bpy, binding = bpy_scene, _binding(extension)
    big_scene.fill(bpy, 5000)
    import_file(bpy, EXAMPLE)
    scene = bpy.context.scene
    binding.rigs(scene)
    passes = []
    real = binding._RigIndex.rebuild
    monkeypatch.setattr(binding._RigIndex, "rebuild", lambda self, s: (passes.append(s.name), real(self, s))[1])
    panel = bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_sidebar")
    owner = SimpleNamespace(layout=big_scene._Layout(), _draw_camera=lambda *a: panel._draw_camera(None, *a))
    for name in ("imu", "cam0", "cam1", "output", "cam0_axes"):
        panel.draw(owner, SimpleNamespace(scene=scene, active_object=bpy.data.objects[name]))
    assert export_file(bpy, tmp_path / "a.json", rig="imu")
    bpy.data.objects["cam1"].location.x += 0.01
    bpy.context.view_layer.update()
    moved = export_file(bpy, tmp_path / "b.json")
    assert bpy.ops.calibration.reset_camera.poll() and bpy.ops.export_scene.calibration_json.poll()
    assert passes == []
    assert moved["cameras"][1]["imuToCamera"] != example()["cameras"][1]["imuToCamera"]
