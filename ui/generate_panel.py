"""The Generate section of the Motion LDS sidebar: a model, an input mode and its parameters; Save/Load."""

import bpy

from ..props.generate_properties import GUARD_OPTIONS, MODE_OPTIONS, MODEL_OPTIONS
from .panel import MOTION_LDS_PT_group, MotionLDSPanel


class MOTION_LDS_PT_generate(MotionLDSPanel, bpy.types.Panel):
    bl_idname = "MOTION_LDS_PT_generate"
    bl_label = "Generate"
    bl_parent_id = MOTION_LDS_PT_group.bl_idname
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        choices = context.scene.motion_lds_generate
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop_search(choices, "clip", context.scene, "objects")
        layout.prop(choices, "kind")
        layout.prop(choices, "evaluation")
        layout.prop(choices, "mode")
        for name in MODE_OPTIONS[choices.mode]:
            if name == "transfer_clip":
                layout.prop_search(choices, name, context.scene, "objects")
            else:
                layout.prop(choices, name)
        for name in GUARD_OPTIONS:
            layout.prop(choices, name)
        _copy_into(layout.operator("motion_lds.generate", icon='PLAY'), choices,
                   MODEL_OPTIONS + ("mode",) + MODE_OPTIONS[choices.mode] + GUARD_OPTIONS)
        row = layout.row(align=True)
        _copy_into(row.operator("motion_lds.save_model", icon='EXPORT'), choices, MODEL_OPTIONS)
        row.operator("motion_lds.load_model", icon='IMPORT')


def _copy_into(operator, choices, names) -> None:
    for name in names:
        setattr(operator, name, getattr(choices, name))


classes = (MOTION_LDS_PT_generate,)
register, unregister = bpy.utils.register_classes_factory(classes)
