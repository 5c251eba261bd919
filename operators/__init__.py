"""Operators: parse arguments, call the core and the scene binding, report."""

from . import identities, io_json, occlusion, output, preview, rig

modules = (io_json, rig, preview, identities, output, occlusion)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
