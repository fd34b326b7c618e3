"""Body-part blocks: which bones (and channels) form the torso, arms and legs of a skeleton."""

from __future__ import annotations

import re
from typing import Mapping, Sequence

import numpy as np

from .motion import Motion, Skeleton

BLOCK_NAMES = ("Torso", "Left Arm", "Right Arm", "Left Leg", "Right Leg")
TORSO = BLOCK_NAMES[0]

# Substrings of lower-cased bone names. Limb words only count for bones whose name has a side
# (leftEye is not an arm); covered: CMU-Daz BVH, CMU/HDM05 ASF, Mixamo, Bandai-Namco, SMPL-like.
_ARM_WORDS = ("collar", "clavicle", "shoulder", "shldr", "arm", "humerus", "radius", "ulna", "elbow",
              "wrist", "hand", "palm", "finger", "thumb", "index", "mid", "ring", "pinky", "little")
_LEG_WORDS = ("hipjoint", "hip", "buttock", "thigh", "leg", "femur", "knee", "shin", "tibia", "calf",
              "ankle", "foot", "heel", "toe", "ball")
_TORSO_WORDS = ("hip", "pelvis", "root", "spine", "abdomen", "waist", "chest", "thorax", "back",
                "torso", "trunk", "body", "neck", "head", "jaw", "eye", "skull")
_LIMB_WORDS = _ARM_WORDS + _LEG_WORDS
_SIDE_PATTERNS = (
    (re.compile(r"^(left|right)", re.IGNORECASE), lambda m: m.group(1).lower()),  # LeftArm, leftEye
    (re.compile(r"[._\- ](l|r)$", re.IGNORECASE), lambda m: m.group(1).lower()),  # UpperArm_L, hand.R
    (re.compile(r"^(l|r)[._\- ]", re.IGNORECASE), lambda m: m.group(1).lower()),  # L_Hip
    (re.compile(r"^(l|r)(?=[A-Z])"), lambda m: m.group(1)),                        # lShldr, rThigh
    (re.compile(r"[._\- ](left|right)$", re.IGNORECASE), lambda m: m.group(1).lower()),
)
_SIDES = {"l": "Left", "left": "Left", "r": "Right", "right": "Right"}


def _base_name(name: str) -> str:
    """The name without a namespace (``mixamorig:LeftArm`` -> ``LeftArm``)."""
    return re.split(r"[:|]", name)[-1]


def _side(base: str) -> str | None:
    for pattern, letter in _SIDE_PATTERNS:
        match = pattern.search(base)
        if match:
            return _SIDES[letter(match)]
    lower = base.lower()
    # ASF names glue the side letter to the part: lfemur, rhumerus (but not lowerback)
    if lower[:1] in ("l", "r") and lower[1:].startswith(_LIMB_WORDS):
        return _SIDES[lower[0]]
    return None


def _name_block(name: str) -> str | None:
    """Block suggested by a bone's name alone: a limb, Torso, or None when the name says nothing."""
    base = _base_name(name)
    lower = base.lower()
    side = _side(base)
    if side is not None:
        if any(word in lower for word in _ARM_WORDS):
            return f"{side} Arm"
        if any(word in lower for word in _LEG_WORDS):
            return f"{side} Leg"
        return None  # a sided bone that is no limb (an eye): its parent decides
    if any(word in lower for word in _TORSO_WORDS):
        return TORSO
    return None


def assign_blocks(bone_names: Sequence[str], parents, *, heads=None) -> dict[str, tuple[str, ...]]:
    """Split a skeleton into the body-part blocks of :data:`BLOCK_NAMES`.

    Parameters
    ----------
    bone_names : sequence of str, (n_bones,)
        Parents before children (as in :class:`~core.motion.Skeleton`).
    parents : (n_bones,) int array_like
        Parent index of each bone, -1 for a root.
    heads : (n_bones, 3) array_like [scene units], optional
        Rest head positions (``skeleton.rest_matrices[:, :3, 3]``). Needed only by the
        hierarchy fallback for names that say nothing.

    Returns
    -------
    dict
        Every name of :data:`BLOCK_NAMES` (in that order) -> tuple of bone names in skeleton
        order; every bone is in exactly one block.

    Raises
    ------
    ValueError
        Bad hierarchy, or no bone name recognised and no ``heads`` to fall back on.

    Notes
    -----
    Per bone, parents first: a root is Torso; a child of a limb bone joins that limb
    (fingers belong to the arm, toes to the leg); otherwise a sided limb name (``lShldr``,
    ``lfemur``, ``LeftUpLeg``, ``UpperArm_L``) names the limb, a torso word (hip, spine,
    neck, head, ...) Torso; a name that says neither takes its block from the hierarchy
    (:func:`_hierarchy_blocks`, when ``heads`` is given), else its parent's block.
    Collars/clavicles/shoulders belong to the arms, hip joints/buttocks to the legs.
    """
    names, parents = _check_hierarchy(bone_names, parents)
    by_name = [_name_block(name) for name in names]
    structural = None
    if heads is not None:
        structural = _hierarchy_blocks(parents, _check_heads(heads, len(names)))
    elif not any(block not in (None, TORSO) for block in by_name) and len(names) > 1:
        raise ValueError(f"assign_blocks: no limb recognised in the bone names {list(names[:6])}...; "
                         "pass heads= (rest head positions) for the hierarchy fallback")
    blocks: list[str] = []
    for bone, parent in enumerate(parents):
        parent_block = blocks[parent] if parent >= 0 else None
        if parent < 0:
            block = TORSO
        elif parent_block != TORSO:
            block = parent_block
        elif by_name[bone] is not None:
            block = by_name[bone]
        elif structural is not None:
            block = structural[bone]
        else:
            block = parent_block
        blocks.append(block)
    return {block: tuple(n for n, b in zip(names, blocks) if b == block) for block in BLOCK_NAMES}


