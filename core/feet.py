"""Keep Feet Planted: pin each ankle where it touches the ground, and bend the leg to reach it.

A foot is planted (:func:`contacts`) at frames where its ankle is within
:data:`core.locomotion.CONTACT_HEIGHT` of its ground and moves slower than :data:`PLANT_SPEED`
over it. Over each run of planted frames the ankle's ground-plane position is held at where it was
slowest, blended in and out over :data:`BLEND_SECONDS`; its height is kept. The thigh and shin then
reach the held ankle by two-bone inverse kinematics in the plane of hip, knee and ankle (the knee
keeps its side), and the foot keeps its armature-space orientation. Everything is vectorised over
frames; only the runs of planted frames are looped over.
"""

from __future__ import annotations

import numpy as np

from . import locomotion, rotations
from .kinematics import bone_transforms
from .motion import Motion

PLANT_SPEED = 2.0  # [leg lengths / s] an ankle near its ground and slower than this is planted (a swing is faster)
BLEND_SECONDS = 0.15  # [s] over which a pin fades in before a run of planted frames and out after it
SIDE_SMOOTHING = 6  # [frames] either side over which the knee's side is averaged
_EPSILON = 1e-9


def contacts(motion: Motion, legs: locomotion.Legs, ground: np.ndarray | None = None) -> np.ndarray:
    """(n_frames, n_legs) bool: the frames each leg's ankle is planted.

    ``ground`` (n_feet,) as :func:`core.locomotion.ground_heights` (default: the clip's own).
    """
    heads = bone_transforms(motion)[0]
    ankles = _ankles(legs)
    height = heads[:, legs.feet] @ legs.up
    if ground is None:
        ground = np.percentile(height, locomotion.GROUND_PERCENTILE, axis=0)
    column = [int(np.flatnonzero(legs.feet == ankle)[0]) for ankle in ankles]
    near = (height[:, column] - ground[column]) < locomotion.CONTACT_HEIGHT * legs.leg_length
    horizontal = heads[:, ankles] - (heads[:, ankles] @ legs.up)[..., None] * legs.up
    speed = np.linalg.norm(np.gradient(horizontal, axis=0), axis=-1) * motion.fps / legs.leg_length
    return near & (speed < PLANT_SPEED)


