"""Blender operators of Motion LDS (thin: gather data -> call core -> write results)."""

from . import generate, group, identify, import_acclaim, models_io, render_sheet

modules = (group, identify, import_acclaim, render_sheet, models_io, generate)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
