"""The Motion LDS tab of the 3D viewport sidebar: group, body parts, options (frame range, advanced), results."""

import bpy

from ..core.options import BY_NAME, PRESETS
from ..props.properties import VALUE, mode_property


class MOTION_LDS_UL_members(bpy.types.UIList):
    """One row per clip: armature, its action, frame range and channel count.

    The frame range and channel count are those stored when the clip was added (or
    refreshed): drawing reads no F-Curves. When the armature's action changed since, the
    row asks for a refresh instead of showing stale numbers.
    """

    bl_idname = "MOTION_LDS_UL_members"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        obj = item.object
        if obj is None:
            layout.label(text="(missing object)", icon='ERROR')
            return
        row = layout.row(align=True)
        row.label(text=obj.name, icon='ARMATURE_DATA')
        action = obj.animation_data.action if obj.animation_data else None
        if action is None:
            row.label(text="no action", icon='ERROR')
            return
        row.label(text=action.name, icon='ACTION')
        if action.name != item.action_name:
            row.label(text="changed: Refresh", icon='FILE_REFRESH')
            return
        row.label(text=f"{item.frame_start}-{item.frame_end}  {item.n_channels} ch")


class MOTION_LDS_UL_blocks(bpy.types.UIList):
    """Bone collections offered as body-part blocks, each with a Use checkbox."""

    bl_idname = "MOTION_LDS_UL_blocks"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.prop(item, "use", text="")
        row.label(text=item.name, icon='GROUP_BONE')


class MotionLDSPanel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Motion LDS"


class MOTION_LDS_PT_group(MotionLDSPanel, bpy.types.Panel):
    bl_idname = "MOTION_LDS_PT_group"
    bl_label = "Motion Group"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.motion_lds
        layout.prop(settings, "group_name")
        row = layout.row()
        row.template_list(MOTION_LDS_UL_members.bl_idname, "", settings, "members", settings, "active_member",
                          rows=3)
        buttons = row.column(align=True)
        buttons.operator("motion_lds.group_add_selected", text="", icon='ADD')
        buttons.operator("motion_lds.group_remove", text="", icon='REMOVE')
        layout.operator("motion_lds.identify", icon='PLAY')


class MOTION_LDS_PT_body_parts(MotionLDSPanel, bpy.types.Panel):
    bl_idname = "MOTION_LDS_PT_body_parts"
    bl_label = "Body Parts"
    bl_parent_id = MOTION_LDS_PT_group.bl_idname

    def draw_header(self, context):
        self.layout.prop(context.scene.motion_lds, "use_blocks", text="")

    def draw(self, context):
        layout = self.layout
        settings = context.scene.motion_lds
        layout.active = settings.use_blocks
        row = layout.row(align=True)
        row.operator("motion_lds.assign_body_parts", icon='BONE_DATA')
        row.operator("motion_lds.refresh_blocks", text="", icon='FILE_REFRESH')
        layout.template_list(MOTION_LDS_UL_blocks.bl_idname, "", settings, "blocks", settings, "active_block",
                             rows=3)


def _option(layout, settings, name: str) -> None:
    """One option of core.options: its property (a number option: its mode and, active when chosen, its
    number), or when the preset sets it the preset's value, shown as the preset's and not editable."""
    option = BY_NAME[name]
    preset = PRESETS[settings.preset]
    if name in preset:
        row = layout.row()
        row.enabled = False
        row.label(text=f"{option.label}: {_value_text(option, preset[name])} ({settings.preset} preset)")
        return
    mode = mode_property(option)
    if mode is None:
        layout.prop(settings, name)
        return
    row = layout.row(heading=option.label, align=True)
    row.prop(settings, mode, text="")
    number = row.row(align=True)
    number.active = getattr(settings, mode) == VALUE
    number.prop(settings, name, text="")


