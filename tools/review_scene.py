"""A textured scene and small stereo calibrations to review a stereo pair on (the Blender tests'
scene, and the README's example pair).

    .venv/bin/python tools/review_scene.py   # writes examples/stereo/: calibration.json, left.png, right.png

``pair_calibration(model)`` is a 320 x 200 stereo pair (Brown-Conrady or Kannala-Brandt-4, an
8 cm baseline, a fraction of a degree between the cameras); ``textured_scene(bpy, camera)``
puts a wall and two boxes in front of a camera, covered with an emissive high-contrast noise
whose blobs are about the same size in the image everywhere (what SIFT finds), with no lighting
noise. The example pair is the two distortion previews of that scene (Cycles, 32 samples).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from addon.calibration import document, json_text  # noqa: E402
from addon.review.rectification import rotation_from_vector  # noqa: E402
from addon.geometry.transforms import rigid  # noqa: E402

SIZE = dict(imageWidth=320, imageHeight=200, principalPointX=161.3, principalPointY=98.7)
#: IMU to the left camera: the camera looks along the IMU's x axis, its y axis down
IMU_TO_LEFT = rigid(np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), [0.02, -0.06, 0.01])
KANNALA_BRANDT4 = [-0.042199872, -0.0024873, -0.0156296, 0.008040966]


def pair_calibration(model: str = "brown-conrady", relative=(0.004, -0.006, 0.003),
                     translation=(-0.08, 0.001, -0.0005)) -> document.Calibration:
    """A 320 x 200 stereo pair: ``imuToCamera_1 = [rotation(relative) | translation] . imuToCamera_0``."""
    if model == "brown-conrady":
        intrinsics, coefficients = dict(SIZE, focalLengthX=380.0, focalLengthY=380.0), [-0.25, 0.07, 0.0004, -0.0003, 0.0, 0.0, 0.0, 0.0]
    elif model == "kannala-brandt4":
        intrinsics, coefficients = dict(SIZE, focalLengthX=360.0, focalLengthY=360.0), list(KANNALA_BRANDT4)
    else:
        raise ValueError(f"no example pair of model {model!r}")
    imu_to_right = rigid(rotation_from_vector(relative), translation) @ IMU_TO_LEFT
    cameras = [dict(intrinsics, model=model, distortionCoefficients=coefficients, imuToCamera=m.tolist())
               for m in (IMU_TO_LEFT, imu_to_right)]
    return document.parse_calibration({"cameras": cameras})


def _texture(bpy, scale: float):
    material = bpy.data.materials.new(f"noise {scale:g}")
    if material.node_tree is None:  # Blender < 5 makes materials without nodes
        material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    coordinates = nodes.new("ShaderNodeTexCoord")
    noise = nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = scale
    noise.inputs["Detail"].default_value = 3.0
    ramp = nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].position = 0.4
    ramp.color_ramp.elements[1].position = 0.6
    emission = nodes.new("ShaderNodeEmission")
    output = nodes.new("ShaderNodeOutputMaterial")
    links.new(coordinates.outputs["Object"], noise.inputs["Vector"])
    links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
    links.new(ramp.outputs["Color"], emission.inputs["Color"])
    links.new(emission.outputs["Emission"], output.inputs["Surface"])
    return material


def textured_scene(bpy, camera_obj) -> None:
    """A wall 2.5 m and two boxes 1.3 and 1.7 m in front of ``camera_obj``."""
    from mathutils import Matrix

    pose = camera_obj.matrix_world
    for kind, location, size in (("plane", (0.0, 0.0, -2.5), 4.0), ("cube", (-0.3, 0.1, -1.3), 0.25),
                                 ("cube", (0.35, -0.15, -1.7), 0.3)):
        if kind == "plane":
            bpy.ops.mesh.primitive_plane_add(size=1.0)
        else:
            bpy.ops.mesh.primitive_cube_add(size=1.0)
        obj = bpy.context.active_object
        turn = Matrix.Rotation(0.5, 4, "Y") @ Matrix.Rotation(0.4, 4, "X") if kind == "cube" else Matrix.Identity(4)
        obj.matrix_world = pose @ Matrix.Translation(location) @ turn @ Matrix.Scale(size, 4)
        # about 40 blobs per metre at 1 m: the same size in the image at every depth
        obj.data.materials.append(_texture(bpy, 40.0 * size / -location[2]))
    bpy.context.scene.view_settings.view_transform = "Standard"
    bpy.context.view_layer.update()


def main() -> None:
    import blender_session

    bpy, _ = blender_session.start()
    folder = ROOT / "examples" / "stereo"
    folder.mkdir(parents=True, exist_ok=True)
    json_text.dump(pair_calibration("brown-conrady"), folder / "calibration.json")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_scene.calibration_json(filepath=str(folder / "calibration.json"))
    textured_scene(bpy, bpy.data.objects["cam0"])
    out = ROOT / "out" / "stereo-example"
    bpy.ops.calibration.stereo_check(directory=str(out), samples=32)
    for name in ("left.png", "right.png"):
        (folder / name).write_bytes((out / name).read_bytes())
    print(f"wrote {folder}/calibration.json, left.png, right.png")


if __name__ == "__main__":
    main()
