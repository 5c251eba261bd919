"""Run by test_extension_package.py in a venv that holds only bpy (and numpy, which Blender
ships): install a built zip into a new Blender user folder with Blender's own operator, enable
it, and use it as a user would: import and export a calibration, render a small distortion
preview (the bundled OpenCV), convert to Kalibr YAML (the bundled PyYAML).

    python installed_extension_job.py PACKAGE.zip IN.json WORK_FOLDER USER_FOLDER

Prints one line ``RESULT {json}``.
"""

import importlib.util
import json
import os
import sys

package, source, work, user = sys.argv[1:5]
os.environ["BLENDER_USER_RESOURCES"] = user
result = {
    "python": "%d.%d" % sys.version_info[:2],
    # nothing may come from this environment: the extension has to bring these itself
    "cv2_before": importlib.util.find_spec("cv2") is not None,
    "yaml_before": importlib.util.find_spec("yaml") is not None,
}
import bpy  # noqa: E402  (after BLENDER_USER_RESOURCES)

result["blender"] = bpy.app.version_string
os.makedirs(os.path.join(user, "extensions", "blender_org"), exist_ok=True)
result["install"] = sorted(bpy.ops.extensions.package_install_files(filepath=package, repo="user_default", enable_on_install=True))
bpy.ops.wm.read_homefile(use_empty=True)
name = "bl_ext.user_default.camera_imu_calibration"
result["enabled"] = name in bpy.context.preferences.addons
addon = sys.modules[name]
result["installed_at"] = os.path.dirname(addon.__file__)
result["import"] = sorted(bpy.ops.import_scene.calibration_json(filepath=source))
result["objects"] = sorted(o.name for o in bpy.context.scene.objects)
result["export"] = sorted(bpy.ops.export_scene.calibration_json(filepath=os.path.join(work, "exported.json")))

preview = os.path.join(work, "cam0_preview.png")
result["preview"] = sorted(bpy.ops.calibration.render_preview(camera="cam0", filepath=preview, samples=1, scale=0.05))
result["preview_written"] = os.path.getsize(preview) if os.path.exists(preview) else 0
camchain = os.path.join(work, "camchain.yaml")
result["convert_exit"] = addon.blender.cli.cli_handler(["convert", source, camchain])
result["camchain"] = open(camchain).read() if os.path.exists(camchain) else ""

import cv2  # noqa: E402  (now from the extension's own site-packages)
import yaml  # noqa: E402

result["cv2"] = [cv2.__version__, os.path.dirname(cv2.__file__)]
result["yaml"] = [yaml.__version__, os.path.dirname(yaml.__file__)]
result["numpy"] = __import__("numpy").__version__
print("RESULT " + json.dumps(result))
