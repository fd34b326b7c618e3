"""Render Comparison Sheet: one clip's original and reconstructions side by side (the renderer is adapters.sheet)."""

from pathlib import Path

import bpy

from ..adapters.sheet import comparison_rows, render_sheet, result_frames, sheet_title
from .reporting import report_failure


def _sheet_clip(context, settings) -> str:
    """The clip of the active result object, else the medoid, else the first clip."""
    active = context.active_object
    for row in settings.results:
        if active is not None and active in (row.object, row.original):
            return row.clip
    return settings.medoid or settings.results[0].clip


class MOTION_LDS_OT_render_sheet(bpy.types.Operator):
    """Render one clip's original and reconstructions side by side every few frames (the paper's
    Figs. 3-4) into a PNG: the active result's clip, else the medoid"""

    bl_idname = "motion_lds.render_sheet"
    bl_label = "Render Comparison Sheet"
    bl_options = {'REGISTER'}

    @classmethod
    def poll(cls, context):
        settings = context.scene.motion_lds
        if not any(row.object is not None for row in settings.results):
            cls.poll_message_set("Run Identify & Reconstruct first")
            return False
        if not settings.sheet_path:
            cls.poll_message_set("Choose the sheet's output file")
            return False
        return True

    def execute(self, context):
        settings = context.scene.motion_lds
        if settings.sheet_path.startswith("//") and not bpy.data.filepath:
            self.report({'ERROR'}, "Save the .blend file first, or give the sheet an absolute path")
            return {'CANCELLED'}
        path = Path(bpy.path.abspath(settings.sheet_path))
        clip = _sheet_clip(context, settings)
        try:
            render_sheet(context, comparison_rows(settings, clip), every=settings.sheet_every, filepath=path,
                         group_name=settings.results_owner, frames=result_frames(settings, clip),
                         title=sheet_title(settings, clip))
        except Exception as error:  # noqa: BLE001  (reported; see reporting.report_failure)
            return report_failure(self.report, error)
        self.report({'INFO'}, f"Wrote the comparison sheet of '{clip}' to {path}")
        return {'FINISHED'}


register, unregister = bpy.utils.register_classes_factory((MOTION_LDS_OT_render_sheet,))
