"""Camera-IMU Calibration: author, review and convert Spectacular AI calibration.json files."""

from . import cli, handlers, operators, panels, properties

_modules = (properties, operators, panels, handlers, cli)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
