"""Camera-IMU Calibration: author, review and convert Spectacular AI calibration.json files."""

from .blender import cli, handlers, preferences, properties
from . import operators, panels

_modules = (preferences, properties, operators, panels, handlers, cli)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
