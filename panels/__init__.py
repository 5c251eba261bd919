"""Panels: they only draw."""

from . import calibration, identities, output

modules = (calibration, identities, output)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
