"""Blender operators of Motion LDS (thin: gather data -> call core -> write results)."""

from . import group, identify, import_acclaim, sheet

modules = (group, identify, import_acclaim, sheet)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
