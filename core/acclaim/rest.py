"""Blender rest conversion: the armature of an ASF skeleton and an AMC motion as its pose channels."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..kinematics import continuous_euler, matrix_to_euler
from ..motion import EULER_ORDERS, LOCATION, ROTATION, Channel, Motion, Skeleton
from .amc import AmcMotion
from .asf import ROOT, ROTATION_DOFS, TRANSLATION_DOFS, AsfSkeleton
from .reference import axis_matrix, complete_order, dof_vector, local_rotations

_ROOT_TAIL_FRACTION = 0.5  # root tail length, as a fraction of the mean bone length
_MIN_BONE_LENGTH = 1e-4  # fraction of the mean bone length below which a bone gets a small tail


@dataclass(frozen=True, eq=False)
class AcclaimRest:
    """A Blender armature for an ASF skeleton: bone ``"root"`` then the ASF bones.

    Attributes
    ----------
    skeleton : Skeleton
        Bone names, parents and armature-space rest matrices (Y axis head -> tail, roll as
        in :func:`armature_rest`), with the rotation orders the pose channels use.
    tails : (n_bones, 3) float array [scaled length units]
    connected : (n_bones,) bool array
        The bone's head is its parent's tail and it has no translation dof.
    """

    skeleton: Skeleton
    tails: np.ndarray
    connected: np.ndarray


# Blender bone axes (X, Y, Z) as signed axes of the ASF frame C, by which C axis lies nearest the
# bone direction (index, sign): the nearest becomes Y; the relabelling is a proper rotation and
# keeps Blender X on a positive C axis.
_RELABEL = {
    (0, 1): ((2, 0, 1), (1, 1, 1)), (0, -1): ((2, 0, 1), (1, -1, -1)),
    (1, 1): ((0, 1, 2), (1, 1, 1)), (1, -1): ((0, 1, 2), (1, -1, -1)),
    (2, 1): ((1, 2, 0), (1, 1, 1)), (2, -1): ((1, 2, 0), (1, -1, -1)),
}


def _rest_frame(c: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    """(F, axes): a bone's rest rotation (Y along ``direction``) and which C axis each of its X, Y, Z labels."""
    norm = np.linalg.norm(direction)
    if norm == 0.0:
        return c.copy(), (0, 1, 2)
    y = direction / norm
    dots = c.T @ y
    nearest = int(np.argmax(np.abs(dots)))
    axes, signs = _RELABEL[(nearest, 1 if dots[nearest] > 0 else -1)]
    frame = c[:, list(axes)] * np.array(signs, dtype=np.float64)
    return _rotation_between(frame[:, 1], y) @ frame, axes


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``u`` to unit vector ``v`` (|angle| < 90 degrees here)."""
    axis = np.cross(u, v)
    cos = float(np.dot(u, v))
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + cos)


def _native_order(dof: tuple[str, ...], axes: tuple[int, ...]) -> str:
    """Blender Euler order of a bone whose X, Y, Z label C axes ``axes``: its rotation dofs, relabelled."""
    letters = "".join("XYZ"[axes.index(ROTATION_DOFS.index(d))] for d in dof if d in ROTATION_DOFS)
    return complete_order(letters)


def _check_rotation_order(rotation_order: str | None) -> None:
    if rotation_order is not None and rotation_order not in EULER_ORDERS:
        raise ValueError(f"rotation_order {rotation_order!r} is not None (native) or one of {EULER_ORDERS}")


def armature_rest(skeleton: AsfSkeleton, *, scale: float = 1.0, rotation_order: str | None = None) -> AcclaimRest:
    """The Blender armature of an ASF skeleton: bone ``"root"``, then one bone per ASF bone.

    Parameters
    ----------
    skeleton : AsfSkeleton
    scale : float
        Multiplies every length (``metres_per_unit(skeleton)`` for metres).
    rotation_order : str, optional
        Euler order of every bone's pose rotation; None: each bone's native order (below).

    Returns
    -------
    AcclaimRest
        Armature space = the ASF global frame (Y up), scaled.

    Notes
    -----
    * A bone's head is its start and its tail its end in the rest pose; a bone shorter
      than 1e-4 of the mean bone length gets a tail of that length along its rest Y axis.
    * The root bone starts at ``position``, its rest rotation is the root's ``orientation``
      frame C, and its tail lies along C's Y axis, half the mean bone length away.
    * Rest rotation (roll) of a bone: the ASF frame C with its axes relabelled so that the
      axis nearest the bone direction (+-) becomes Blender's Y (a proper signed permutation,
      Blender X on a positive C axis), then tilted by the smallest rotation that puts Y
      exactly on the direction. When the direction lies along a C axis (as in CMU and
      HDM05 files), ``inv(rest) L rest`` is the dof rotation M with relabelled axes, so the
      native order (the dof letters relabelled, missing axes after) keys each dof in one
      channel (up to sign) and the other channels stay 0.
    """
    _check_rotation_order(rotation_order)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale}")
    lengths = np.array([bone.length * np.linalg.norm(bone.direction) for bone in skeleton.bones])
    mean_length = scale * (lengths[lengths > 0].mean() if (lengths > 0).any() else 1.0)
    root = skeleton.root
    c_root = axis_matrix(root.orientation, root.axis_order)
    n_bones = 1 + len(skeleton.bones)
    rest = np.tile(np.eye(4), (n_bones, 1, 1))
    tails = np.empty((n_bones, 3))
    rest[0, :3, :3] = c_root
    rest[0, :3, 3] = scale * root.position
    tails[0] = rest[0, :3, 3] + c_root[:, 1] * _ROOT_TAIL_FRACTION * mean_length
    ends = np.empty((n_bones, 3))
    ends[0] = rest[0, :3, 3]
    orders = [complete_order("".join(d[1].upper() for d in root.order if d in ROTATION_DOFS))]
    connected = np.zeros(n_bones, dtype=bool)
    for index, bone in enumerate(skeleton.bones):
        joint, parent = index + 1, bone.parent + 1
        frame, axes = _rest_frame(axis_matrix(bone.axis, bone.axis_order), bone.direction)
        head = ends[parent]
        ends[joint] = head + scale * bone.length * bone.direction
        rest[joint, :3, :3], rest[joint, :3, 3] = frame, head
        too_short = np.linalg.norm(ends[joint] - head) < _MIN_BONE_LENGTH * mean_length
        tails[joint] = head + frame[:, 1] * _MIN_BONE_LENGTH * mean_length if too_short else ends[joint]
        orders.append(_native_order(bone.dof, axes))
        connected[joint] = parent > 0 and not bone.translation_dofs and np.array_equal(head, tails[parent])
    if rotation_order is not None:
        orders = [rotation_order] * n_bones
    parents = np.array([-1] + [bone.parent + 1 for bone in skeleton.bones], dtype=np.intp)
    return AcclaimRest(skeleton=Skeleton(skeleton.joint_names, parents, rest, tuple(orders)),
                       tails=tails, connected=connected)


def to_motion(skeleton: AsfSkeleton, motion: AmcMotion, *, scale: float = 1.0, rotation_order: str | None = None,
              name: str | None = None, fps: float = 120.0, frame_start: int = 1,
              rest: AcclaimRest | None = None) -> Motion:
    """The AMC motion as pose channels of the :func:`armature_rest` armature.

    Parameters
    ----------
    skeleton, motion : AsfSkeleton, AmcMotion
    scale : float
        Multiplies every length, as in :func:`armature_rest`.
    rotation_order : str, optional
        Euler order of every bone; None: native per bone. Ignored when ``rest`` is given.
    name : str, optional
        Clip name (default: the AMC file name without extension).
    fps : float
        Frame rate [Hz]; AMC files do not store it (CMU and HDM05: 120).
    frame_start : int
        First frame of the clip.
    rest : AcclaimRest, optional
        The armature to pose (default ``armature_rest(skeleton, scale=scale, rotation_order=...)``).

    Returns
    -------
    Motion
        With ``rest.skeleton``. Channels: root location (when the root has translation
        dofs) and rotation, then per bone its location (translation dofs) and rotation
        (rotation dofs), Euler [rad] in the bone's order, continuous over time. Bones
        without such dofs have no channels. Their Motion forward kinematics
        (``core.kinematics.joint_positions``) reproduces :func:`joint_positions`.

    Raises
    ------
    ValueError
        A motion that does not fit the skeleton, or a bone with a non-zero ``l`` (stretch) dof,
        which pose location and rotation cannot express.

    Notes
    -----
    With F the rest rotation of a bone and L its ASF rotation ``C M C^-1``, the pose
    rotation is ``inv(F) L F`` (as Blender's BVH importer does): then the bone's
    armature-space rotation is ``W_asf F``. Translations t (in the ASF frame for the root,
    in the bone's C frame otherwise) become pose locations ``inv(F) t`` (``inv(F) C t``).
    """
    if rest is None:
        rest = armature_rest(skeleton, scale=scale, rotation_order=rotation_order)
    local = local_rotations(skeleton, motion)
    frames_rest = rest.skeleton.rest_matrices[:, :3, :3]
    columns, channels = [], []
    joints = [(ROOT, skeleton.root.order, np.eye(3))]
    joints += [(bone.name, bone.dof, axis_matrix(bone.axis, bone.axis_order)) for bone in skeleton.bones]
    for joint, (joint_name, dof, c) in enumerate(joints):
        values = motion.values[joint_name]
        if "l" in dof and np.any(dof_vector(values, dof, ("l",))):
            raise ValueError(f"AMC file '{motion.source}': bone '{joint_name}' stretches (dof l), "
                             f"which an armature pose cannot express")
        f = frames_rest[joint]
        if any(d in TRANSLATION_DOFS for d in dof):
            translation = scale * dof_vector(values, dof, TRANSLATION_DOFS) @ c.T
            columns.append(translation @ f)  # rows: inv(F) t = F^T t
            channels += [Channel(joint_name, LOCATION, i) for i in range(3)]
        if any(d in ROTATION_DOFS for d in dof):
            order = rest.skeleton.rotation_orders[joint]
            pose = f.T @ local[:, joint] @ f
            columns.append(continuous_euler(matrix_to_euler(pose, order), order))
            channels += [Channel(joint_name, ROTATION, i) for i in range(3)]
    if name is None:
        name = os.path.splitext(os.path.basename(motion.source))[0]
    values = np.concatenate(columns, axis=1) if columns else np.zeros((motion.n_frames, 0))
    metadata = {"asf": skeleton.source, "amc": motion.source, "amc_first_frame": int(motion.frames[0]),
                "scale": scale}
    return Motion(name=name, values=values, channels=tuple(channels), fps=fps, skeleton=rest.skeleton,
                  frame_start=frame_start, metadata=metadata)
