"""Where a clip's feet and ground are, and how well generated motion keeps them: legs, up, skate, drift.

Everything is measured by forward kinematics (:func:`core.kinematics.bone_transforms`) in armature
space [scene units], and reported per leg length so clips of different performers and unit
systems compare. The legs are the automatic body-part blocks' (:func:`core.blocks.assign_blocks_for`);
"up" is the armature axis nearest the direction from the legs' lowest rest heads to the pelvis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import blocks as body_parts
from . import rotations
from .kinematics import bone_transforms
from .motion import LOCATION, Motion, Skeleton

CONTACT_HEIGHT = 0.06  # [leg lengths] a toe or ankle this close to its ground is on it (the skate metric's)
GROUND_PERCENTILE = 1.0  # a foot joint's ground: this percentile of its height over the clip (robust to one bad frame)
FOOT_REACH = 0.25  # [leg lengths] a leg joint whose rest head is this close to the lowest one is part of the foot
JUMP_PERCENTILE = 99.9  # the per-frame rotation change a pop shows in


@dataclass(frozen=True)
class Legs:
    """The feet of a skeleton and its up direction, in armature space.

    Attributes
    ----------
    feet : (n_feet,) int array
        Bone indices of each leg's foot joints (ankle and toe, or the ankle alone when the next joint
        up is a knee), left leg first.
    hips : (n_legs,) int array
        The first bone of each leg (its head is the hip joint).
    up : (3,) float array
        Unit armature axis nearest the direction from the rest feet to the pelvis.
    lateral : (3,) float array
        Unit vector perpendicular to ``up``, from the right leg's mean rest head to the left one's.
    leg_length : float [scene units]
        Mean rest distance along ``up`` from a hip joint down to its leg's lowest head.
    root : int
        The root bone.
    """

    feet: np.ndarray
    hips: np.ndarray
    up: np.ndarray
    lateral: np.ndarray
    leg_length: float
    root: int


def legs_of(skeleton: Skeleton, name: str = "clip") -> Legs:
    """The :class:`Legs` of ``skeleton``; ValueError naming ``name`` when it has not two legs."""
    partition = body_parts.assign_blocks_for(skeleton)
    heads = skeleton.rest_matrices[:, :3, 3]
    root = int(np.flatnonzero(skeleton.parents < 0)[0])
    depth = _depths(skeleton.parents)
    chains = []
    for block in ("Left Leg", "Right Leg"):
        bones = np.array([skeleton.bone_index(bone) for bone in partition.get(block, ())], dtype=np.intp)
        if bones.size < 3:
            raise ValueError(f"clip '{name}': no {block.lower()} found among the bone names (needs hip, knee, "
                             "ankle and toe joints) to measure the feet")
        chains.append(bones)
    deepest = np.array([chain[np.argmax(depth[chain])] for chain in chains], dtype=np.intp)
    # rest legs lean (knees and toes forward): the armature axis nearest, as every rig here is axis-aligned
    towards = heads[root] - heads[deepest].mean(axis=0)
    up = np.zeros(3)
    up[np.argmax(np.abs(towards))] = np.sign(towards[np.argmax(np.abs(towards))])
    hips = np.array([chain[np.argmin(depth[chain])] for chain in chains], dtype=np.intp)
    length = float(np.mean([(heads[chain] - heads[end]).dot(up).max() for chain, end in zip(chains, deepest)]))
    if not length > 0:
        raise ValueError(f"clip '{name}': its legs have no length along the rest pose's up direction")
    # the ankle and the toe: the deepest joint and its parent when that is near the ground too (a knee is not)
    parents = skeleton.parents[deepest]
    near = (heads[parents] - heads[deepest]) @ up < FOOT_REACH * length
    lowest = np.array([bone for parent, end, close in zip(parents, deepest, near)
                       for bone in ((parent, end) if close else (end,))], dtype=np.intp)
    across = heads[chains[0]].mean(axis=0) - heads[chains[1]].mean(axis=0)
    lateral = across - (across @ up) * up
    lateral /= max(np.linalg.norm(lateral), 1e-300)
    return Legs(feet=lowest, hips=hips, up=up, lateral=lateral, leg_length=length, root=root)


def _depths(parents: np.ndarray) -> np.ndarray:
    """(n_bones,) number of ancestors of each bone (parents come before children)."""
    depth = np.zeros(parents.size, dtype=np.intp)
    for bone, parent in enumerate(parents):
        depth[bone] = 0 if parent < 0 else depth[parent] + 1
    return depth


def root_vertical(motion: Motion, legs: Legs) -> np.ndarray:
    """(n_channels,) the up component of a unit root location per channel (0 for other channels).

    A root location channel moves the root along its rest axis (``W = rest @ T(location) @ R``):
    its share of up is that axis's, ``rest[:3, :3].T @ up``.
    """
    skeleton = motion.skeleton
    root_name = skeleton.bone_names[legs.root]
    in_bone = skeleton.rest_matrices[legs.root, :3, :3].T @ legs.up
    return np.array([in_bone[c.index] if c.property == LOCATION and c.bone == root_name else 0.0
                     for c in motion.channels])


@dataclass(frozen=True)
class Quality:
    """What an animator sees of a clip's feet, root and joints.

    Attributes
    ----------
    foot_skate : float [leg lengths / s]
        Median horizontal speed of a toe or ankle while within :data:`CONTACT_HEIGHT` of its ground.
    foot_float : float [leg lengths]
        Median over frames of the lowest foot joint's height above the ground.
    height_drift : float [leg lengths / s]
        Least-squares slope of the root's height.
    heading_drift : float [deg / s]
        Least-squares slope of the heading (the hips' lateral axis in the ground plane).
    travel_speed : float [leg lengths / s]
        The root's net ground-plane travel over the clip's duration.
    jump : float [deg / frame]
        :data:`JUMP_PERCENTILE` percentile over frames of the largest per-bone rotation change.
    """

    foot_skate: float
    foot_float: float
    height_drift: float
    heading_drift: float
    travel_speed: float
    jump: float

    def as_dict(self) -> dict:
        return {name: float(getattr(self, name)) for name in self.__dataclass_fields__}


def ground_heights(motion: Motion, legs: Legs) -> np.ndarray:
    """(n_feet,) each foot joint's ground [scene units along up]: its :data:`GROUND_PERCENTILE` height."""
    heads = bone_transforms(motion)[0]
    return np.percentile(heads[:, legs.feet] @ legs.up, GROUND_PERCENTILE, axis=0)


def quality(motion: Motion, legs: Legs, ground: np.ndarray | None = None) -> Quality:
    """The :class:`Quality` of ``motion``; ``ground`` (n_feet,) from :func:`ground_heights` of its source
    (default: its own), so a generated clip's feet are judged against the source's floor."""
    heads, world = bone_transforms(motion)
    fps, length = motion.fps, legs.leg_length
    feet = heads[:, legs.feet]
    height = feet @ legs.up
    if ground is None:
        ground = np.percentile(height, GROUND_PERCENTILE, axis=0)
    horizontal = feet - height[..., None] * legs.up
    speed = np.linalg.norm(np.diff(horizontal, axis=0), axis=-1) * fps / length
    touching = (height[1:] - ground) < CONTACT_HEIGHT * length
    skate = float(np.median(speed[touching])) if touching.any() else float("nan")
    root = heads[:, legs.root]
    root_height = root @ legs.up
    ground_travel = (root[-1] - root[0]) - ((root[-1] - root[0]) @ legs.up) * legs.up
    seconds = max(motion.n_frames - 1, 1) / fps
    return Quality(foot_skate=skate, foot_float=float(np.median((height - ground).min(axis=1)) / length),
                   height_drift=_slope(root_height) * fps / length,
                   heading_drift=_slope(np.degrees(_heading(world[:, legs.root], motion.skeleton, legs))) * fps,
                   travel_speed=float(np.linalg.norm(ground_travel)) / length / seconds,
                   jump=float(np.percentile(rotation_change(motion), JUMP_PERCENTILE)))


def _heading(root_rotation: np.ndarray, skeleton: Skeleton, legs: Legs) -> np.ndarray:
    """(n_frames,) unwrapped heading [rad]: the rest lateral axis carried by the root, in the ground plane."""
    rest = skeleton.rest_matrices[legs.root, :3, :3]
    lateral = root_rotation @ (rest.T @ legs.lateral)
    forward = np.cross(legs.up, legs.lateral)
    return np.unwrap(np.arctan2(lateral @ forward, lateral @ legs.lateral))


def _slope(values: np.ndarray) -> float:
    """Least-squares slope of a (n_frames,) series [units / frame]."""
    times = np.arange(values.size, dtype=np.float64)
    times -= times.mean()
    return float(times @ (values - values.mean()) / max(times @ times, 1e-300))


def rotation_change(motion: Motion) -> np.ndarray:
    """(n_frames - 1,) the largest per-bone rotation change from each frame to the next [deg / frame]."""
    layout = rotations.EulerLayout.of(motion)
    if motion.n_frames < 2 or not layout.n_bones:
        return np.zeros(max(motion.n_frames - 1, 0))
    return quaternion_steps(layout.quaternions(motion.values)).max(axis=1)


def quaternion_steps(quaternions: np.ndarray) -> np.ndarray:
    """(n_frames - 1, n_bones) geodesic angle [deg] of each bone's (n_frames, n_bones, 4) rotation per frame."""
    return np.degrees(rotations.geodesic_angle(quaternions[:-1], quaternions[1:]))


def beside_source(generated: Motion, source: Motion) -> dict:
    """{measure: value, "source_" + measure: the source's} of :class:`Quality`, the generated clip judged on
    the source's ground; empty for a rig without two legs (:func:`legs_of`)."""
    try:
        legs = legs_of(source.skeleton, source.name) if source.skeleton is not None else None
    except ValueError:
        legs = None
    if legs is None:
        return {}
    ground = ground_heights(source, legs)
    mine, theirs = quality(generated, legs, ground).as_dict(), quality(source, legs, ground).as_dict()
    return {**mine, **{f"source_{name}": value for name, value in theirs.items()}}