def _value_text(option, value) -> str:
    """A value as the panel names it: a choice's label, else the value itself."""
    labels = {choice.setting: choice.label for choice in option.choices}
    if isinstance(value, bool):
        return "On" if value else "Off"
    return labels.get(value, str(value)) if value is None or isinstance(value, str) else str(value)


def _input_toggles(layout, settings, research: bool) -> None:
    grid = layout.grid_flow(columns=2, align=True)
    for choice in BY_NAME["inputs"].choices:
        if choice.research == research:
            grid.prop_enum(settings, "inputs", choice.name)


def _auto_or_value(layout, settings, heading: str, auto: str, value: str) -> None:
    """One row: an "Auto" checkbox, and the value it overrides (greyed out while Auto is on)."""
    row = layout.row(heading=heading)
    row.prop(settings, auto, text="Auto")
    sub = row.row()
    sub.active = not getattr(settings, auto)
    sub.prop(settings, value, text="")


def _switch_and_value(layout, settings, heading: str, switch: str, value: str) -> None:
    """One row: a checkbox, and the value it uses (greyed out while it is off)."""
    row = layout.row(heading=heading)
    row.prop(settings, switch, text="")
    sub = row.row()
    sub.active = getattr(settings, switch)
    sub.prop(settings, value, text="")


class MOTION_LDS_PT_options(MotionLDSPanel, bpy.types.Panel):
    bl_idname = "MOTION_LDS_PT_options"
    bl_label = "Identification"
    bl_parent_id = MOTION_LDS_PT_group.bl_idname
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        settings = context.scene.motion_lds
        layout.label(text="Inputs")
        _input_toggles(layout, settings, research=False)
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(settings, "preset")
        for name in ("method", "order", "feedthrough", "stable", "normalize", "exclude_root",
                     "references_exclude_clip"):
            _option(layout, settings, name)
        layout.label(text="Evaluate")
        row = layout.row(align=True)
        for identifier in BY_NAME["evaluate"].names:
            row.prop_enum(settings, "evaluate", identifier)
        for name in ("model", "representation", "prior"):
            _option(layout, settings, name)
        if "generation" in settings.evaluate:
            _option(layout, settings, "warm_frames")
            _option(layout, settings, "performer_offset")
        _option(layout, settings, "alignment")
        _auto_or_value(layout, settings, "Spacing", "auto_spacing", "spacing")
        _switch_and_value(layout, settings, "Reduce Keys", "reduce_keys", "key_tolerance")


class MOTION_LDS_PT_frame_range(MotionLDSPanel, bpy.types.Panel):
    bl_idname = "MOTION_LDS_PT_frame_range"
    bl_label = "Frame Range"
    bl_parent_id = MOTION_LDS_PT_options.bl_idname
    bl_options = {'DEFAULT_CLOSED'}

    def draw_header(self, context):
        self.layout.prop(context.scene.motion_lds, "use_frame_range", text="")

    def draw(self, context):
        layout = self.layout
        settings = context.scene.motion_lds
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.active = settings.use_frame_range
        column = layout.column(align=True)
        column.prop(settings, "frame_start", text="Frame Start")
        column.prop(settings, "frame_end", text="End")
        if settings.use_frame_range:
            for member in _members_not_covering(settings):
                layout.label(text=f"Not within '{member.object.name}' ({member.frame_start}-{member.frame_end})",
                             icon='ERROR')


def _members_not_covering(settings) -> list:
    """Members whose stored frame range does not contain the chosen one (Identify would refuse them)."""
    return [member for member in settings.members if member.object is not None and member.action_name
            and not member.frame_start <= settings.frame_start <= settings.frame_end <= member.frame_end]


class MOTION_LDS_PT_advanced(MotionLDSPanel, bpy.types.Panel):
    bl_idname = "MOTION_LDS_PT_advanced"
    bl_label = "Advanced"
    bl_parent_id = MOTION_LDS_PT_options.bl_idname
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        settings = context.scene.motion_lds
        layout.use_property_split = True
        layout.use_property_decorate = False
        for name in ("band", "horizon", "scaling", "unwrap", "reference_pose"):
            _option(layout, settings, name)


