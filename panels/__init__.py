"""Panels: they only draw."""

from . import calibration, identities, output, report

modules = (calibration, identities, output, report)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
