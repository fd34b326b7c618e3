"""Motion LDS: identify linear dynamical systems from groups of motion clips (Blender extension)."""

from . import operators, preferences, props, ui

# Preferences and properties before the operators and panels that use them; unregistered in reverse.
modules = (preferences, props.properties, props.generate_properties, operators, ui.panel, ui.generate_panel)


def register():
    for module in modules:
        module.register()


def unregister():
    for module in reversed(modules):
        module.unregister()
