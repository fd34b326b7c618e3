"""Motion LDS: identify linear dynamical systems from groups of motion clips (Blender extension)."""

from . import operators, ui

# Properties before the operators and panels that use them; unregistered in reverse.
modules = (ui.properties, ui.generate_properties, operators, ui.panel, ui.generate_panel)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
