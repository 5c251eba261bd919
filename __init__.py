"""Camera-IMU Calibration: author, review and convert Spectacular AI calibration.json files."""

from . import cli, operators, panels, properties

_modules = (properties, operators, panels, cli)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
