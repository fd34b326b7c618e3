"""The extension's preferences (Edit > Preferences > Add-ons > Motion LDS), read by operators and UI alike.

A module of its own at the package root so that neither ``ui`` nor ``operators`` imports
the other for them.
"""

import bpy
from bpy.props import IntProperty

from .core.options import BY_NAME, DEFAULT_MAX_AUTO_ORDER


class MotionLDSPreferences(bpy.types.AddonPreferences):
    """Extension preferences; ``bl_idname`` is the extension's package ("bl_ext.<repo>.motion_lds")."""

    bl_idname = __package__

    max_auto_order: IntProperty(name=BY_NAME["max_order"].label, default=DEFAULT_MAX_AUTO_ORDER,
                                min=BY_NAME["max_order"].minimum, max=BY_NAME["max_order"].maximum,
                                description="Upper bound of the automatic model order of each body-part block")

    def draw(self, context):
        self.layout.prop(self, "max_auto_order")


def preferences(context):
    """This extension's preferences (a MotionLDSPreferences), or None when the package was
    registered without the add-on system (a script loading a checkout)."""
    addon = context.preferences.addons.get(MotionLDSPreferences.bl_idname)
    return addon.preferences if addon is not None else None


register, unregister = bpy.utils.register_classes_factory((MotionLDSPreferences,))
