"""Armature actions <-> core Motions: the one place that knows Blender's action API of each version.

Blender 4.2-4.3 keep F-Curves in ``action.fcurves``. Blender 4.4 introduced slotted
(layered) actions, whose F-Curves live in the channelbag of the slot an ID is animated
by (``bpy_extras.anim_utils.action_get_channelbag_for_slot``); Blender 5.0 removed
``Action.fcurves``. Only the functions in the "compatibility" section below touch
either API; everything else works on the "F-Curve owner" they return (the Action or the
channelbag), through its ``fcurves`` and ``groups``.

Keys travel in bulk (``keyframe_points.foreach_get`` / ``add`` + ``foreach_set``); the
one exception is a clip that is not keyed on every frame, which is sampled with
``FCurve.evaluate`` per frame.
"""

from __future__ import annotations

import functools

import numpy as np

import bpy

from ..core import keyframes
from ..core.kinematics import continuous_euler, euler_to_matrix, matrix_to_euler
from ..core.motion import EULER_ORDERS, LOCATION, ROTATION, Channel, Motion, Skeleton
from ..core.rotations import (
    axis_angle_to_quaternion,
    continuous_quaternions,
    euler_continuous,
    matrix_to_quaternion,
    quaternion_to_axis_angle,
    quaternion_to_matrix,
)

OWNER_PROPERTY = "motion_lds_owner"
GENERATED_PROPERTY = "motion_lds_generated"  # on generated objects: the input they were driven by
GENERATED_FROM_PROPERTY = "motion_lds_generated_from"  # on generated objects: the clip whose model drove them
KEYS_PROPERTY = "motion_lds_keys"  # on a reduced action: what was kept and the change (core.keyframes.KeyReport)
DEFAULT_EULER_ORDER = "XYZ"
CUSTOM_PROPERTY_GROUP = "Motion LDS"

_QUATERNION = "rotation_quaternion"
_AXIS_ANGLE = "rotation_axis_angle"
_IDENTITY = {LOCATION: (0.0, 0.0, 0.0), ROTATION: (0.0, 0.0, 0.0),
             _QUATERNION: (1.0, 0.0, 0.0, 0.0), _AXIS_ANGLE: (0.0, 0.0, 1.0, 0.0)}
_MODE_PROPERTY = {"QUATERNION": _QUATERNION, "AXIS_ANGLE": _AXIS_ANGLE}
# Rotation [rad] one unit of a curve stands for (core.keyframes.reduce_pose); locations are absent (0).
_ANGLE_PER_UNIT = {ROTATION: 1.0, _QUATERNION: 2.0, _AXIS_ANGLE: 1.0}
_SLOTTED_ACTIONS = bpy.app.version >= (4, 4, 0)


# --- compatibility: the only code that knows where an ID's F-Curves live -------------------

def fcurve_owner(id_data):
    """What holds the F-Curves animating ``id_data``: its Action (4.2-4.3) or the channelbag of
    its assigned slot (4.4+); None without an action, slot or channelbag.

    Both have ``fcurves`` and ``groups`` collections, which is all the rest of this module uses.
    """
    animation_data = id_data.animation_data
    action = animation_data.action if animation_data is not None else None
    if action is None:
        return None
    if not _SLOTTED_ACTIONS:
        return action
    from bpy_extras.anim_utils import action_get_channelbag_for_slot
    return action_get_channelbag_for_slot(action, animation_data.action_slot)


def _assign_new_action(id_data, name: str):
    """A new action assigned to ``id_data`` (in a new slot of the action's name on 4.4+);
    returns (action, F-Curve owner)."""
    action = bpy.data.actions.new(name)
    animation_data = id_data.animation_data or id_data.animation_data_create()
    if not _SLOTTED_ACTIONS:
        action.id_root = id_data.id_type
        animation_data.action = action
        return action, action
    slot = action.slots.new(id_type=id_data.id_type, name=name)  # a slot is named after its action
    animation_data.action = action
    animation_data.action_slot = slot
    return action, _ensure_channelbag(action, slot)


def _assign_new_slot(id_data, action):
    """F-Curve owner of a new slot for ``id_data`` in its assigned ``action`` (4.4+)."""
    slot = action.slots.new(id_type=id_data.id_type, name=id_data.name)
    id_data.animation_data.action_slot = slot
    return _ensure_channelbag(action, slot)


