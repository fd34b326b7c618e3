"""Between Blender data and the core: gather a motion group, write an experiment back as a scene.

Everything the extension creates is tagged with the custom property ``motion_lds_owner``
whose value is the run's owner tag (scene and group name, :func:`owner_tag`), so a re-run
or Clear Results removes exactly that and nothing else, whatever the user renamed since.
"""

from dataclasses import dataclass

import numpy as np

import bpy

from ..core import experiment, figures
from ..props.properties import option_values
from . import sheet
from .action_io import OWNER_PROPERTY as OWNER_KEY
from .action_io import key_custom_property, read_motion, skeleton_from_armature, write_action

RMSE_PROPERTY = "motion_lds_rmse_deg"
GEODESIC_PROPERTY = "motion_lds_geodesic_rmse_deg"
INPUT_PROPERTY_PREFIX = "motion_lds_input"


@dataclass(frozen=True)
class GatheredGroup:
    """What an identification run needs from the scene."""

    objects: tuple  # armature objects, one per clip, group order
    motions: tuple  # core.motion.Motion per object
    settings: experiment.Settings


def gather_group(settings, *, max_order: int | None = None, chosen: dict | None = None) -> GatheredGroup:
    """Read the scene's motion group and options into core types.

    ``max_order`` bounds the automatic order (the extension's preference) unless the preset or
    ``chosen`` sets it. ``chosen`` ({option: value}, e.g. a command line's) replaces the panel's
    options; the clips, blocks and preset are the scene's either way.

    Raises ValueError (with a message for the user) for an empty group, objects that
    are not armatures or have no action, and mismatched bone sets.
    """
    objects = tuple(member.object for member in settings.members if member.object is not None)
    if not objects:
        raise ValueError("The motion group is empty: add the armatures of the clips first")
    for obj in objects:
        if obj.type != 'ARMATURE':
            raise ValueError(f"Object '{obj.name}' is not an armature")
        if OWNER_KEY in obj:  # it would be deleted by the run that reads it
            raise ValueError(f"'{obj.name}' is a Motion LDS result; remove it from the motion group")
        if obj.animation_data is not None and obj.animation_data.use_tweak_mode:
            raise ValueError(f"'{obj.name}' is in NLA tweak mode; exit tweak mode first")
    _check_same_bones(objects)
    motions = tuple(read_motion(obj, name=_clip_name(obj)) for obj in objects)
    location_bones = _location_bones(motions)
    if any(_location_bones([motion]) != location_bones for motion in motions):
        # e.g. one performer's spine translates a little: give every clip the same channels
        motions = tuple(read_motion(obj, name=_clip_name(obj), location_bones=sorted(location_bones))
                        for obj in objects)
    return GatheredGroup(objects, motions, _core_settings(settings, objects[0], max_order, chosen))


def _location_bones(motions) -> set:
    return {channel.bone for motion in motions for channel in motion.channels if channel.property == "location"}


def _clip_name(obj) -> str:
    """A clip is named after its armature object (unique in a file, unlike action names)."""
    return obj.name


def _check_same_bones(objects) -> None:
    reference = objects[0]
    names = {bone.name for bone in reference.data.bones}
    for obj in objects[1:]:
        other = {bone.name for bone in obj.data.bones}
        missing, extra = sorted(names - other), sorted(other - names)
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"lacks bones {', '.join(missing[:8])}" + (" ..." if len(missing) > 8 else ""))
            if extra:
                parts.append(f"has extra bones {', '.join(extra[:8])}" + (" ..." if len(extra) > 8 else ""))
            raise ValueError(f"Armature '{obj.name}' {' and '.join(parts)} (compared with '{reference.name}')")


def _core_settings(settings, first_object, max_order, chosen) -> experiment.Settings:
    """The run's Settings: the preset's values, under what was chosen explicitly.

    From the panel, the options the preset sets are drawn as the preset's (not editable), so they are
    not chosen; every other option is.
    """
    preset = experiment.PRESETS[settings.preset]
    if chosen is None:
        chosen = {name: value for name, value in option_values(settings).items() if name not in preset}
    defaults = {"blocks": _partition(settings, first_object) if settings.use_blocks else "none"}
    if "max_order" not in preset:
        defaults["max_order"] = max_order
    return experiment.preset_settings(settings.preset, **{**defaults, **chosen})


