"""Operators: parse arguments, call the core and the scene binding, report."""

from . import field_of_view, identities, io_json, occlusion, output, preview, report, review, rig

modules = (io_json, rig, preview, identities, output, field_of_view, occlusion, review, report)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