def _ensure_channelbag(action, slot):
    """The slot's channelbag in the first keyframe strip, created when missing (4.4+)."""
    from bpy_extras import anim_utils
    ensure = getattr(anim_utils, "action_ensure_channelbag_for_slot", None)  # in 5.0+, not 4.4-4.5
    if ensure is not None:
        return ensure(action, slot)
    layer = action.layers[0] if action.layers else action.layers.new("Layer")
    strip = layer.strips[0] if layer.strips else layer.strips.new(type='KEYFRAME')
    return strip.channelbag(slot, ensure=True)


@functools.lru_cache(maxsize=None)
def _group_keyword(collection_type: str) -> str | None:
    """How ``fcurves.new`` names the group: ``action_group`` (4.2-4.3), ``group_name`` (5.0+), or not at all."""
    parameters = getattr(bpy.types, collection_type).bl_rna.functions["new"].parameters
    return next((name for name in ("group_name", "action_group") if name in parameters), None)


def _new_fcurve(owner, data_path: str, index: int, group_name: str):
    """A new F-Curve of ``owner`` in its group ``group_name`` (created when missing).

    Where ``fcurves.new`` takes the group, Blender finds or creates it in C; on 4.4-4.5 it
    is assigned afterwards.
    """
    keyword = _group_keyword(owner.fcurves.bl_rna.identifier)
    if keyword is not None:
        return owner.fcurves.new(data_path, index=index, **{keyword: group_name})
    fcurve = owner.fcurves.new(data_path, index=index)
    fcurve.group = owner.groups.get(group_name) or owner.groups.new(group_name)
    return fcurve


# --- reading --------------------------------------------------------------------------------

def skeleton_from_armature(obj, *, euler_order: str = DEFAULT_EULER_ORDER) -> Skeleton:
    """The bone hierarchy of armature object ``obj``, parents first.

    Rest matrices are ``bone.matrix_local`` (armature space). Bones whose rotation mode
    is QUATERNION or AXIS_ANGLE get ``euler_order``; :func:`read_motion` converts them.
    """
    _require_armature(obj)
    if euler_order not in EULER_ORDERS:
        raise ValueError(f"euler_order {euler_order!r} is not one of {EULER_ORDERS}")
    bones = obj.data.bones
    if len(bones) == 0:
        raise ValueError(f"armature '{obj.name}' has no bones")
    order = _parents_first([bone.name for bone in bones], [bone.parent.name if bone.parent else None
                                                           for bone in bones])
    flat = np.empty(len(bones) * 16, dtype=np.float32)
    bones.foreach_get("matrix_local", flat)
    rest = flat.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)  # RNA matrices are column-major
    names = [bones[i].name for i in order]
    index = {name: i for i, name in enumerate(names)}
    parents = [index[bones[i].parent.name] if bones[i].parent else -1 for i in order]
    pose_bones = _pose_bones(obj)
    orders = [_euler_order(pose_bones[name].rotation_mode, euler_order) for name in names]
    return Skeleton(tuple(names), np.array(parents), rest[order], tuple(orders))