def _ankles(legs: locomotion.Legs) -> list[int]:
    """The first (highest) foot joint of each leg, in leg order."""
    return [int(legs.feet[0]), int(legs.feet[len(legs.feet) // 2])]


def keep_feet_planted(motion: Motion, legs: locomotion.Legs, ground: np.ndarray | None = None) -> Motion:
    """``motion`` with its planted ankles held still over the ground (see the module docstring).

    Legs whose hip, knee and ankle bones lack any of their three Euler rotation channels are left
    as they are. Returns a new Motion; ``motion`` is not modified.
    """
    skeleton = motion.skeleton
    heads, world = bone_transforms(motion)
    planted = contacts(motion, legs, ground)
    values = motion.values.copy()
    layout = rotations.EulerLayout.of(motion)
    for leg, ankle in enumerate(_ankles(legs)):
        knee = int(skeleton.parents[ankle])
        hip = int(skeleton.parents[knee])
        names = [skeleton.bone_names[b] for b in (hip, knee, ankle)]
        if hip < 0 or not all(name in layout.bones for name in names):
            continue
        blend = max(1, int(round(BLEND_SECONDS * motion.fps)))
        target, weight = _pins(heads[:, ankle], planted[:, leg], legs.up, blend)
        if not weight.any():
            continue
        rotated = _two_bone(heads[:, hip], heads[:, knee], heads[:, ankle], target, world[:, hip], world[:, knee])
        new_world = {hip: rotated[0], knee: rotated[1], ankle: world[:, ankle]}
        for bone, name in zip((hip, knee, ankle), names):
            parent = int(skeleton.parents[bone])
            parent_world = new_world.get(parent, world[:, parent]) if parent >= 0 else np.eye(3)
            offset = np.linalg.solve(skeleton.rest_matrices[parent], skeleton.rest_matrices[bone])[:3, :3]
            local = np.einsum("ji,fjk->fik", offset, np.swapaxes(parent_world, 1, 2) @ new_world[bone])
            columns = layout.columns[layout.bones.index(name)]
            order = skeleton.rotation_orders[bone]
            # nearest the generated angles, and without 2 pi steps between frames (keys 2 pi apart would spin)
            values[:, columns] = np.unwrap(rotations.euler_nearest(local, values[:, columns], order), axis=0)
    return motion.with_values(values)


def _pins(ankle: np.ndarray, planted: np.ndarray, up: np.ndarray, blend: int) -> tuple[np.ndarray, np.ndarray]:
    """((n_frames, 3) the ankle's target, (n_frames,) the pin's weight in [0, 1]).

    Each run of planted frames holds the ground-plane position of its slowest frame (its height
    stays the ankle's own); the weight ramps over :data:`BLEND_SECONDS` either side.
    """
    n_frames = ankle.shape[0]
    edges = np.diff(np.concatenate([[0], planted.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    frames = np.arange(n_frames)
    total = np.zeros(n_frames)
    held_sum = np.zeros((n_frames, 3))
    steps = np.linalg.norm(np.gradient(ankle, axis=0), axis=1)
    for start, stop in zip(starts, stops):
        slowest = start + int(np.argmin(steps[start:stop]))
        ramp = np.clip(1.0 - np.maximum(start - frames, frames - (stop - 1)) / (blend + 1), 0.0, 1.0)
        ramp = ramp * ramp * (3.0 - 2.0 * ramp)
        total += ramp
        held_sum += np.outer(ramp, ankle[slowest] - (ankle[slowest] @ up) * up)
    # overlapping fades share the frames between two pins, so the target moves from one to the next
    weight = np.minimum(total, 1.0)
    held = held_sum / np.maximum(total, _EPSILON)[:, None]
    pinned = held + (ankle @ up)[:, None] * up
    return ankle + weight[:, None] * (pinned - ankle), weight


def _two_bone(hip, knee, ankle, target, hip_world, knee_world) -> tuple[np.ndarray, np.ndarray]:
    """(n_frames, 3, 3) new armature-space rotations of the hip and knee bones so the ankle reaches ``target``.

    Positions (n_frames, 3); the knee stays in the plane of hip, target and the old knee. The
    reach is clamped between the folded leg's and the leg's own reach at that frame.
    """
    thigh, shin = np.linalg.norm(knee - hip, axis=1), np.linalg.norm(ankle - knee, axis=1)
    towards = target - hip
    # never reach further than the leg already does: near full extension the knee angle changes
    # without bound for a small change of reach, and the knee would snap
    longest = np.minimum(np.linalg.norm(ankle - hip, axis=1), thigh + shin - 1e-6)
    reach = np.clip(np.linalg.norm(towards, axis=1), np.abs(thigh - shin) + 1e-6, longest)
    along = _unit(towards)
    # the knee's side, smoothed over frames: near a straight leg it is a tiny vector that would turn freely
    side = _smoothed(_unit(np.cross(np.cross(along, knee - hip), along)), SIDE_SMOOTHING)
    side = _unit(side - np.einsum("fi,fi->f", side, along)[:, None] * along)
    cosine = np.clip((thigh ** 2 + reach ** 2 - shin ** 2) / (2.0 * thigh * reach), -1.0, 1.0)
    new_knee = hip + thigh[:, None] * (cosine[:, None] * along + np.sqrt(1.0 - cosine ** 2)[:, None] * side)
    first = _rotation_between(knee - hip, new_knee - hip)
    moved_ankle = new_knee + np.einsum("fij,fj->fi", first, ankle - knee)
    reached = hip + reach[:, None] * along
    second = _rotation_between(moved_ankle - new_knee, reached - new_knee)
    return first @ hip_world, second @ first @ knee_world


def _smoothed(vectors: np.ndarray, radius: int) -> np.ndarray:
    """(n_frames, 3) moving sums over +-``radius`` frames (ends clamped): a direction's smoothed sense."""
    padded = np.concatenate([np.repeat(vectors[:1], radius, axis=0), vectors, np.repeat(vectors[-1:], radius, axis=0)])
    sums = np.cumsum(np.concatenate([np.zeros((1, 3)), padded]), axis=0)
    return sums[2 * radius + 1:] - sums[:-2 * radius - 1]


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.maximum(np.linalg.norm(vectors, axis=-1, keepdims=True), _EPSILON)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n_frames, 3, 3) the smallest rotations taking directions ``a`` to ``b`` (n_frames, 3) (Rodrigues)."""
    a, b = _unit(a), _unit(b)
    axis = np.cross(a, b)
    sine, cosine = np.linalg.norm(axis, axis=1), np.einsum("fi,fi->f", a, b)
    axis = _unit(axis)
    cross = np.zeros(a.shape[:1] + (3, 3))
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    cross -= np.swapaxes(cross, 1, 2)
    return (np.eye(3) + sine[:, None, None] * cross
            + (1.0 - cosine)[:, None, None] * (cross @ cross))
