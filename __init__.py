"""Camera-IMU Calibration: author, review and convert Spectacular AI calibration.json files."""

from . import cli, handlers, operators, panels, preferences, properties

_modules = (preferences, properties, operators, panels, handlers, cli)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
