"""The models a generation can start from: those of the last identification run and loaded files.

Every model lives in the .blend file as one text datablock holding its model file
(:mod:`core.model_file`, plain JSON), tagged with the results' owner tag (scene/group) and
which clip, input kind and evaluation it is, so a saved and reopened file still generates,
saves models and shows its results. Save writes one as a model file and Load reads one onto
an armature of the motion group, refusing an armature whose channels do not match.

The input each model of a run was driven by is kept for the session only, keyed by the run's
own id stored on its texts: a reopened file rebuilds it from the clips
(:func:`core.generate.clip_input`), as for a loaded model file, and a text of another run or
file never takes an input that is not its own.
"""

import uuid
from dataclasses import replace

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..adapters import bridge
from ..adapters.action_io import OWNER_PROPERTY as OWNER_KEY
from ..adapters.action_io import read_motion
from ..core import experiment, model_file
from ..core import generate as core_generate
from ..props.generate_properties import ModelChoice

MODEL_KEY = "motion_lds_model"  # on a model's text datablock: {"clip", "kind", "evaluation", "run"}
_inputs: dict = {}  # (run id, clip, kind, evaluation) -> the input the model was driven by, this session
_parsed: dict = {}  # (run id, clip, kind, evaluation) -> SourceModel read from its text, this session


def owner(context) -> str:
    """The tag of the scene's results: the last run's, else the current scene and group name."""
    settings = context.scene.motion_lds
    return settings.results_owner or bridge.owner_tag(context.scene, settings.group_name)


def remember(owner_tag: str, result: experiment.ExperimentResult) -> None:
    """Store every model of an identification run in the file (one text each), replacing ``owner_tag``'s
    earlier ones, and keep the inputs they were driven by for generation in this session."""
    sources = [core_generate.source_model(result, clip, kind, evaluation) for evaluation in result.settings.evaluate
               for clip in result.clips for kind in result.settings.inputs]
    texts = [model_file.to_text(source) for source in sources]  # all serialised before anything is replaced
    forget(owner_tag)
    run = uuid.uuid4().hex
    for source, text in zip(sources, texts):
        _store(owner_tag, source, text, run)
        _inputs[(run, source.clip, source.kind, source.evaluation)] = result.get(source.clip, source.kind,
                                                                                  source.evaluation).input


def forget(owner_tag: str) -> int:
    """Remove every model text of ``owner_tag``; returns how many went."""
    texts = [text for text in bpy.data.texts if MODEL_KEY in text and text.get(OWNER_KEY) == owner_tag]
    for text in texts:
        bpy.data.texts.remove(text)
    return len(texts)


def stored(owner_tag: str) -> dict:
    """{(clip, kind, evaluation): text datablock} of the models stored under ``owner_tag``."""
    found = {}
    for text in bpy.data.texts:
        entry = text.get(MODEL_KEY)
        if entry is not None and text.get(OWNER_KEY) == owner_tag:
            found[(entry["clip"], entry["kind"], entry["evaluation"])] = text
    return found


def _store(owner_tag: str, source, text_body: str, run: str):
    """One model's text datablock (replacing one of the same clip, kind and evaluation)."""
    previous = stored(owner_tag).get((source.clip, source.kind, source.evaluation))
    if previous is not None:
        bpy.data.texts.remove(previous)
    text = bpy.data.texts.new(model_file.file_name(source))
    text.from_string(text_body)
    text[OWNER_KEY] = owner_tag
    text[MODEL_KEY] = {"clip": source.clip, "kind": source.kind, "evaluation": source.evaluation, "run": run}
    return text


def find(owner_tag: str, clip: str, kind: str, evaluation: str):
    """(SourceModel, own input or None) of one clip, kind and evaluation; ValueError saying what there is."""
    models = stored(owner_tag)
    text = models.get((clip, kind, evaluation))
    if text is None:
        offered = ", ".join(f"{c} {k} ({e})" for c, k, e in models) or "none"
        raise ValueError(f"No {evaluation} model of clip '{clip}' with the {kind} input; run Identify & "
                         f"Reconstruct or load a model file (models: {offered})")
    key = (text[MODEL_KEY]["run"], clip, kind, evaluation)
    if key not in _parsed:
        _parsed[key] = model_file.from_text(text.as_string(), text.name)
    return _parsed[key], _inputs.get(key)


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
    _store(owner_tag, source, model_file.to_text(source), uuid.uuid4().hex)
    return source


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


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
        kind = source.kind.replace("_", " ")
        self.report({'INFO'}, f"Loaded {_article(kind)} {kind} model ({source.evaluation}) for '{source.clip}'")
        return {'FINISHED'}


classes = (MOTION_LDS_OT_save_model, MOTION_LDS_OT_load_model)
register, unregister = bpy.utils.register_classes_factory(classes)