def frame_range(settings) -> tuple[int, int] | None:
    """The scene frames (first, last) every clip is restricted to, or None for whole clips."""
    return (settings.frame_start, settings.frame_end) if settings.use_frame_range else None


def _partition(settings, obj):
    """{block: bone names} from the chosen bone collections; unassigned bones join their parent's block.

    "auto" (blocks from bone names, core.blocks) when no chosen collection exists on ``obj``.
    """
    chosen = [block.name for block in settings.blocks if block.use]
    collections = obj.data.collections_all
    chosen = [name for name in chosen if name in collections]
    if not chosen:  # nothing assigned yet: the same automatic blocks Assign Body Parts would create
        return "auto"
    skeleton = skeleton_from_armature(obj)
    block_of = {}
    for name in chosen:
        for bone in collections[name].bones:
            block_of.setdefault(bone.name, name)  # a bone in two chosen collections goes to the first
    for bone_name, parent in zip(skeleton.bone_names, skeleton.parents):
        if bone_name not in block_of:  # parents come first, so the parent's block is known
            block_of[bone_name] = block_of[skeleton.bone_names[parent]] if parent >= 0 else chosen[0]
    partition = {name: tuple(b for b in skeleton.bone_names if block_of[b] == name) for name in chosen}
    return {name: bones for name, bones in partition.items() if bones}


# ---------------------------------------------------------------------------------------------
# Writing results


def owner_tag(scene, group_name: str) -> str:
    """The tag of one group's results: groups of the same name in two scenes stay apart."""
    return f"{scene.name}/{group_name}"


def owned_ids(owner: str):
    """Every object, action, collection and model text the extension created under the tag ``owner``."""
    for collection in (bpy.data.objects, bpy.data.actions, bpy.data.collections, bpy.data.texts):
        for datablock in collection:
            if datablock.get(OWNER_KEY) == owner:
                yield datablock


def clear_results(owner: str) -> int:
    """Remove what the extension created under ``owner``; returns how many datablocks went.

    That includes the stored models (text datablocks) and the comparison sheet's stick-figure
    meshes, cameras and images.
    """
    removed = 0
    for datablock in list(owned_ids(owner)):
        if isinstance(datablock, bpy.types.Object):
            bpy.data.objects.remove(datablock)
        elif isinstance(datablock, bpy.types.Action):
            bpy.data.actions.remove(datablock)
        elif isinstance(datablock, bpy.types.Text):
            bpy.data.texts.remove(datablock)
        else:
            bpy.data.collections.remove(datablock)
        removed += 1
    return removed + sheet.remove_sheet_data(owner)


def check_still_there(gathered: GatheredGroup) -> None:
    """ValueError if an armature of the group was deleted (or undone away) since it was read."""
    for motion, obj in zip(gathered.motions, gathered.objects):
        try:
            _ = obj.name  # reading any attribute of a removed ID raises ReferenceError
        except ReferenceError:
            raise ValueError(f"The armature of clip '{motion.name}' was removed during the run; "
                             "nothing was written") from None


def key_tolerance(settings) -> float | None:
    """The rotation tolerance [deg] results are keyed within (Reduce Keys), None for a key on every frame."""
    return settings.key_tolerance if settings.reduce_keys else None


def write_results(context, gathered: GatheredGroup, result: experiment.ExperimentResult, *,
                  owner: str, group_name: str, spacing: float | None, key_tolerance_deg: float | None = None) -> dict:
    """Lay the results out in rows (original, then one per input) and columns (clips).

    Everything is tagged ``owner`` (remove the previous run's results first). With
    ``key_tolerance_deg`` each result keeps only the keys that draw it within that rotation
    (:func:`action_io.write_action`), its diagnostic curves likewise. Returns
    {(clip, kind): result object}; kind "original" for the top row.
    """
    clear_results(owner)
    collection = bpy.data.collections.new(f"Motion LDS: {group_name}")
    collection[OWNER_KEY] = owner
    context.scene.collection.children.link(collection)
    column_step, row_step = _grid_steps(gathered, spacing)
    created = {}
    for column, (source, motion) in enumerate(zip(gathered.objects, gathered.motions)):
        original = _duplicate(source, f"{motion.name} original", collection, owner)
        original.matrix_world = _offset(column, 0, column_step, row_step) @ source.matrix_world
        created[(motion.name, "original")] = original
        template = None  # every input's reconstruction of a clip has the same curves: copy the first
        for row, (label, item) in enumerate(result_rows(result, motion.name), start=1):
            obj = _duplicate(source, f"{motion.name} {label}", collection, owner)
            obj.matrix_world = _offset(column, row, column_step, row_step) @ source.matrix_world
            action = write_action(obj, item.reconstruction, action_name=f"{motion.name} {label} (Motion LDS)",
                                  tag=owner, template=template, key_tolerance_deg=key_tolerance_deg)
            template = template or action
            _key_diagnostics(obj, item, motion, key_tolerance_deg)
            created[(motion.name, label)] = obj
    return created


