"""Record a synthetic calibration sequence of the active object's rig, in its scene."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from ..blender import binding
from ..addon.errors import CalibrationError
from . import polls


class CALIBRATION_OT_record(bpy.types.Operator):
    """Render a synthetic calibration recording of this rig in this scene (its CAD parts occlude): the rig moving in front of a stationary target, every camera through its exact lens model, the IMU from the trajectory (Spectacular AI SDK and EuRoC layouts)"""

    bl_idname = "calibration.record"
    bl_label = "Record Calibration Sequence"
    bl_options = {"REGISTER", "UNDO"}  # one undo step, though the scene is left as it was (it writes files)

    directory: StringProperty(name="Folder", description="The recording's folder", default="", subtype="DIR_PATH")
    target: StringProperty(name="Target", description="Kalibr target YAML (aprilgrid or checkerboard)", default="",
                           subtype="FILE_PATH")
    length: FloatProperty(name="Length", description="Seconds", default=10.0, min=1e-3, soft_max=600.0)
    fps: FloatProperty(name="Frame Rate", description="Frames per second; 0: automatic, the lowest of 10, 15, 20, 30, "
                       "40, 60 at which the target moves at most 12 px between frames (what the SDK's VIO tracks)",
                       default=0.0, min=0.0, soft_max=120.0)
    imu_rate: FloatProperty(name="IMU Rate", description="IMU samples per second", default=500.0, min=1e-3,
                            soft_max=2000.0)
    seed: IntProperty(name="Seed", description="The trajectory's (and the noise's) seed", default=0, min=0)
    imu_noise: StringProperty(name="IMU Noise", description="Kalibr imu.yaml (white noise and bias random walk); "
                              "empty: noise-free", default="", subtype="FILE_PATH")
    time_offset: FloatProperty(name="Time Offset", description="Frame stamps = exposure midpoints + this, in the "
                               "IMU's clock (seconds)", default=0.0, soft_min=-0.1, soft_max=0.1, precision=4)
    frames: StringProperty(name="Frames", description="A:B renders frames A to B-1 only (a shard); empty: all",
                           default="")
    samples: IntProperty(name="Samples", description="Cycles samples per pixel of each frame, split over its "
                         "sub-frames", default=4, min=1, soft_max=256)
    supersample: FloatProperty(name="Supersample", description="Ideal-render pixels per frame pixel", default=1.0,
                               min=0.25, soft_max=4.0)
    room: BoolProperty(name="Room", description="Build a textured room with furniture around the target and the path "
                       "for the renders (the command line's default without --scene)", default=False)
    exposure: FloatProperty(name="Exposure", description="Exposure time in seconds: motion blur over it",
                            default=0.005, min=0.0, max=1.0, precision=4)
    readout: FloatProperty(name="Readout", description="Rolling shutter readout in seconds, first row to last "
                           "(0: global shutter)", default=0.0, min=0.0, max=1.0, precision=4)
    read_noise: FloatProperty(name="Read Noise", description="Standard deviation in 8-bit levels", default=1.0,
                              min=0.0, max=64.0)
    gain: FloatProperty(name="Gain", description="8-bit levels per electron: shot noise of variance gain x level",
                        default=0.1, min=0.0, max=16.0)
    subframes: IntProperty(name="Sub-frames", description="Renders per frame over the exposure and readout "
                           "(0: enough that the image moves at most 2 px between two)", default=0, min=0, max=64)

    @classmethod
    def poll(cls, context):
        reason = polls.rig(context) or polls.not_rendering(context)
        if not reason and binding.imu_of(context.active_object, context.scene) is None:
            reason = "the active object is not part of a calibration rig"
        return polls.answer(cls, reason)

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self, width=420)

    def execute(self, context):
        from ..blender import recording
        from ..addon.synthetic import trajectory

        scene = context.scene
        imu = binding.imu_of(context.active_object, scene)
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            if not self.directory:
                raise CalibrationError("give the recording's folder", "directory")
            if not self.target:
                raise CalibrationError("give a Kalibr target YAML", "target")
            target, noise = recording.load_options(bpy.path.abspath(self.target),
                                                   bpy.path.abspath(self.imu_noise) if self.imu_noise else None)
            fps = self.fps
            if fps == 0.0:
                from ..addon.synthetic import recording as recording_core

                trajectory.check_timing(self.length, 10.0, self.imu_rate, self.time_offset)
                fps = recording_core.choose_fps(binding.read_rig(imu, scene), target, self.length, self.imu_rate,
                                                self.time_offset, self.seed, noise)
            timing = trajectory.check_timing(self.length, fps, self.imu_rate, self.time_offset)
            formation = recording.formation_options(self.exposure, self.readout, self.read_noise, self.gain,
                                                    self.subframes)

            def progress(fraction, text):
                wm.progress_update(fraction)
                print(f"{fraction * 100:5.1f} % {text}")

            report = recording.record(scene, imu, target, bpy.path.abspath(self.directory), timing, self.seed, noise,
                                      self.frames or None, self.samples, self.supersample,
                                      target_name=bpy.path.basename(self.target), progress=progress,
                                      formation=formation, room=self.room)
        except CalibrationError as err:
            self.report({"ERROR"}, f"no recording: {err}")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{self.directory}: cannot write: {err.strerror or err}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        self.report({"INFO"}, f"Recording {report['folder']}: {report['summary']}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_record,)

register, unregister = bpy.utils.register_classes_factory(classes)
