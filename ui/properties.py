"""Scene settings of Motion LDS: the motion group, identification options and the results table."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from ..core.choices import INPUT_KINDS, KEY_TOLERANCE_DEG, METHODS, NORMALIZATIONS, PAPER_INPUTS
from ..core.experiment import GENERATION_ALIGNMENT, GENERATION_PRIOR, Settings as CoreSettings
from ..core.limits import AUTO_BAND_FRAMES, auto_band
from ..core.sysid import MAX_HORIZON

# Labels and tooltips of the choices defined in core.choices, keyed by identifier.
_INPUT_TEXT = {
    "median": ("Median", "The group's DTW medoid, time-warped onto each clip"),
    "average": ("Average", "Members warped onto the medoid's timeline and averaged, then warped onto each clip"),
    "dba": ("DBA", "DTW barycenter averaging started from the medoid"),
    "pose_distance": ("Pose Distance", "One channel: distance of the root-relative pose from the first frame"),
    "sine": ("Sine", "One channel: a sine with period fitted to the clip (baseline)"),
    "zero": ("Zero", "No input: the Motion Texture baseline (B = D = 0)"),
}
_METHOD_TEXT = {
    "moesp": ("MOESP", "Multivariable output-error state-space (Verhaegen)"),
    "n4sid": ("N4SID", "Numerical subspace state-space identification (Van Overschee & De Moor)"),
    "cva": ("CVA", "Canonical variate analysis (Larimore)"),
}
_NORMALIZATION_TEXT = {
    "none": ("None", "Inputs in the clips' own units (the paper)"),
    "max": ("Max", "Each input channel scaled to max |1|"),
    "standard": ("Standard", "Each input channel to zero mean and unit variance"),
}
INPUT_ITEMS = tuple((kind, *_INPUT_TEXT[kind]) for kind in INPUT_KINDS)
METHOD_ITEMS = tuple((method, *_METHOD_TEXT[method]) for method in METHODS)
NORMALIZATION_ITEMS = tuple((name, *_NORMALIZATION_TEXT[name]) for name in NORMALIZATIONS)
BAND_ITEMS = (
    ("auto", "Auto", f"Unconstrained for clips up to {AUTO_BAND_FRAMES} frames; for longer groups a radius growing "
                     f"like the square root of the longest clip's length ({auto_band(2 * AUTO_BAND_FRAMES)} frames "
                     f"at {2 * AUTO_BAND_FRAMES}), so the cost stays below quadratic"),
    ("none", "None", "Full DTW: any frame may be matched with any other (cost grows with the product of the "
                     "clips' lengths)"),
    ("radius", "Radius", "A Sakoe-Chiba radius of Band Radius frames"),
)


def _frame_range_from_scene(settings, _context):
    """Switching the range on while it was never set starts from the scene's frame range
    (as Blender's own preview range does), so a range the user chose is kept."""
    if settings.use_frame_range and settings.frame_start == settings.frame_end == 0:
        scene = settings.id_data
        settings.frame_start, settings.frame_end = scene.frame_start, scene.frame_end


def _end_not_before_start(settings, _context):
    if settings.frame_end < settings.frame_start:
        settings.frame_end = settings.frame_start


def _start_not_after_end(settings, _context):
    if settings.frame_start > settings.frame_end:
        settings.frame_start = settings.frame_end


def _is_armature(_settings, obj):
    return obj.type == 'ARMATURE'


class MotionLDSMember(bpy.types.PropertyGroup):
    """One clip of the motion group: an armature object with an action."""

    object: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature,
                            description="Armature whose action is a clip of the group")
    # What the list row shows, stored when the member is added (drawing must not read actions)
    action_name: StringProperty(name="Action", description="Action of the armature when it was added")
    frame_start: IntProperty(name="First Frame")
    frame_end: IntProperty(name="Last Frame")
    n_channels: IntProperty(name="Channels", description="Channels the clip gives (0: it cannot be read)")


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
    modelled: BoolProperty(name="Modelled", default=True,
                           description="False when the order validation chose no model for every body part: "
                                       "the result is the prior and the performer offset alone")
    stable: BoolProperty(name="Stable")
    object: PointerProperty(name="Result", type=bpy.types.Object)
    original: PointerProperty(name="Original", type=bpy.types.Object,
                              description="The copy of the clip shown above its reconstructions")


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
    inputs: EnumProperty(name="Inputs", items=INPUT_ITEMS, options={'ENUM_FLAG'}, default=set(PAPER_INPUTS),
                         description="Input kinds to identify and reconstruct with")
    order_auto: BoolProperty(name="Automatic Order", default=True,
                             description="Choose each block's model order by held-out generation error "
                                         "(leave one clip out, or a held-out tail of a single clip), up to the "
                                         "Maximum Automatic Order preference")
    order: IntProperty(name="Order", default=8, min=1, max=64, description="Model order of every block")
    method: EnumProperty(name="Method", default=METHODS[0], items=METHOD_ITEMS)
    feedthrough: BoolProperty(name="Feedthrough (D)", default=True,
                              description="Estimate a direct input-to-output term D")
    stable: BoolProperty(name="Enforce Stability", default=True,
                         description="Keep every eigenvalue of A inside the unit circle")
    normalize: EnumProperty(name="Normalisation", default=NORMALIZATIONS[0], items=NORMALIZATION_ITEMS)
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
        ("auto", "Auto", "Per clip for reconstruction (the paper); in generation group when 3 or more clips "
                         "train it, else per clip (chosen by held-out error)"),
        ("per-clip", "Per Clip", "One model per clip and body part (the paper); in generation, the model of the "
                                 "nearest other clip"),
        ("group", "Group", "One model per body part shared by the clips, an initial state per clip")))
    prior: EnumProperty(name="Prior", default=CoreSettings.prior, items=(
        ("auto", "Auto", f"None in reconstruction (the paper); in generation the warped {GENERATION_PRIOR} of the "
                         "other clips, which generated every shared mocap group best"),
        ("none", "None", "The model describes the pose itself (the paper)"),
        ("median", "Median", "The model describes the deviation from the group's medoid warped onto the clip"),
        ("average", "Average", "The model describes the deviation from the group's average warped onto the clip"),
        ("dba", "DBA", "The model describes the deviation from the group's DBA barycenter warped onto the clip")))
    performer_offset: EnumProperty(name="Performer Offset", default=CoreSettings.performer_offset, items=(
        ("warm", "Warm Frames", "Generation: the performer's constant posture offset from the prior, measured on "
                                "the warm frames and shrunk by a factor fitted on the training clips"),
        ("none", "None", "No offset (the paper)")))
    alignment: EnumProperty(name="DTW Alignment", default=CoreSettings.alignment, items=(
        ("auto", "Auto", f"Closed in reconstruction (the paper); {GENERATION_ALIGNMENT} in generation, which "
                         "generated every shared mocap group better"),
        ("closed", "Closed Ends", "Classic DTW: a reference's first and last frames meet the clip's (the paper)"),
        ("centred", "Centred", "Each clip less its own mean: a performer's posture offset does not bend the timing"),
        ("open", "Open Ends", "Centred, and a clip may begin and end inside the reference (clips cut at other "
                              "phases of a walk)")),
        description="How the median, average and DBA references are aligned to a clip before they are warped "
                    "onto it (inputs and prior); the generation baselines always use the closed DTW")
    scaling: EnumProperty(name="Channel Scaling", default=CoreSettings.scaling, items=(
        ("channel", "Per Channel", "Every channel to unit variance before the SVD"),
        ("block", "Per Body Part", "One scale per body part: channels keep their relative sizes, so small "
                                   "jitter weighs little"),
        ("floor", "Variance Floor", "Per channel, but never below a tenth of the body part's typical spread")))
    representation: EnumProperty(name="Rotations", default=CoreSettings.representation, items=(
        ("euler", "Euler", "Identify Euler angles, as the paper does"),
        ("rotation_vector", "Rotation Vectors",
         "Identify per-bone rotation vectors relative to the group's mean orientation: "
         "no Euler branches or gimbal lock")))
    band_mode: EnumProperty(name="DTW Band", default="auto", items=BAND_ITEMS,
                            description="How far dynamic time warping may shift frames when it aligns the clips "
                                        "(median, average and DBA inputs, nearest clips)")
    band_radius: IntProperty(name="Band Radius", default=50, min=0, soft_max=500,
                             description="Sakoe-Chiba radius [frames]: a frame may be matched with frames at most "
                                         "this far from its diagonal, beyond the clips' length difference")
    horizon_auto: BoolProperty(name="Automatic Horizon", default=True,
                               description="Choose the horizon per body part: the largest for which the data "
                                           f"matrix is well-posed, at least enough for the order, at most "
                                           f"{MAX_HORIZON}")
    horizon: IntProperty(name="Horizon", default=6, min=2, max=1000, soft_max=MAX_HORIZON,
                         description="Block rows i of the past and of the future block-Hankel matrices of the "
                                     "identification [frames]: each row holds one frame, so a column spans 2i "
                                     "frames; more rows allow higher orders and need longer clips")
    use_frame_range: BoolProperty(name="Use Frame Range", default=False, update=_frame_range_from_scene,
                                  description="Identify only the scene frames Start to End of every clip (the "
                                              "first time: the scene's frame range); the range must lie within "
                                              "every clip's frames")
    frame_start: IntProperty(name="Start", default=0, min=0, update=_end_not_before_start,
                             description="First scene frame of every clip that is identified [frames]")
    frame_end: IntProperty(name="End", default=0, min=0, update=_start_not_after_end,
                           description="Last scene frame of every clip that is identified (inclusive) [frames]")
    auto_spacing: BoolProperty(name="Automatic Spacing", default=True,
                               description="Space the result rows and columns by the armatures' size")
    spacing: FloatProperty(name="Spacing", default=2.0, min=0.0, subtype='DISTANCE',
                           description="Distance between result columns (clips) and rows (inputs)")
    # How results are keyed: each drawn within a rotation tolerance by a few linear keys, so a
    # result adds less to the .blend than its original action does.
    reduce_keys: BoolProperty(name="Reduce Keys", default=True,
                              description="Write results and generated clips with only the keys that draw every "
                                          "frame within Key Tolerance (a fraction of the .blend file's size); off: "
                                          "a key on every frame")
    key_tolerance: FloatProperty(name="Key Tolerance", default=KEY_TOLERANCE_DEG, min=0.001, max=45.0,
                                 soft_max=2.0, precision=3, step=1,
                                 description="Largest change key reduction may make to a rotation curve [deg]; "
                                             "locations within the distance this angle moves the end of a leg. "
                                             "Identify reports the change it made to the rotation RMSE")
    results: CollectionProperty(type=MotionLDSResult)
    results_owner: StringProperty(name="Results Tag", options={'HIDDEN'},
                                  description="Tag of the datablocks the last run created (scene/group)")
    medoid: StringProperty(name="Medoid", description="Clip chosen as the group's DTW medoid")
    results_scope: StringProperty(name="Scope",
                                  description="Frames, DTW band and horizon of the last run's results")
    sheet_path: StringProperty(name="Sheet", subtype='FILE_PATH', default="//motion_lds_sheet.png",
                               description="PNG file of the comparison sheet (// is the .blend file's folder)")
    sheet_every: IntProperty(name="Every", default=30, min=1, soft_max=240,
                             description="Frames between the poses of the comparison sheet [frames]")
    baselines: StringProperty(name="Baselines",
                              description="Mean rotation RMSE [deg] of the no-model baselines of the last generation")


classes = (MotionLDSMember, MotionLDSBlock, MotionLDSResult, MotionLDSSettings)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.motion_lds = PointerProperty(type=MotionLDSSettings)


def unregister():
    del bpy.types.Scene.motion_lds
    _unregister_classes()