def result_rows(result: experiment.ExperimentResult, clip: str) -> list:
    """[(row label, InputResult)] of one clip below its original: each input's reconstruction
    (labelled by the kind), then each input's generation (labelled "generated KIND")."""
    rows = []
    for evaluation in result.settings.evaluate:
        prefix = "" if evaluation == "reconstruction" else "generated "
        rows.extend((prefix + kind, result.get(clip, kind, evaluation)) for kind in result.settings.inputs)
    return rows


def _duplicate(source, name, collection, owner):
    """A new object sharing the armature data, with the same action until replaced.

    Its NLA tracks are dropped: a reconstruction must show its own action alone.
    """
    obj = source.copy()
    obj.name = name
    obj[OWNER_KEY] = owner
    if obj.animation_data is not None:
        for track in list(obj.animation_data.nla_tracks):
            obj.animation_data.nla_tracks.remove(track)
    collection.objects.link(obj)
    return obj


def _offset(column, row, column_step, row_step):
    """World translation [scene units] of grid cell (column, row) from the source's place."""
    from mathutils import Matrix
    return Matrix.Translation((column * column_step, 0.0, -row * row_step))


def _grid_steps(gathered, spacing):
    """(column step, row step) in scene units: the user's spacing, or from the armatures' size."""
    if spacing is not None:
        return spacing, spacing
    heights, travels = [], []
    for obj, motion in zip(gathered.objects, gathered.motions):
        heads = np.array([obj.matrix_world @ bone.head_local for bone in obj.data.bones])
        tails = np.array([obj.matrix_world @ bone.tail_local for bone in obj.data.bones])
        points = np.concatenate([heads, tails])
        heights.append(np.ptp(points[:, 2]))
        travels.append(_root_travel(obj, motion))
    height = max(max(heights), 1e-3)
    return max(travels) + 0.8 * height, 1.2 * height


def _root_travel(obj, motion) -> float:
    """Sideways (X) extent of the root's path [scene units], so columns do not overlap."""
    columns = [i for i, c in enumerate(motion.channels) if c.property == "location"]
    if not columns:
        return 0.0
    root = motion.values[:, columns[:3]]
    return float(np.ptp(root, axis=0).max()) * max(obj.matrix_world.to_scale())


def _key_diagnostics(obj, item, motion, key_tolerance_deg: float | None = None):
    """Per-frame RMSE and the input signal as animated custom properties (Graph Editor).

    A one-channel input is keyed as ``motion_lds_input_<kind>``; of a multi-channel input
    (median, average, dba: one channel per pose channel) the channels the paper plots in
    its Figs. A.3-A.6, the three rotation components of the root, left shoulder, elbow, hip
    and knee, as ``motion_lds_input_<joint>_<x|y|z>``, so a result does not carry a hundred
    extra curves. With ``key_tolerance_deg`` the RMSE curves [deg] are keyed within it and
    each input curve within that angle in radians times its largest magnitude (an input
    normalised to 1, or one in radians, within the pose's own tolerance).
    """
    tolerance = key_tolerance_deg
    key_custom_property(obj, RMSE_PROPERTY, item.per_frame_rotation_rmse_deg, motion.frame_start, tolerance=tolerance)
    key_custom_property(obj, GEODESIC_PROPERTY, item.per_frame_geodesic_rmse_deg, motion.frame_start,
                        tolerance=tolerance)
    for label, column in figures.plotted_inputs(item):
        name = f"{INPUT_PROPERTY_PREFIX}_{label.replace(' ', '_')}"
        values = item.input[:, column]
        input_tolerance = None if tolerance is None else np.radians(tolerance) * float(np.abs(values).max())
        key_custom_property(obj, name, values, motion.frame_start, tolerance=input_tolerance)
