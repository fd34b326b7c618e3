"""The options of Generate: one set of properties for the operator and for the panel's scene choices."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from ..core.signals import GROUP_KINDS
from .properties import INPUT_ITEMS

EVALUATION_ITEMS = (("reconstruction", "Reconstruction", "The clip's own model (fitted to it: in-sample)"),
                    ("generation", "Generation", "The model from the other clips (held out)"))
MODE_ITEMS = (
    ("transfer", "Transfer", "(a) Another clip's input: this model's style on that clip's timing"),
    ("reference", "Reference", "(b) The group's median/average/DBA reference stretched to a length"),
    ("sine", "Sine", "(c) A sine of a chosen period, cycles and amplitude (one-channel models)"),
    ("pose_distance", "Pose Distance", "(c) Cycles of the clip's pose distance at a chosen period"),
    ("scale", "Scale", "(d) The own input scaled about its mean (exaggerate or soften)"),
    ("time", "Time", "(d) The own input resampled in time (2: twice as slow)"),
    ("extend", "Extend", "(e) A periodic own input continued by whole cycles"),
)
REFERENCE_ITEMS = tuple(item for item in INPUT_ITEMS if item[0] in GROUP_KINDS)
MODEL_OPTIONS = ("clip", "kind", "evaluation")
GUARD_OPTIONS = ("keep_feet_planted", "allow_outside_envelope")  # every mode's
MODE_OPTIONS = {"transfer": ("transfer_clip",), "reference": ("reference", "frames"),
                "sine": ("period", "cycles", "amplitude"), "pose_distance": ("period", "cycles", "amplitude"),
                "scale": ("factor",), "time": ("factor",), "extend": ("extend_cycles",)}


class ModelChoice:
    """Which model: a clip, its input kind and evaluation (mixin of operators and property groups)."""

    clip: StringProperty(name="Clip", description="Clip (armature name) whose model is used")
    kind: EnumProperty(name="Input", items=INPUT_ITEMS, default="pose_distance",
                       description="Input kind of the model")
    evaluation: EnumProperty(name="Evaluation", items=EVALUATION_ITEMS,
                             description="The clip's own model, or the one from the other clips")


class GenerateOptions(ModelChoice):
    """A model, the input mode (a)-(e) and its parameters."""

    mode: EnumProperty(name="Mode", items=MODE_ITEMS, default="extend", description="What drives the model")
    transfer_clip: StringProperty(name="Input Of", description="Transfer: the clip whose input (timing) is used")
    reference: EnumProperty(name="Reference", items=REFERENCE_ITEMS, default="average",
                            description="Reference: the group reference used")
    frames: IntProperty(name="Frames", default=200, min=2, max=100000,
                        description="Reference: length of the stretched reference [frames]")
    period: FloatProperty(name="Period", default=0.0, min=0.0,
                          description="Sine/pose distance: period [frames]; 0 for the clip's own measured cycle")
    cycles: FloatProperty(name="Cycles", default=5.0, min=0.01, description="Sine/pose distance: number of cycles")
    amplitude: FloatProperty(name="Amplitude", default=1.0,
                             description="Sine/pose distance: amplitude (1: as the model was identified)")
    factor: FloatProperty(name="Factor", default=2.0, min=0.01, max=100.0,
                          description="Scale: amplitude factor; Time: length factor (2: twice as slow)")
    keep_feet_planted: BoolProperty(
        name="Keep Feet Planted", default=True,
        description="Hold each ankle still where the generated clip touches the ground, the legs bent to reach it")
    allow_outside_envelope: BoolProperty(
        name="Allow Outside Envelope", default=False,
        description="Keep a generated clip that leaves the source clip's envelope (joint rotation ranges, root "
                    "height and speed, per-frame change), with a warning, instead of refusing it")
    extend_cycles: IntProperty(name="Extra Cycles", default=3, min=1, max=1000,
                               description="Extend: whole cycles added past the clip's end")


class MotionLDSGenerateSettings(GenerateOptions, bpy.types.PropertyGroup):
    """The panel's Generate choices (scene.motion_lds_generate), passed to the operators it draws."""


classes = (MotionLDSGenerateSettings,)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.motion_lds_generate = PointerProperty(type=MotionLDSGenerateSettings)


def unregister():
    del bpy.types.Scene.motion_lds_generate
    _unregister_classes()
