"""Reference forward kinematics of an AMC motion by the Acclaim definition (``L = C M C^-1``).

See the conventions in :mod:`core.acclaim`; :mod:`core.acclaim.rest` builds the Blender
armature whose pose channels reproduce these joint positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import euler_to_matrix
from .amc import AmcMotion
from .asf import ROOT, ROTATION_DOFS, TRANSLATION_DOFS, AsfSkeleton

METRES_PER_INCH = 0.0254


@dataclass(frozen=True, eq=False)
class AcclaimPose:
    """Forward kinematics of an AMC motion, per frame and joint (joint 0 = root).

    Attributes
    ----------
    joint_names : tuple of str, (n_joints,)
    parents : (n_joints,) int array, -1 for the root
    starts : (n_frames, n_joints, 3) float array [scaled length units]
        Where each joint's bone starts (the root: its position).
    ends : (n_frames, n_joints, 3) float array
        Where each bone ends (the root: equal to its start).
    rotations : (n_frames, n_joints, 3, 3) float array
        Global rotation ``W`` of each joint relative to the rest pose (identity at rest).
    """

    joint_names: tuple[str, ...]
    parents: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    rotations: np.ndarray


def metres_per_unit(skeleton: AsfSkeleton) -> float:
    """Metres per ASF length unit: one unit is ``1 / units.length`` inch (HDM05, CMU: 0.45 -> 0.05644 m)."""
    return METRES_PER_INCH / skeleton.units.length


def axis_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """C: (3, 3) rotation of Euler ``angles`` [rad] (about X, Y, Z) in ``order`` (Blender semantics)."""
    return euler_to_matrix(angles, order)


def _dof_rotation(values: np.ndarray, dof: tuple[str, ...]) -> np.ndarray:
    """M: (n_frames, 3, 3) rotation of a joint's dof values, applied in dof order."""
    angles = np.zeros((values.shape[0], 3))
    letters = ""
    for column, name in enumerate(dof):
        if name in ROTATION_DOFS:
            angles[:, ROTATION_DOFS.index(name)] = values[:, column]
            letters += name[1].upper()
    return euler_to_matrix(angles, complete_order(letters))


def complete_order(letters: str) -> str:
    """A Blender Euler order starting with ``letters`` (the applied axes), the others after in XYZ order."""
    return letters + "".join(axis for axis in "XYZ" if axis not in letters)


def dof_vector(values: np.ndarray, dof: tuple[str, ...], names: tuple[str, ...]) -> np.ndarray:
    """(n_frames, len(names)) the columns of ``names`` among a joint's dof values (0 where absent)."""
    out = np.zeros((values.shape[0], len(names)))
    for column, name in enumerate(dof):
        if name in names:
            out[:, names.index(name)] = values[:, column]
    return out


def _check_motion(skeleton: AsfSkeleton, motion: AmcMotion) -> None:
    for name in skeleton.joint_names:
        width = len(skeleton.dof_of(name))
        array = motion.values.get(name)
        if array is None or array.shape != (motion.n_frames, width):
            raise ValueError(f"AMC motion '{motion.source}' does not fit ASF skeleton '{skeleton.source}': "
                             f"joint '{name}' needs {width} values per frame")


def local_rotations(skeleton: AsfSkeleton, motion: AmcMotion) -> np.ndarray:
    """(n_frames, n_joints, 3, 3) ``L = C M C^-1`` of every joint, in the global rest frame."""
    _check_motion(skeleton, motion)
    out = np.empty((motion.n_frames, len(skeleton.joint_names), 3, 3))
    root = skeleton.root
    frames = [(root.orientation, root.axis_order, root.order, ROOT)]
    frames += [(bone.axis, bone.axis_order, bone.dof, bone.name) for bone in skeleton.bones]
    for joint, (axis, axis_order, dof, name) in enumerate(frames):
        c = axis_matrix(axis, axis_order)
        out[:, joint] = c @ _dof_rotation(motion.values[name], dof) @ c.T
    return out


def forward_kinematics(skeleton: AsfSkeleton, motion: AmcMotion, *, scale: float = 1.0) -> AcclaimPose:
    """Joint placements of every frame by the Acclaim definition (module docstring, "Conventions").

    Parameters
    ----------
    skeleton : AsfSkeleton
    motion : AmcMotion
        Parsed with ``skeleton``.
    scale : float
        Multiplies every length; ``metres_per_unit(skeleton)`` gives metres.

    Returns
    -------
    AcclaimPose
        ``starts``/``ends`` (n_frames, n_joints, 3) [ASF units * scale], ``rotations``
        (n_frames, n_joints, 3, 3); joint 0 is the root, joint 1 + i is ``skeleton.bones[i]``.
    """
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale}")
    rotations = local_rotations(skeleton, motion)
    n_frames, n_joints = motion.n_frames, len(skeleton.joint_names)
    starts = np.empty((n_frames, n_joints, 3))
    ends = np.empty((n_frames, n_joints, 3))
    root = skeleton.root
    translation = dof_vector(motion.values[ROOT], root.order, TRANSLATION_DOFS)
    starts[:, 0] = ends[:, 0] = scale * (root.position + translation)
    for index, bone in enumerate(skeleton.bones):
        joint, parent = index + 1, bone.parent + 1
        values = motion.values[bone.name]
        parent_rotation = rotations[:, parent].copy()
        rotations[:, joint] = parent_rotation @ rotations[:, joint]
        start = ends[:, parent]
        if bone.translation_dofs:
            c = axis_matrix(bone.axis, bone.axis_order)
            offset = dof_vector(values, bone.dof, TRANSLATION_DOFS) @ c.T
            start = start + scale * np.einsum("fij,fj->fi", parent_rotation, offset)
        length = bone.length + (dof_vector(values, bone.dof, ("l",))[:, 0] if "l" in bone.dof else 0.0)
        starts[:, joint] = start
        ends[:, joint] = start + scale * np.einsum("fij,j->fi", rotations[:, joint], bone.direction) \
            * np.reshape(length, (-1, 1))
    return AcclaimPose(joint_names=skeleton.joint_names, parents=skeleton.joint_parents,
                       starts=starts, ends=ends, rotations=rotations)


def joint_positions(skeleton: AsfSkeleton, motion: AmcMotion, *, scale: float = 1.0) -> np.ndarray:
    """(n_frames, n_joints, 3) where each joint's bone starts (joint 0: root); see :func:`forward_kinematics`."""
    return forward_kinematics(skeleton, motion, scale=scale).starts
