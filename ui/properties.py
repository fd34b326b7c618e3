"""Scene settings of Motion LDS: the motion group, identification options and the results table."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

INPUT_ITEMS = (
    ("median", "Median", "The group's DTW medoid, time-warped onto each clip"),
    ("average", "Average", "Members warped onto the medoid's timeline and averaged, then warped onto each clip"),
    ("dba", "DBA", "DTW barycenter averaging started from the medoid"),
    ("pose_distance", "Pose Distance", "One channel: distance of the root-relative pose from the first frame"),
    ("sine", "Sine", "One channel: a sine with period fitted to the clip (baseline)"),
    ("zero", "Zero", "No input: the Motion Texture baseline (B = D = 0)"),
)
PAPER_INPUTS = {"median", "average", "pose_distance", "sine"}


def _is_armature(_settings, obj):
    return obj.type == 'ARMATURE'


class MotionLDSMember(bpy.types.PropertyGroup):
    """One clip of the motion group: an armature object with an action."""

    object: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature,
                            description="Armature whose action is a clip of the group")


class MotionLDSBlock(bpy.types.PropertyGroup):
    """A bone collection offered as a body-part block (name is the collection's name)."""

    use: BoolProperty(name="Use", default=True, description="Identify this body part as its own block")


class MotionLDSResult(bpy.types.PropertyGroup):
    """One cell of the results table: a clip reconstructed with one input kind."""

    clip: StringProperty(name="Clip")
    kind: StringProperty(name="Input")
    evaluation: StringProperty(name="Evaluation", description="reconstruction (in-sample) or generation (held out)")
    rotation_rmse_deg: FloatProperty(name="Rotation RMSE", unit='NONE', precision=3,
                                     description="Mean over frames of the per-frame rotation RMSE [deg]")
    geodesic_rmse_deg: FloatProperty(name="Geodesic RMSE", unit='NONE', precision=3,
                                     description="Mean over frames of the RMS over bones of the angle between "
                                                 "original and reconstructed rotations [deg]; the same for "
                                                 "every Euler branch")
    order: IntProperty(name="Order", description="Total number of states of the recombined model")
    stable: BoolProperty(name="Stable")
    object: PointerProperty(name="Result", type=bpy.types.Object)


class MotionLDSSettings(bpy.types.PropertyGroup):
    """Everything the panel edits, stored on the scene (scene.motion_lds)."""

    group_name: StringProperty(name="Group", default="Motion Group",
                               description="Name of the motion group; results are collected under it")
    members: CollectionProperty(type=MotionLDSMember)
    active_member: IntProperty(name="Active Clip", default=0)
    blocks: CollectionProperty(type=MotionLDSBlock)
    active_block: IntProperty(name="Active Body Part", default=0)
    use_blocks: BoolProperty(name="Body-Part Blocks", default=True,
                             description="One model per chosen bone collection (off: one model for the whole body)")
    inputs: EnumProperty(name="Inputs", items=INPUT_ITEMS, options={'ENUM_FLAG'}, default=PAPER_INPUTS,
                         description="Input kinds to identify and reconstruct with")
    order_auto: BoolProperty(name="Automatic Order", default=True,
                             description="Choose each block's model order by held-out generation error "
                                         "(leave one clip out, or a held-out tail of a single clip)")
    order: IntProperty(name="Order", default=8, min=1, max=64, description="Model order of every block")
    method: EnumProperty(name="Method", default="moesp", items=(
        ("moesp", "MOESP", "Multivariable output-error state-space (Verhaegen)"),
        ("n4sid", "N4SID", "Numerical subspace state-space identification (Van Overschee & De Moor)"),
        ("cva", "CVA", "Canonical variate analysis (Larimore)")))
    feedthrough: BoolProperty(name="Feedthrough (D)", default=True,
                              description="Estimate a direct input-to-output term D")
    stable: BoolProperty(name="Enforce Stability", default=True,
                         description="Keep every eigenvalue of A inside the unit circle")
    normalize: EnumProperty(name="Normalisation", default="none", items=(
        ("none", "None", "Inputs in the clips' own units (the paper)"),
        ("max", "Max", "Each input channel scaled to max |1|"),
        ("standard", "Standard", "Each input channel to zero mean and unit variance")))
    exclude_root: BoolProperty(name="Exclude Root", default=False,
                               description="Leave the root bone's channels out of multi-channel inputs")
    references_exclude_clip: BoolProperty(
        name="References Without Clip", default=False,
        description="Reconstruction only: build each clip's median/average/DBA input from the other clips "
                    "(needs 3 clips; the paper includes the clip itself). The model is still fitted to the clip; "
                    "for held-out results choose the Generation evaluation")
    preset: EnumProperty(name="Preset", default="default", items=(
        ("default", "Motion LDS", "The options below"),
        ("paper", "Paper (MATLAB n4sid)", "The paper's protocol: D = 0, order from the Hankel singular values in "
                                          "1..10, raw Euler channels, unnormalised inputs, root included, one model "
                                          "per clip (overrides those options)")))
    evaluate: EnumProperty(name="Evaluate", options={'ENUM_FLAG'}, default={"reconstruction"}, items=(
        ("reconstruction", "Reconstruction", "The paper's protocol: each clip's model fitted to that clip and "
                                             "simulated with its input (in-sample)"),
        ("generation", "Generation", "Leave one performer out: models and references from the other clips, the "
                                     "held-out clip generated from its own input (needs 3 clips)")))
    warm_frames: IntProperty(name="Warm Frames", default=10, min=1, max=1000,
                             description="Generation: frames of the held-out clip its initial state is estimated "
                                         "from (not scored)")
    model: EnumProperty(name="Model", default="auto", items=(
        ("auto", "Auto", "Per clip for reconstruction (the paper), group for generation (it generalises better)"),
        ("per-clip", "Per Clip", "One model per clip and body part (the paper); in generation, the model of the "
                                 "nearest other clip"),
        ("group", "Group", "One model per body part shared by the clips, an initial state per clip")))
    representation: EnumProperty(name="Rotations", default="euler", items=(
        ("euler", "Euler", "Identify Euler angles, as the paper does"),
        ("rotation_vector", "Rotation Vectors",
         "Identify per-bone rotation vectors relative to the group's mean orientation: "
         "no Euler branches or gimbal lock")))
    auto_spacing: BoolProperty(name="Automatic Spacing", default=True,
                               description="Space the result rows and columns by the armatures' size")
    spacing: FloatProperty(name="Spacing", default=2.0, min=0.0, subtype='DISTANCE',
                           description="Distance between result columns (clips) and rows (inputs)")
    results: CollectionProperty(type=MotionLDSResult)
    results_owner: StringProperty(name="Results Tag", options={'HIDDEN'},
                                  description="Tag of the datablocks the last run created (scene/group)")
    medoid: StringProperty(name="Medoid", description="Clip chosen as the group's DTW medoid")
    baselines: StringProperty(name="Baselines",
                              description="Mean rotation RMSE [deg] of the no-model baselines of the last generation")


class MotionLDSPreferences(bpy.types.AddonPreferences):
    """Extension preferences (Edit > Preferences > Add-ons > Motion LDS)."""

    bl_idname = __name__.rsplit(".", 2)[0]  # the extension's package: "bl_ext.<repo>.motion_lds"

    max_auto_order: IntProperty(name="Maximum Automatic Order", default=24, min=1, max=64,
                                description="Upper bound of the automatic model order of each body-part block")

    def draw(self, context):
        self.layout.prop(self, "max_auto_order")


def preferences(context):
    """This extension's preferences (an AddonPreferences) keyed by the package name, or None
    when the package was registered without the add-on system (a script loading a checkout)."""
    addon = context.preferences.addons.get(MotionLDSPreferences.bl_idname)
    return addon.preferences if addon is not None else None


classes = (MotionLDSMember, MotionLDSBlock, MotionLDSResult, MotionLDSSettings, MotionLDSPreferences)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.motion_lds = PointerProperty(type=MotionLDSSettings)


def unregister():
    del bpy.types.Scene.motion_lds
    _unregister_classes()