def read_motion(obj, *, frame_range=None, name=None, location_bones=None,
                euler_order: str = DEFAULT_EULER_ORDER, scene=None) -> Motion:
    """The assigned action of armature object ``obj`` as a Motion.

    Parameters
    ----------
    obj : bpy.types.Object
        An armature object with an assigned action (slot on 4.4+).
    frame_range : (int, int), optional
        First and last frame, inclusive. Default: the action's ``frame_range``, rounded.
    name : str, optional
        Clip name. Default: the action's name.
    location_bones : sequence of str, optional
        Bones whose location becomes channels. Default: every root bone and every bone
        with location keys that are not all equal. Give the same list for every clip of
        a group so their channels agree.
    euler_order : str
        Euler order for quaternion and axis-angle bones.
    scene : bpy.types.Scene, optional
        Source of the frame rate (``fps / fps_base``). Default: the context scene.

    Returns
    -------
    Motion
        ``values`` (n_frames, n_channels): per bone in skeleton order, location x, y, z
        [scene units] if selected, then rotation_euler x, y, z [rad]. Quaternion and
        axis-angle bones are converted to continuous Euler angles. ``metadata`` holds
        ``armature``, ``action``, ``frame_range``, ``rotation_modes`` (bone -> original
        mode), ``constant_locations`` (bone -> (x, y, z) of unselected keyed locations)
        and ``sampled_fcurves`` (how many F-Curves needed ``evaluate``).

    Raises
    ------
    ValueError
        Not an armature, no action or slot, an action animating none of the armature's
        bones, an empty frame range, or an unknown bone in ``location_bones``.
    """
    skeleton = skeleton_from_armature(obj, euler_order=euler_order)
    action, fcurves = _require_action(obj)
    lookup = {(fcurve.data_path, fcurve.array_index): fcurve for fcurve in fcurves}
    _require_bone_animation(obj, action, skeleton, lookup)
    start, end = _frame_range(obj, action, frame_range)
    frames = np.arange(start, end + 1, dtype=np.float64)
    sampler = _Sampler(lookup, frames)
    selected = _location_bones(obj, skeleton, lookup, location_bones)
    columns, channels, modes, constants = [], [], {}, {}
    for bone, order in zip(skeleton.bone_names, skeleton.rotation_orders):
        if bone in selected:
            columns.append(sampler.property(bone, LOCATION))
            channels += [Channel(bone, LOCATION, i) for i in range(3)]
        elif any((_data_path(bone, LOCATION), i) in lookup for i in range(3)):
            constants[bone] = tuple(float(v) for v in sampler.property(bone, LOCATION)[0])
        mode = obj.pose.bones[bone].rotation_mode
        modes[bone] = mode
        columns.append(_read_rotation(sampler, bone, mode, order))
        channels += [Channel(bone, ROTATION, i) for i in range(3)]
    metadata = {"armature": obj.name, "action": action.name, "frame_range": (start, end),
                "rotation_modes": modes, "constant_locations": constants,
                "sampled_fcurves": sampler.n_sampled}
    return Motion(name=action.name if name is None else name, values=np.concatenate(columns, axis=1),
                  channels=tuple(channels), fps=_fps(scene), skeleton=skeleton, frame_start=start,
                  metadata=metadata)


def channel_count(obj) -> int:
    """How many channels :func:`read_motion` would give for ``obj`` (0 when it cannot be read).

    Cheap enough for drawing a UI list: reads keys of location F-Curves only.
    """
    try:
        skeleton = skeleton_from_armature(obj)
        _, fcurves = _require_action(obj)
    except ValueError:
        return 0
    lookup = {(fcurve.data_path, fcurve.array_index): fcurve for fcurve in fcurves}
    return 3 * (skeleton.n_bones + len(_location_bones(obj, skeleton, lookup, None)))


class _Sampler:
    """Values of F-Curves on integer frames: bulk keys when keyed on every frame, else evaluate."""

    def __init__(self, lookup, frames: np.ndarray):
        self.lookup = lookup
        self.frames = frames
        self.n_sampled = 0

    def property(self, bone: str, property_name: str) -> np.ndarray:
        """(n_frames, n_components) values of a pose bone property; missing curves give the default."""
        path = _data_path(bone, property_name)
        defaults = _IDENTITY[property_name]
        out = np.empty((self.frames.size, len(defaults)))
        for index, default in enumerate(defaults):
            fcurve = self.lookup.get((path, index))
            out[:, index] = default if fcurve is None else self.fcurve(fcurve)
        return out

    def fcurve(self, fcurve) -> np.ndarray:
        keys = _keys(fcurve)
        if len(fcurve.modifiers) == 0 and keys.shape[0] == self.frames.size \
                and np.array_equal(keys[:, 0], self.frames):
            return keys[:, 1].astype(np.float64)
        self.n_sampled += 1
        # Sparse, non-integer or modified curves: evaluate per frame (the documented exception).
        return np.array([fcurve.evaluate(frame) for frame in self.frames.tolist()])


def _keys(fcurve) -> np.ndarray:
    """(n_keys, 2) float32 (frame, value) of an F-Curve's keyframes."""
    points = fcurve.keyframe_points
    flat = np.empty(2 * len(points), dtype=np.float32)
    points.foreach_get("co", flat)
    return flat.reshape(-1, 2)


