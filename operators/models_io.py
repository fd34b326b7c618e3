"""The models a generation can start from: those of the last identification run and loaded files.

Models live for the Blender session, per results owner tag (scene/group); Save writes one as a
model file (:mod:`core.model_file`) and Load reads one onto an armature of the motion group,
refusing an armature whose channels do not match.
"""

from dataclasses import replace

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..adapters import bridge
from ..adapters.action_io import read_motion
from ..core import experiment, model_file
from ..core import generate as core_generate
from ..props.generate_properties import ModelChoice

_models: dict = {}  # owner tag -> {(clip, kind, evaluation): (SourceModel, own input or None)}


def owner(context) -> str:
    """The tag of the scene's results: the last run's, else the current scene and group name."""
    settings = context.scene.motion_lds
    return settings.results_owner or bridge.owner_tag(context.scene, settings.group_name)


def remember(owner_tag: str, result: experiment.ExperimentResult) -> None:
    """Keep every model of an identification run (with the input it was driven by) for generation."""
    _models[owner_tag] = {(clip, kind, evaluation): (core_generate.source_model(result, clip, kind, evaluation),
                                                     result.get(clip, kind, evaluation).input)
                          for evaluation in result.settings.evaluate for clip in result.clips
                          for kind in result.settings.inputs}


def find(owner_tag: str, clip: str, kind: str, evaluation: str):
    """(SourceModel, own input or None) of one clip, kind and evaluation; ValueError saying what there is."""
    models = _models.get(owner_tag, {})
    if (clip, kind, evaluation) not in models:
        offered = ", ".join(f"{c} {k} ({e})" for c, k, e in models) or "none"
        raise ValueError(f"No {evaluation} model of clip '{clip}' with the {kind} input; run Identify & "
                         f"Reconstruct or load a model file (models: {offered})")
    return models[(clip, kind, evaluation)]


def load_onto(owner_tag: str, path, obj):
    """Read a model file and keep it as the model of armature ``obj``'s clip; returns the SourceModel.

    ValueError for a corrupt or foreign file, or an armature whose channels do not match (naming
    the first missing one).
    """
    source = model_file.load(path)
    location_bones = sorted({c.bone for c in source.channels if c.property == "location"})
    bones = {bone.name for bone in obj.data.bones} if obj.type == 'ARMATURE' else set()
    missing = [c for c in source.channels if c.bone not in bones]
    if missing:
        raise ValueError(f"Armature '{obj.name}' does not match the model: it has no channel {missing[0]}")
    clip = read_motion(obj, name=obj.name, location_bones=location_bones)
    try:
        source.check_clip(clip)
    except ValueError as error:
        raise ValueError(f"Armature '{obj.name}' does not match the model: {error}") from None
    source = replace(source, clip=obj.name)
    _models.setdefault(owner_tag, {})[(source.clip, source.kind, source.evaluation)] = (source, None)
    return source


class MOTION_LDS_OT_save_model(ModelChoice, bpy.types.Operator, ExportHelper):
    """Save one clip's model (an input kind and evaluation) as a JSON model file"""

    bl_idname = "motion_lds.save_model"
    bl_label = "Save Model"

    filename_ext = model_file.SUFFIX
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    def execute(self, context):
        try:
            source, _ = find(owner(context), self.clip, self.kind, self.evaluation)
            path = model_file.save(source, self.filepath)
        except (ValueError, OSError) as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        self.report({'INFO'}, f"Saved the {self.kind} model of '{self.clip}' to {path.name}")
        return {'FINISHED'}


class MOTION_LDS_OT_load_model(bpy.types.Operator, ImportHelper):
    """Load a JSON model file as the model of the active armature of the motion group"""

    bl_idname = "motion_lds.load_model"
    bl_label = "Load Model"

    filename_ext = model_file.SUFFIX
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        members = {m.object for m in context.scene.motion_lds.members if m.object is not None}
        if obj is None or obj not in members:
            cls.poll_message_set("Make an armature of the motion group active first")
            return False
        return True

    def execute(self, context):
        try:
            source = load_onto(owner(context), self.filepath, context.active_object)
        except (ValueError, OSError) as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        self.report({'INFO'}, f"Loaded a {source.kind} model ({source.evaluation}) for '{source.clip}'")
        return {'FINISHED'}


classes = (MOTION_LDS_OT_save_model, MOTION_LDS_OT_load_model)
register, unregister = bpy.utils.register_classes_factory(classes)
