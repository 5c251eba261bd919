"""The scene binding: calibration document <-> Blender objects.

This package alone knows how a calibration lives in a scene:

- the OpenCV-to-Blender camera axis flip ``diag(1, -1, -1)`` (OpenCV looks down +Z with Y
  down, a Blender camera down -Z with Y up);
- the scene unit scale (the file is in metres, a CAD scene may be in millimetres);
- the float64 bookkeeping: Blender keeps transforms in float32, so each object carries the
  exact JSON of what it was imported from plus a snapshot of the pose it was given (as Blender
  holds it). An object whose pose still matches its snapshot exports its original numbers
  bit-for-bit; one that was moved or turned exports its original pose with that edit (read
  from the float32 matrices, ``sensor_edit``) applied in float64: a move keeps the rotation
  bit-for-bit, a turn about its own centre keeps the centre.

The rig: an IMU empty (the root), one camera object per ``cameras[]`` entry and an ``output``
empty when the file has ``imuToOutput``, all in one collection, parented to the IMU.
"""

from .units import (OPENCV_TO_BLENDER_CAMERA, metres_per_unit, to_numpy, to_blender, sensor_in_imu_units, relative_pose,
                    imu_to_sensor_from_scene, SensorEdit, sensor_edit, world_point_in_imu, world_direction_in_imu)
from .cameras import (ROLE_IMU, ROLE_CAMERA, ROLE_OUTPUT, ROLE_AXES, role, camera_entry, set_camera_entry,
                      current_imu_to_camera, current_imu_to_output, blender_settings_for, apply_intrinsics,
                      camera_in_sync, apply_resolution, apply_scene_resolution, look_through, blender_camera_settings)
from .rig_index import (rig_cameras, _RigIndex, notice_new_objects, forget_rig_indexes, rig_objects_changed,
                        rig_objects, object_in_scene, rig_members, rigs, imu_of, find_rig, rigs_in_collection)
from .rig import (build_rig, rig_to_update, update_rig, set_camera_entries, make_rig, open_blend, save_blend_copy,
                  export_text_of, read_rig, rig_imported_from)
from .stereo_lock import stereo_pair, cam0_to_cam1, set_stereo_lock, keep_stereo_pairs_before_update, keep_stereo_pairs
from .field_of_view import show_field_of_view, guide_mesh
from .output_frame import (TOLERANCE_KEY, FRD_KEY, current_imu_to_cameras, store_tolerance, current_tolerance,
                           add_output_frame, set_output_frame, scene_frd, store_frd_method, output_frame_angles)
from .review import (RECTIFICATION_KEY, RECTIFIED_FROM_KEY, STEREO_CHECK_KEY, GHOST_COLOUR, rectified_rig_name,
                     add_rectified_rig, rectified_from, rectification_figures_of, store_stereo_check, stereo_check_of,
                     store_image, set_background_image)