def assign_blocks_for(skeleton: Skeleton) -> dict[str, tuple[str, ...]]:
    """The automatic body-part blocks of ``skeleton``: :func:`assign_blocks` with its rest heads.

    The one partition behind both the experiment's ``blocks="auto"`` and Blender's Assign
    Body Parts, so the bone collections it creates are the blocks an automatic run uses.

    Parameters
    ----------
    skeleton : Skeleton
        Bone names, parents and rest matrices (heads ``rest_matrices[:, :3, 3]`` [scene units]).

    Returns
    -------
    dict
        As :func:`assign_blocks`. On a rig that neither its bone names nor its rest pose
        reveal, every bone is Torso (see :func:`limbs_found`).
    """
    return assign_blocks(skeleton.bone_names, skeleton.parents, heads=skeleton.rest_matrices[:, :3, 3])


def limbs_found(partition: Mapping[str, Sequence[str]]) -> bool:
    """Whether a partition of :func:`assign_blocks` puts any bone into an arm or a leg."""
    return any(bones for block, bones in partition.items() if block != TORSO)


def _check_hierarchy(bone_names, parents) -> tuple[tuple[str, ...], np.ndarray]:
    names = tuple(bone_names)
    parents = np.asarray(parents, dtype=np.intp)
    if parents.shape != (len(names),):
        raise ValueError(f"assign_blocks: parents has shape {parents.shape}, expected ({len(names)},)")
    for index, (name, parent) in enumerate(zip(names, parents)):
        if not -1 <= parent < index:
            raise ValueError(f"assign_blocks: bone '{name}' has parent index {parent}; parents must come first")
    if len(set(names)) != len(names):
        raise ValueError("assign_blocks: bone names are not unique")
    return names, parents


def _check_heads(heads, n_bones: int) -> np.ndarray:
    heads = np.asarray(heads, dtype=np.float64)
    if heads.shape != (n_bones, 3):
        raise ValueError(f"assign_blocks: heads has shape {heads.shape}, expected ({n_bones}, 3)")
    if not np.isfinite(heads).all():
        raise ValueError("assign_blocks: heads contain NaN or inf")
    return heads


def _subtrees(parents: np.ndarray) -> list[list[int]]:
    """Bones of each bone's subtree (itself included)."""
    members = [[bone] for bone in range(parents.size)]
    for bone in range(parents.size - 1, 0, -1):  # children come after parents: fold upwards
        if parents[bone] >= 0:
            members[parents[bone]].extend(members[bone])
    return members


def _hierarchy_blocks(parents: np.ndarray, heads: np.ndarray) -> list[str]:
    """Blocks from the rest pose alone, for names that say nothing.

    From the first root, down its single-child chain to the pelvis (first bone with
    several children): the child with the largest subtree is the spine, "up" points from
    the pelvis to the spine's mean head; the two other children reaching lowest along up
    are the legs. Up the spine chain (towards the highest bone), the side branches reaching
    farthest sideways, one on each side, are the arms. Sides: the lateral axis runs between
    the legs (else the armature X axis) and is oriented to +X, which is the character's
    left in Blender, BVH (CMU, HDM05) and Mixamo rest poses. Everything else is Torso.
    """
    n_bones = parents.size
    blocks = [TORSO] * n_bones
    children = [np.flatnonzero(parents == bone) for bone in range(n_bones)]
    subtree = _subtrees(parents)
    pelvis = int(np.flatnonzero(parents < 0)[0])
    while children[pelvis].size == 1:
        pelvis = int(children[pelvis][0])
    if children[pelvis].size < 2:
        return blocks
    spine = max(children[pelvis], key=lambda c: len(subtree[c]))
    up = _unit(heads[subtree[spine]].mean(axis=0) - heads[pelvis], fallback=(0.0, 0.0, 1.0))
    legs = _legs(children[pelvis], spine, subtree, heads, pelvis, up)
    lateral = _lateral_axis(legs, subtree, heads, up)
    for leg in legs:
        side = "Left" if (heads[subtree[leg]].mean(axis=0) - heads[pelvis]) @ lateral > 0 else "Right"
        for bone in subtree[leg]:
            blocks[bone] = f"{side} Leg"
    for side, arm in _arms(spine, children, subtree, heads, up, lateral).items():
        for bone in subtree[arm]:
            blocks[bone] = f"{side} Arm"
    return blocks


