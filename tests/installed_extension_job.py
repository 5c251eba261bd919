"""Run in a fresh process by test_extension_package.py: install a built zip into a new
Blender user folder with Blender's own operator, enable it, import and export through it.

    python installed_extension_job.py PACKAGE.zip IN.json OUT.json USER_FOLDER
"""

import json
import os
import sys

package, source, target, user = sys.argv[1:5]
os.environ["BLENDER_USER_RESOURCES"] = user
import bpy  # noqa: E402  (after BLENDER_USER_RESOURCES)

os.makedirs(os.path.join(user, "extensions", "blender_org"), exist_ok=True)
result = {"install": sorted(bpy.ops.extensions.package_install_files(filepath=package, repo="user_default", enable_on_install=True))}
bpy.ops.wm.read_homefile(use_empty=True)
module = "bl_ext.user_default.camera_imu_calibration"
result["enabled"] = module in bpy.context.preferences.addons
result["installed_at"] = os.path.dirname(sys.modules[module].__file__)
result["import"] = sorted(bpy.ops.import_scene.calibration_json(filepath=source))
result["objects"] = sorted(o.name for o in bpy.context.scene.objects)
result["export"] = sorted(bpy.ops.export_scene.calibration_json(filepath=target))
site = os.path.join(user, "extensions", ".local", "lib", f"python{sys.version_info[0]}.{sys.version_info[1]}", "site-packages")
result["bundled_cv2"] = os.path.isdir(os.path.join(site, "cv2"))
result["bundled_yaml"] = os.path.isdir(os.path.join(site, "yaml"))
print("RESULT " + json.dumps(result))