class MOTION_LDS_PT_research(MotionLDSPanel, bpy.types.Panel):
    """Research inputs and options: measured and tested, but not needed for ordinary use."""

    bl_idname = "MOTION_LDS_PT_research"
    bl_label = "Research"
    bl_parent_id = MOTION_LDS_PT_options.bl_idname
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        settings = context.scene.motion_lds
        layout.label(text="Inputs")
        _input_toggles(layout, settings, research=True)
        layout.use_property_split = True
        layout.use_property_decorate = False
        for option in BY_NAME.values():
            if option.research and option.name in settings.bl_rna.properties:
                _option(layout, settings, option.name)


class MOTION_LDS_PT_results(MotionLDSPanel, bpy.types.Panel):
    bl_idname = "MOTION_LDS_PT_results"
    bl_label = "Results"
    bl_parent_id = MOTION_LDS_PT_group.bl_idname

    def draw(self, context):
        layout = self.layout
        settings = context.scene.motion_lds
        if not settings.results:
            layout.label(text="No results yet", icon='INFO')
            return
        if settings.medoid:
            layout.label(text=f"Medoid: {settings.medoid}")
        if settings.results_scope:
            layout.label(text=f"Run on {settings.results_scope}")
        for evaluation in dict.fromkeys(row.evaluation for row in settings.results):
            _result_grid(layout, context, settings, evaluation)
        if settings.baselines:
            box = layout.box()
            box.label(text="No-model baselines (held out), mean RMSE [deg]:")
            box.label(text=settings.baselines)
            box.label(text="A generation that does not beat them adds nothing")
        sheet = layout.column(align=True)
        sheet.prop(settings, "sheet_path", text="")
        sheet.prop(settings, "sheet_every")
        sheet.operator("motion_lds.render_sheet", icon='RENDER_STILL')
        layout.operator("motion_lds.clear_results", icon='TRASH')


def _result_grid(layout, context, settings, evaluation):
    """One evaluation's clip x input table; each cell selects its result object."""
    rows = [(index, row) for index, row in enumerate(settings.results) if row.evaluation == evaluation]
    kinds = list(dict.fromkeys(row.kind for _, row in rows))
    clips = list(dict.fromkeys(row.clip for _, row in rows))
    cell = {(row.clip, row.kind): index for index, row in rows}
    title = "Reconstruction (in-sample)" if evaluation == "reconstruction" else "Generation (held-out performer)"
    layout.label(text=f"{title}: mean RMSE [deg] Euler / geodesic, model order n "
                      "(no model: prior and offset alone); click to select")
    grid = layout.grid_flow(row_major=True, columns=len(kinds) + 1, even_columns=False, align=True)
    grid.label(text="Clip")
    for kind in kinds:
        grid.label(text=kind.replace("_", " "))
    for clip in clips:
        grid.label(text=clip)
        for kind in kinds:
            index = cell.get((clip, kind))
            if index is None:
                grid.label(text="-")
                continue
            row = settings.results[index]
            model = f"n{row.order}" if row.modelled else "no model"
            text = f"{row.rotation_rmse_deg:.2f} / {row.geodesic_rmse_deg:.2f} {model}" + ("" if row.stable else " !")
            grid.operator("motion_lds.select_result", text=text,
                          depress=row.object is not None and row.object == context.active_object).index = index


classes = (MOTION_LDS_UL_members, MOTION_LDS_UL_blocks, MOTION_LDS_PT_group, MOTION_LDS_PT_body_parts,
           MOTION_LDS_PT_options, MOTION_LDS_PT_frame_range, MOTION_LDS_PT_advanced, MOTION_LDS_PT_research,
           MOTION_LDS_PT_results)
register, unregister = bpy.utils.register_classes_factory(classes)