def _unit(vector: np.ndarray, fallback) -> np.ndarray:
    norm = np.linalg.norm(vector)
    return vector / norm if norm > 1e-12 else np.asarray(fallback, dtype=np.float64)


def _legs(candidates, spine, subtree, heads, pelvis, up) -> list[int]:
    """The (up to) two pelvis children, besides the spine, whose subtrees reach lowest below it."""
    reach = {int(c): float(((heads[subtree[c]] - heads[pelvis]) @ up).min()) for c in candidates if c != spine}
    downward = sorted((r, c) for c, r in reach.items() if r < 0)
    return [c for _, c in downward[:2]]


def _lateral_axis(legs, subtree, heads, up) -> np.ndarray:
    if len(legs) == 2:
        between = heads[subtree[legs[0]]].mean(axis=0) - heads[subtree[legs[1]]].mean(axis=0)
    else:
        between = np.array([1.0, 0.0, 0.0])
    lateral = _unit(between - (between @ up) * up, fallback=(1.0, 0.0, 0.0))
    dominant = int(np.argmax(np.abs(lateral)))
    # orient towards +X (the character's left in Blender/BVH/Mixamo); else the dominant axis
    key = lateral[0] if abs(lateral[0]) > 0.3 else lateral[dominant]
    return lateral if key > 0 else -lateral


def _arms(spine, children, subtree, heads, up, lateral) -> dict[str, int]:
    """Side branches of the spine chain reaching farthest to each side (arms)."""
    chain = [int(spine)]
    while children[chain[-1]].size:
        chain.append(int(max(children[chain[-1]], key=lambda c: (heads[subtree[c]] @ up).max())))
    height = float((heads[chain[-1]] - heads[chain[0]]) @ up)
    on_chain = set(chain)
    found: dict[str, tuple[float, int]] = {}
    for bone in chain:
        for child in children[bone]:
            if int(child) in on_chain:
                continue
            offsets = (heads[subtree[child]] - heads[bone]) @ lateral
            for side, reach in (("Left", offsets.max()), ("Right", -offsets.min())):
                # eyes and other small side branches do not reach far enough to be arms
                if reach > 0.2 * abs(height) and reach > found.get(side, (0.0, -1))[0]:
                    found[side] = (float(reach), int(child))
    if len(found) == 2 and found["Left"][1] == found["Right"][1]:
        return {}
    return {side: child for side, (_, child) in found.items()}


def block_channels(motion: Motion, blocks: Mapping[str, Sequence[str]]) -> dict[str, np.ndarray]:
    """Column indices of each block's channels.

    Parameters
    ----------
    motion : Motion
        The clip whose channel order the indices refer to.
    blocks : mapping
        Block name -> bone names, as from :func:`assign_blocks` or the user's own partition
        (e.g. Blender bone collections of any name).

    Returns
    -------
    dict
        Block name -> (n_block_channels,) intp array of column indices, increasing; only
        non-empty blocks, those of :data:`BLOCK_NAMES` first in that order, then the others
        in the given order. Root location channels are the root bone's and so go wherever
        the root is (Torso).

    Raises
    ------
    ValueError
        An empty block name, a bone in two blocks, or a channel whose bone is in no block
        (naming the clip and the channel).
    """
    owner: dict[str, str] = {}
    for block, bones in blocks.items():
        if not isinstance(block, str) or not block:
            raise ValueError(f"block names must be non-empty strings, got {block!r}")
        for bone in bones:
            if bone in owner and owner[bone] != block:
                raise ValueError(f"bone '{bone}' is in blocks '{owner[bone]}' and '{block}'")
            owner[bone] = block
    order = [b for b in BLOCK_NAMES if b in blocks] + [b for b in blocks if b not in BLOCK_NAMES]
    columns: dict[str, list[int]] = {block: [] for block in order}
    for column, channel in enumerate(motion.channels):
        if channel.bone not in owner:
            raise ValueError(f"clip '{motion.name}': channel {channel} belongs to no block")
        columns[owner[channel.bone]].append(column)
    return {block: np.array(cols, dtype=np.intp) for block, cols in columns.items() if cols}
