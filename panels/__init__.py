"""Panels: they only draw."""

from . import calibration, identities, output, report, review

modules = (calibration, identities, output, review, report)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