def _read_rotation(sampler: _Sampler, bone: str, mode: str, order: str) -> np.ndarray:
    """(n_frames, 3) Euler angles [rad] in ``order`` of a bone in rotation ``mode``."""
    if mode in EULER_ORDERS:
        return sampler.property(bone, ROTATION)
    values = sampler.property(bone, _MODE_PROPERTY[mode])
    quaternions = axis_angle_to_quaternion(values) if mode == "AXIS_ANGLE" else values
    matrices = quaternion_to_matrix(quaternions)
    return continuous_euler(matrix_to_euler(matrices, order), order)


def _location_bones(obj, skeleton: Skeleton, lookup, requested) -> set:
    if requested is not None:
        unknown = [bone for bone in requested if bone not in skeleton.bone_names]
        if unknown:
            raise ValueError(f"armature '{obj.name}' has no bone '{unknown[0]}' (location_bones)")
        return set(requested)
    selected = set(skeleton.root_names)
    for bone in skeleton.bone_names:
        path = _data_path(bone, LOCATION)
        curves = [lookup[(path, i)] for i in range(3) if (path, i) in lookup]
        if any(len(fcurve.modifiers) or _varies(_keys(fcurve)[:, 1]) for fcurve in curves):
            selected.add(bone)
    return selected


def _varies(values: np.ndarray) -> bool:
    return values.size > 1 and bool((values != values[0]).any())


def _require_armature(obj) -> None:
    if obj is None or getattr(obj, "type", None) != 'ARMATURE':
        what = "None" if obj is None else f"object '{obj.name}' (type {obj.type})"
        raise ValueError(f"{what} is not an armature object")


def _pose_bones(obj):
    if obj.pose is None:  # an armature object that was never in a scene has no pose yet
        raise ValueError(f"armature '{obj.name}' has no pose bones (link it to a scene first)")
    return obj.pose.bones


def _require_action(obj):
    """(action, fcurves) of an armature object; ValueError naming it when it has none."""
    animation_data = obj.animation_data
    action = animation_data.action if animation_data is not None else None
    if action is None:
        raise ValueError(f"armature '{obj.name}' has no action assigned")
    owner = fcurve_owner(obj)
    if owner is None:
        raise ValueError(f"action '{action.name}' of armature '{obj.name}' has no animation "
                         f"for the object (no slot assigned, or the slot has no channels)")
    return action, owner.fcurves


def _require_bone_animation(obj, action, skeleton: Skeleton, lookup) -> None:
    paths = {path for path, _ in lookup}
    for bone in skeleton.bone_names:
        if any(_data_path(bone, p) in paths for p in (LOCATION, ROTATION, _QUATERNION, _AXIS_ANGLE)):
            return
    raise ValueError(f"action '{action.name}' animates none of the bones of armature '{obj.name}' "
                     f"(first bone: '{skeleton.bone_names[0]}')")


def _frame_range(obj, action, frame_range) -> tuple[int, int]:
    if frame_range is None:
        first, last = action.frame_range
        start, end = int(round(first)), int(round(last))
    else:
        start, end = (int(v) for v in frame_range)
        if (start, end) != tuple(frame_range):
            raise ValueError(f"frame_range {tuple(frame_range)} for armature '{obj.name}' must be integers")
    if end < start:
        raise ValueError(f"armature '{obj.name}': frame range {start}-{end} is empty")
    return start, end


def _fps(scene) -> float:
    render = (scene if scene is not None else bpy.context.scene).render
    return render.fps / render.fps_base


def _euler_order(mode: str, fallback: str) -> str:
    return mode if mode in EULER_ORDERS else fallback


def _parents_first(names, parent_names) -> list[int]:
    """Indices of ``names`` in their order, except that a bone listed before its parent moves right after it."""
    placed, order, waiting = set(), [], {}

    def place(i):
        order.append(i)
        placed.add(names[i])
        for child in waiting.pop(names[i], ()):
            place(child)

    for i, parent in enumerate(parent_names):
        if parent is None or parent in placed:
            place(i)
        else:
            waiting.setdefault(parent, []).append(i)
    return order


