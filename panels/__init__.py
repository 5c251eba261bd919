"""Panels: they only draw."""

from . import calibration, identities

modules = (calibration, identities)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
