"""Other calibration file formats <-> calibration.json documents (no bpy).

A *document* is the plain dict shape of calibration.json::

    {"cameras": [{"imageWidth", "imageHeight", "focalLengthX", "focalLengthY",
                  "principalPointX", "principalPointY", "model",
                  "distortionCoefficients", "imuToCamera"}, ...],
     "imuToOutput": 4x4 (optional)}

Modules, each with ``read_*(text_or_path)``, ``write_*(...) -> str``, ``load(path)`` and
``dump(..., path)``:

- ``kalibr``: Kalibr ``camchain.yaml`` / ``camchain-imucam.yaml``
- ``kalibr_target``: Kalibr calibration target YAML (AprilGrid, checkerboard)
- ``ros_camera_info``: ROS ``camera_info`` YAML (camera_calibration_parsers layout)
- ``opencv_stereo``: OpenCV FileStorage stereo YAML (``!!opencv-matrix`` nodes)

``common`` holds what they share: a strict YAML loader that keeps every double and names
the file and field of what is wrong, a lossless float writer, atomic file writes and typed
access to the cameras of a document. It imports none of the format modules.
"""

from .common import (BROWN_CONRADY_NAMES, IDENTITY_4, ROTATION_TOLERANCE, OpenCVMatrix, read_source, parse_yaml,
                     MAX_EXPANDED_VALUES, load_mapping, describe, Fields, check_rigid, is_identity, rigid_inverse,
                     relative_transform, compose, identity, Camera, make_camera, document_cameras, first_nonzero,
                     equidistant_coefficients, yaml_float, yaml_floats, yaml_string, dropped, unheld_fields, INTRINSIC_FIELDS)