_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def _data_path(bone: str, property_name: str) -> str:
    return f'pose.bones["{bpy.utils.escape_identifier(bone)}"].{property_name}'


# --- writing --------------------------------------------------------------------------------

def write_action(obj, motion: Motion, *, action_name: str, tag: str = "motion_lds",
                 template=None, key_tolerance_deg: float | None = None) -> "bpy.types.Action":
    """A new action on armature object ``obj`` holding ``motion``; returns it.

    Each bone's rotation is written in the bone's own rotation mode on ``obj``
    (rotation_euler, converted when its Euler order differs from the motion's,
    rotation_quaternion with sign continuity, or rotation_axis_angle). Locations in
    ``motion.metadata["constant_locations"]`` are written as constant curves. Keys are
    linear, on frames ``motion.frame_start + arange(n_frames)``, one F-Curve group per
    bone. The action is tagged ``action[OWNER_PROPERTY] = tag``, has no fake user and is
    assigned to ``obj`` (a slot of its own on 4.4+); the previous action is left as it was.

    ``key_tolerance_deg`` [deg] keeps only the keys needed to draw every frame within that
    rotation per curve (:func:`core.keyframes.reduce_pose`; locations within the distance the
    angle moves the end of a leg, :func:`location_tolerance`); the first and last frame keep
    theirs on every curve. The action then records what it kept and the change it made as
    ``action[KEYS_PROPERTY]`` (:meth:`core.keyframes.KeyReport.as_dict`). None keys every frame.

    ``template``, an action this function wrote for another motion of the same channels
    and frames (e.g. the same clip reconstructed with another input), is copied and only
    its key values are overwritten: Blender duplicates curves, groups and interpolation
    in C, which makes writing several reconstructions of one clip about twice as fast.
    Curves of the copy that this motion does not have (custom properties) are removed.
    A reduced action has keys of its own on each curve, so it ignores ``template``.

    Raises
    ------
    ValueError
        ``obj`` is not an armature, or a channel names a bone ``obj`` does not have.
    """
    _require_armature(obj)
    pose_bones = _pose_bones(obj)
    missing = [c for c in motion.channels if c.bone not in pose_bones]
    if missing:
        raise ValueError(f"clip '{motion.name}': channel {missing[0]} names a bone that armature "
                         f"'{obj.name}' does not have")
    frames = motion.frame_start + np.arange(motion.n_frames, dtype=np.float64)
    curves = _curves_to_write(obj, motion)
    if key_tolerance_deg is not None:
        action = _write_reduced(obj, action_name, curves, frames, key_tolerance_deg)
    else:
        paths = {(bone, _data_path(bone, prop), index): values for (bone, prop, index), values in curves.items()}
        action = _write_from_template(obj, template, action_name, paths, frames) if template is not None else None
        if action is None:
            action, owner = _assign_new_action(obj, action_name)
            for (bone, path, index), values in paths.items():
                _write_fcurve(_new_fcurve(owner, path, index, bone), frames, values)
    action[OWNER_PROPERTY] = tag
    action.use_fake_user = False
    return action


def _write_reduced(obj, action_name: str, curves: dict, frames: np.ndarray, tolerance_deg: float):
    """A new action with only the keys :func:`core.keyframes.reduce_pose` keeps, and its KeyReport."""
    names = list(curves)
    values = np.stack([curves[name] for name in names], axis=1)
    angle_per_unit = np.array([_ANGLE_PER_UNIT.get(prop, 0.0) for _, prop, _ in names])
    reduction, report = keyframes.reduce_pose(values, angle_per_unit, tolerance_deg=tolerance_deg,
                                              location_tolerance=location_tolerance(obj, tolerance_deg))
    action, owner = _assign_new_action(obj, action_name)
    for column, (bone, prop, index) in enumerate(names):
        kept = reduction.kept_frames(column)
        _write_fcurve(_new_fcurve(owner, _data_path(bone, prop), index, bone), frames[kept], values[kept, column])
    action[KEYS_PROPERTY] = report.as_dict()
    return action


