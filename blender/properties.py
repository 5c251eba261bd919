"""What a calibration object stores (``Object.calibration``) and the panel's editable fields.

Blender's float properties are float32, so exact values live in JSON strings, and the
intrinsics are edited as text: what the user types is parsed as a float64, validated, and
written back to the camera's JSON, then the Blender camera follows.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from . import binding, stereo_overlap as overlap_mesh
from ..addon.calibration.document import MODEL_COEFFICIENT_COUNTS
from ..addon.errors import CalibrationError
from ..addon.lenses.model_conversion import convert_coefficients

_ROLES = (
    ("NONE", "None", "Not part of a calibration rig"),
    ("IMU", "IMU", "The IMU: root of a calibration rig"),
    ("CAMERA", "Camera", "A calibrated camera of the rig"),
    ("OUTPUT", "Output frame", "The output reference frame (imuToOutput)"),
    ("AXES", "Camera axes", "Draws a camera's OpenCV axes (X right, Y down, Z forward)"),
)

#: text field -> (JSON field, parser)
_INTRINSIC_FIELDS = {
    "image_width": ("imageWidth", "int"),
    "image_height": ("imageHeight", "int"),
    "focal_length_x": ("focalLengthX", "float"),
    "focal_length_y": ("focalLengthY", "float"),
    "principal_point_x": ("principalPointX", "float"),
    "principal_point_y": ("principalPointY", "float"),
}


def _owner(props) -> bpy.types.Object:
    return props.id_data


def _scene_of(obj):
    scene = bpy.context.scene
    return scene if scene is not None and scene.camera == obj else None


def _edit(props, **changes) -> None:
    obj = _owner(props)
    try:
        camera = binding.camera_entry(obj).with_changes(**changes)
    except CalibrationError as err:
        props.edit_error = err.message if not err.path else f"{err.path.split('.')[-1]}: {err.message}"
        return
    props.edit_error = ""
    binding.set_camera_entry(obj, camera, _scene_of(obj))


def _text_field(attribute: str, json_name: str, kind: str):
    def get(self):
        if self.role != "CAMERA" or not self.data_json:
            return ""
        return repr(getattr(binding.camera_entry(_owner(self)), attribute))

    def set_(self, text):
        text = text.strip()
        try:
            value = int(text) if kind == "int" else float(text)
        except ValueError:
            self.edit_error = f"{json_name}: {text!r} is not a {'whole number' if kind == 'int' else 'number'}"
            return
        _edit(self, **{attribute: value})

    return StringProperty(
        name=json_name,
        description=f"The calibration's {json_name}, exact (float64); type a new value to edit it",
        get=get,
        set=set_,
    )


def _get_coefficients(self):
    if self.role != "CAMERA" or not self.data_json:
        return ""
    return ", ".join(repr(c) for c in binding.camera_entry(_owner(self)).distortion_coefficients)


def _set_coefficients(self, text):
    parts = [p for p in text.replace(";", ",").replace("[", " ").replace("]", " ").replace(",", " ").split()]
    try:
        values = [float(p) for p in parts]
    except ValueError as err:
        self.edit_error = f"distortionCoefficients: {err}"
        return
    _edit(self, distortion_coefficients=values)


def _get_shift(self):
    if self.role != "CAMERA" or not self.data_json:
        return ""
    shift = binding.camera_entry(_owner(self)).imu_to_camera_shift_seconds
    return "" if shift is None else repr(shift)


def _set_shift(self, text):
    text = text.strip()
    try:
        value = float(text) if text else None  # empty: the file has no time offset
    except ValueError:
        self.edit_error = f"imuToCameraShiftSeconds: {text!r} is not a number"
        return
    _edit(self, imu_to_camera_shift_seconds=value)


_MODEL_ITEMS = tuple(
    (name, name, f"{name}: " + " or ".join(str(n) for n in counts) + " distortion coefficients")
    for name, counts in MODEL_COEFFICIENT_COUNTS.items()
)


def _get_model(self):
    if self.role != "CAMERA" or not self.data_json:
        return 0
    model = binding.camera_entry(_owner(self)).model
    return list(MODEL_COEFFICIENT_COUNTS).index(model)


def _set_model(self, value):
    model = list(MODEL_COEFFICIENT_COUNTS)[value]
    camera = binding.camera_entry(_owner(self))
    if model == camera.model:
        return
    # what carries over by meaning (k1, k2 stay k1, k2; p1, p2 stay p1, p2), the rest zeroed
    coefficients = convert_coefficients(camera.model, camera.distortion_coefficients, model)
    _edit(self, model=model, distortion_coefficients=coefficients)


def _overlap_changed(self, context):
    overlap_mesh.sync_overlap(context.scene, _owner(self))


class CalibrationObjectProperties(bpy.types.PropertyGroup):
    role: EnumProperty(name="Role", items=_ROLES, default="NONE", description="What this object is in its calibration rig")
    rig_id: StringProperty(name="Rig", description="Identifies the rig this object belongs to", options={"HIDDEN"})
    index: IntProperty(name="Camera index", description="Position of the camera in cameras[]", min=0)
    data_json: StringProperty(
        name="Calibration data",
        description="The exact calibration values of this object, as JSON (float64)",
        options={"HIDDEN"},
    )
    rest_pose_json: StringProperty(options={"HIDDEN"}, description="Pose given at import, to tell moved objects from untouched ones")
    source_path: StringProperty(name="Source file", subtype="FILE_PATH", description="The file this rig was imported from")
    stereo_locked: BoolProperty(
        name="Stereo Pair Locked",
        description="cam0 and cam1 move as one: moving either carries the other, keeping the calibrated T_0->1",
        default=False,
    )
    stereo_json: StringProperty(options={"HIDDEN"}, description="T_0->1 of the locked pair, exact (float64), as JSON")
    stereo_leader: IntProperty(options={"HIDDEN"}, default=0, min=0, max=1,
                               description="The camera of the locked pair moved last: the other one follows it")
    show_overlap: BoolProperty(
        name="Show Stereo Overlap",
        description="Show what both cameras of the locked pair see, up to the overlap distance, as a translucent mesh "
                    "under cam0 (rebuilt when T_0->1 or the intrinsics change; removed on unlock)",
        default=False,
        update=_overlap_changed,
    )
    overlap_distance: FloatProperty(
        name="Overlap Distance",
        description="How far the stereo overlap reaches, in metres along the pair's forward axis (the mean of the two "
                    "optical axes, from the midpoint of the camera centres); the volume in the panel is up to it",
        default=1.0, min=1e-3, soft_max=20.0, update=_overlap_changed,
    )
    source_text: StringProperty(
        options={"HIDDEN"},
        description="The text of the calibration.json this rig was imported from: an export keeps its spelling of every unchanged value",
    )
    edit_error: StringProperty(name="Last edit error", description="Why the last edit of a value was refused")

    image_width: _text_field("image_width", "imageWidth", "int")
    image_height: _text_field("image_height", "imageHeight", "int")
    focal_length_x: _text_field("focal_length_x", "focalLengthX", "float")
    focal_length_y: _text_field("focal_length_y", "focalLengthY", "float")
    principal_point_x: _text_field("principal_point_x", "principalPointX", "float")
    principal_point_y: _text_field("principal_point_y", "principalPointY", "float")
    model: EnumProperty(name="Model", items=_MODEL_ITEMS, get=_get_model, set=_set_model, description="Camera model")
    distortion_coefficients: StringProperty(
        name="distortionCoefficients",
        description="Distortion coefficients, exact, separated by commas",
        get=_get_coefficients,
        set=_set_coefficients,
    )
    imu_to_camera_shift_seconds: StringProperty(
        name="imuToCameraShiftSeconds",
        description="The camera-IMU time offset in seconds, exact (float64): t_imu = t_camera - shift (Kalibr's "
                    "timeshift_cam_imu negated); empty when the file has none",
        get=_get_shift,
        set=_set_shift,
    )


classes = (CalibrationObjectProperties,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Object.calibration = PointerProperty(type=CalibrationObjectProperties)


def unregister():
    del bpy.types.Object.calibration
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