def location_tolerance(obj, tolerance_deg: float) -> float:
    """The location tolerance [armature units] matching a rotation tolerance on armature ``obj``:
    the distance ``tolerance_deg`` moves the end of a leg, taken as half the rest pose's height."""
    bones = obj.data.bones
    points = np.empty(6 * len(bones), dtype=np.float32)
    heads = points[:3 * len(bones)]
    tails = points[3 * len(bones):]
    bones.foreach_get("head_local", heads)
    bones.foreach_get("tail_local", tails)
    extent = float(np.ptp(points.reshape(-1, 3), axis=0).max()) if len(bones) else 0.0
    return np.radians(tolerance_deg) * 0.5 * max(extent, 1e-6)


def key_report(action) -> "keyframes.KeyReport | None":
    """The KeyReport :func:`write_action` recorded on a reduced action, None on one keyed on every frame."""
    entry = action.get(KEYS_PROPERTY) if action is not None else None
    if entry is None:
        return None
    first, last = action.frame_range
    return keyframes.KeyReport.from_dict(entry.to_dict(), int(round(last - first)) + 1)


def _write_from_template(obj, template, action_name: str, curves: dict, frames: np.ndarray):
    """Copy ``template`` onto ``obj`` and overwrite its keys; None (nothing created) if it does not fit."""
    source_owner = _owner_of_action(template)
    if source_owner is None or OWNER_PROPERTY not in template:
        return None
    found = [source_owner.fcurves.find(path, index=index) for _, path, index in curves]
    if any(f is None or len(f.keyframe_points) != frames.size for f in found):
        return None
    action = template.copy()
    action.name = action_name
    animation_data = obj.animation_data or obj.animation_data_create()
    animation_data.action = action
    if _SLOTTED_ACTIONS:
        action.slots[0].name_display = action_name  # the copy kept the template's slot name
        animation_data.action_slot = action.slots[0]
    owner = fcurve_owner(obj)
    wanted = {(path, index) for _, path, index in curves}
    for fcurve in [f for f in owner.fcurves if (f.data_path, f.array_index) not in wanted]:
        owner.fcurves.remove(fcurve)
    co = np.empty(2 * frames.size, dtype=np.float32)
    co[0::2] = frames
    for (_, path, index), values in curves.items():
        co[1::2] = values
        owner.fcurves.find(path, index=index).keyframe_points.foreach_set("co", co)
    return action


def _owner_of_action(action):
    """The F-Curve owner of an action written by :func:`write_action` (its single slot on 4.4+)."""
    if not _SLOTTED_ACTIONS:
        return action
    if len(action.slots) != 1:
        return None
    from bpy_extras import anim_utils
    return anim_utils.action_get_channelbag_for_slot(action, action.slots[0])


def _curves_to_write(obj, motion: Motion) -> dict:
    """{(bone, property, index): (n_frames,) values} in the motion's bone order."""
    columns = {(c.bone, c.property, c.index): motion.values[:, i] for i, c in enumerate(motion.channels)}
    bones = list(dict.fromkeys(c.bone for c in motion.channels))
    constants = motion.metadata.get("constant_locations", {})
    curves = {}
    for bone in bones + [b for b in constants if b not in bones and b in obj.pose.bones]:
        location = [columns.get((bone, LOCATION, i)) for i in range(3)]
        if any(v is not None for v in location):
            curves.update({(bone, LOCATION, i): v for i, v in enumerate(location) if v is not None})
        elif bone in constants:
            curves.update({(bone, LOCATION, i): np.full(motion.n_frames, float(v))
                           for i, v in enumerate(constants[bone])})
        rotation = [columns.get((bone, ROTATION, i)) for i in range(3)]
        if any(v is not None for v in rotation):
            curves.update(_rotation_curves(obj, motion, bone, rotation))
    return curves


def _rotation_curves(obj, motion: Motion, bone: str, rotation) -> dict:
    """The F-Curve values of one bone's Euler rotation in the bone's own rotation mode.

    Euler values are compatible frame to frame (each frame the equivalent triple nearest the
    previous one, like ``Euler.make_compatible``; frame 0 as given), so Blender's linear
    interpolation never sweeps through a branch jump or a whole turn between two keys.
    """
    mode = obj.pose.bones[bone].rotation_mode
    source_order = _motion_order(motion, bone, mode)
    if mode == source_order and any(v is None for v in rotation):
        # a partial triple is no rotation of its own to re-express: written as it is
        return {(bone, ROTATION, i): v for i, v in enumerate(rotation) if v is not None}
    angles = np.stack([np.zeros(motion.n_frames) if v is None else v for v in rotation], axis=1)
    if mode == source_order:
        values = continuous_euler(angles, mode)
        return {(bone, ROTATION, i): values[:, i] for i in range(3)}
    matrices = euler_to_matrix(angles, source_order)
    if mode in EULER_ORDERS:
        values = euler_continuous(matrices, mode)
        return {(bone, ROTATION, i): values[:, i] for i in range(3)}
    values = continuous_quaternions(matrix_to_quaternion(matrices))
    if mode == "AXIS_ANGLE":
        values = quaternion_to_axis_angle(values)
    return {(bone, _MODE_PROPERTY[mode], i): values[:, i] for i in range(4)}


def _motion_order(motion: Motion, bone: str, mode: str) -> str:
    """The Euler order the motion's angles of ``bone`` are in."""
    skeleton = motion.skeleton
    if skeleton is not None and bone in skeleton.bone_names:
        return skeleton.rotation_orders[skeleton.bone_index(bone)]
    return _euler_order(mode, DEFAULT_EULER_ORDER)


def _write_fcurve(fcurve, frames: np.ndarray, values: np.ndarray) -> None:
    """Linear keys (frames[i], values[i]) into an empty F-Curve, in bulk."""
    points = fcurve.keyframe_points
    points.add(frames.size)
    co = np.empty(2 * frames.size, dtype=np.float32)
    co[0::2] = frames
    co[1::2] = values
    points.foreach_set("co", co)
    points.foreach_set("interpolation", np.full(frames.size, _LINEAR, dtype=np.int32))
    # No fcurve.update(): the keys are written in frame order (nothing to sort) and are
    # LINEAR, whose evaluation and drawing ignore handles; update() was half the write time.


def key_custom_property(id_or_obj, prop_name: str, values, frame_start: int, *, tolerance: float | None = None):
    """Animate the float custom property ``id_or_obj[prop_name]`` with one key per frame.

    The F-Curve (data path ``'["prop_name"]'``, group "Motion LDS", linear keys from
    ``frame_start``) goes into the action ``id_or_obj`` is animated by, replacing an
    earlier curve of that property; an ID without an action gets a new tagged one.
    ``tolerance`` (in the values' units) keeps only the keys that draw every frame within
    it (:func:`core.keyframes.reduce_keys`). Returns the F-Curve.

    Raises
    ------
    ValueError
        ``values`` is not a non-empty 1-D finite array, or the assigned action was not
        created by Motion LDS (no ``OWNER_PROPERTY``): other actions are never modified.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1 or values.size == 0 or not np.isfinite(values).all():
        raise ValueError(f"'{id_or_obj.name}'[\"{prop_name}\"]: values must be a non-empty 1-D finite array, "
                         f"got shape {values.shape}")
    animation_data = id_or_obj.animation_data
    action = animation_data.action if animation_data is not None else None
    if action is None:
        action, owner = _assign_new_action(id_or_obj, f"{id_or_obj.name} (Motion LDS)")
        action[OWNER_PROPERTY] = "motion_lds"
        action.use_fake_user = False
    elif OWNER_PROPERTY not in action:
        raise ValueError(f"action '{action.name}' of '{id_or_obj.name}' was not created by Motion LDS; "
                         f"not adding '{prop_name}' to it")
    else:
        owner = fcurve_owner(id_or_obj) or _assign_new_slot(id_or_obj, action)
    id_or_obj[prop_name] = float(values[0])
    path = f'["{bpy.utils.escape_identifier(prop_name)}"]'
    previous = owner.fcurves.find(path, index=0)  # a lookup in C, not a scan of every curve
    if previous is not None:
        owner.fcurves.remove(previous)
    fcurve = _new_fcurve(owner, path, 0, CUSTOM_PROPERTY_GROUP)
    frames = int(frame_start) + np.arange(values.size, dtype=np.float64)
    if tolerance is not None:
        kept = keyframes.reduce_keys(values[:, None], tolerance).kept_frames(0)
        frames, values = frames[kept], values[kept]
    _write_fcurve(fcurve, frames, values)
    return fcurve
