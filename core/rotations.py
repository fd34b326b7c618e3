"""Rotation representations without singularities: quaternions, rotation vectors, Euler branches.

Euler angles have two solutions per rotation (and 2 pi shifts of each component) and lose a
degree of freedom at gimbal lock, where the middle angle of the order is +-90 deg. Everything
here that averages, compares or identifies rotations works on quaternions (sign-continuous
over time) or on rotation vectors relative to a per-bone reference orientation, and goes back
to Euler angles on a chosen branch only at the end. Quaternions are (w, x, y, z), Blender's
layout; angles are radians; every function is vectorised over leading axes (frames, bones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import continuous_euler, euler_to_matrix, matrix_to_euler
from .motion import ROTATION, Motion

# Blender's default rotation mode: the order assumed for a clip that has no skeleton.
DEFAULT_ORDER = "XYZ"
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


# --- quaternions and matrices ------------------------------------------------------------------

def quaternion_to_matrix(quaternions) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) quaternions (w, x, y, z), normalised first; 0 is identity."""
    q = np.asarray(quaternions, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(norm > 0, q / np.where(norm > 0, norm, 1.0), _IDENTITY)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def matrix_to_quaternion(matrices) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) of (..., 3, 3) rotation matrices (Shepperd's method)."""
    m = np.asarray(matrices, dtype=np.float64)
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    candidates = np.stack([  # 4 * q * q_k for the largest of w, x, y, z (k = 0..3)
        np.stack([1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                  m[..., 1, 0] - m[..., 0, 1]], axis=-1),
        np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + 2 * m[..., 0, 0] - trace,
                  m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], axis=-1),
        np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                  1 + 2 * m[..., 1, 1] - trace, m[..., 1, 2] + m[..., 2, 1]], axis=-1),
        np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                  m[..., 1, 2] + m[..., 2, 1], 1 + 2 * m[..., 2, 2] - trace], axis=-1),
    ], axis=-2)
    diagonal = np.stack([trace, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    best = np.argmax(diagonal, axis=-1)
    q = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def euler_to_quaternion(angles, order: str) -> np.ndarray:
    """(..., 4) unit quaternions of (..., 3) Euler angles [rad] (X, Y, Z components) in ``order``."""
    return matrix_to_quaternion(euler_to_matrix(angles, order))


def axis_angle_to_quaternion(values) -> np.ndarray:
    """(..., 4) quaternions of Blender axis-angle values (angle [rad], x, y, z); a zero axis is Y."""
    values = np.asarray(values, dtype=np.float64)
    angle, axis = values[..., 0], values[..., 1:]
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(norm > 0, axis / np.where(norm > 0, norm, 1.0), [0.0, 1.0, 0.0])
    return np.concatenate([np.cos(angle / 2)[..., None], np.sin(angle / 2)[..., None] * axis], axis=-1)


def quaternion_to_axis_angle(quaternions) -> np.ndarray:
    """(..., 4) Blender axis-angle values (angle [rad], x, y, z) of unit quaternions; identity gives axis Y."""
    q = np.asarray(quaternions, dtype=np.float64)
    vector = q[..., 1:]
    norm = np.linalg.norm(vector, axis=-1)
    angle = 2.0 * np.arctan2(norm, q[..., 0])
    axis = np.where(norm[..., None] > 1e-12, vector / np.where(norm > 1e-12, norm, 1.0)[..., None],
                    [0.0, 1.0, 0.0])
    return np.concatenate([angle[..., None], axis], axis=-1)


def quaternion_multiply(p, q) -> np.ndarray:
    """(..., 4) Hamilton product ``p q`` (rotation q applied first, then p), broadcast."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def quaternion_conjugate(q) -> np.ndarray:
    """(..., 4) the inverse rotation of unit quaternions."""
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def continuous_quaternions(quaternions) -> np.ndarray:
    """Quaternions with signs flipped so neighbouring frames lie in one hemisphere.

    Parameters
    ----------
    quaternions : (n_frames, ..., 4) array_like
        Unit quaternions; frames on axis 0 (further axes, e.g. bones, are independent).

    Returns
    -------
    (n_frames, ..., 4) float64 array
        The same rotations; ``w >= 0`` at frame 0 and ``q[t] . q[t-1] >= 0`` for every t.
    """
    q = np.asarray(quaternions, dtype=np.float64)
    flips = np.ones(q.shape[:-1])
    flips[0] = np.where(q[0, ..., 0] < 0, -1.0, 1.0)
    flips[1:] = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0, -1.0, 1.0)
    return q * np.cumprod(flips, axis=0)[..., None]


# --- rotation vectors (log / exp maps) ----------------------------------------------------------

def quaternion_log(quaternions) -> np.ndarray:
    """(..., 3) rotation vectors [rad] (axis times angle, angle in [0, pi]) of unit quaternions.

    ``q`` and ``-q`` give the same vector: the shorter of the two rotations is taken.
    """
    q = np.asarray(quaternions, dtype=np.float64)
    q = np.where(q[..., :1] < 0, -q, q)
    vector = q[..., 1:]
    norm = np.linalg.norm(vector, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(norm, q[..., :1])
    # angle / norm -> 2 / w as norm -> 0 (w -> 1): no division by a vanishing norm
    scale = np.where(norm > 1e-12, angle / np.where(norm > 1e-12, norm, 1.0), 2.0 / q[..., :1])
    return vector * scale


def quaternion_exp(rotation_vectors) -> np.ndarray:
    """(..., 4) unit quaternions of (..., 3) rotation vectors [rad]; inverse of :func:`quaternion_log`."""
    r = np.asarray(rotation_vectors, dtype=np.float64)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(angle / 2) / angle, with its series 1/2 - angle**2 / 48 near 0
    scale = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5 - angle ** 2 / 48.0)
    return np.concatenate([np.cos(half), r * scale], axis=-1)


def mean_orientation(quaternions, axis: int = 0) -> np.ndarray:
    """Chordal L2 mean rotation of unit quaternions along ``axis`` (sign-independent).

    Parameters
    ----------
    quaternions : (..., 4) array_like
    axis : int
        The axis averaged over (frames); the other leading axes (bones) stay.

    Returns
    -------
    (..., 4) float64 array with ``axis`` removed; ``w >= 0``.

    Notes
    -----
    The eigenvector of the largest eigenvalue of ``sum q q^T`` (Markley et al. 2007,
    "Averaging quaternions"): it does not depend on the sign of any ``q``.
    """
    q = np.moveaxis(np.asarray(quaternions, dtype=np.float64), axis, 0)
    scatter = np.einsum("n...i,n...j->...ij", q, q)
    _, vectors = np.linalg.eigh(scatter)
    mean = vectors[..., :, -1]
    return np.where(mean[..., :1] < 0, -mean, mean)


def relative_rotation_vectors(quaternions, reference) -> np.ndarray:
    """(..., 3) rotation vectors [rad] of ``reference^-1 q``: each rotation seen from ``reference``.

    Relative to an orientation near the data (e.g. :func:`mean_orientation`), the log map stays
    far from its singularity at pi, and equivalent Euler triples give identical vectors.
    """
    return quaternion_log(quaternion_multiply(quaternion_conjugate(reference), quaternions))


def from_relative_rotation_vectors(rotation_vectors, reference) -> np.ndarray:
    """(..., 4) unit quaternions ``reference exp(v)``; inverse of :func:`relative_rotation_vectors`."""
    return quaternion_multiply(reference, quaternion_exp(rotation_vectors))


def geodesic_angle(p, q) -> np.ndarray:
    """(...) angle [rad] in [0, pi] of the rotation taking unit quaternion ``p`` to ``q`` (sign-free)."""
    relative = quaternion_multiply(quaternion_conjugate(p), q)
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., 1:], axis=-1), np.abs(relative[..., 0]))


# --- back to Euler angles on a chosen branch ---------------------------------------------------

def _other_solution(angles: np.ndarray, order: str) -> np.ndarray:
    """(..., 3) the second Euler solution (a + pi, pi - b, c + pi) of (..., 3) angles in ``order``."""
    first, middle, last = (_AXIS_INDEX[axis] for axis in order)
    other = angles.copy()
    other[..., first] += np.pi
    other[..., middle] = np.pi - other[..., middle]
    other[..., last] += np.pi
    return other


def _shifted_towards(angles: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``angles`` with each component moved by whole turns to within pi of ``reference``."""
    return angles + 2.0 * np.pi * np.round((reference - angles) / (2.0 * np.pi))


def euler_nearest(matrices, reference_euler, order: str) -> np.ndarray:
    """Per frame, the Euler triple of a rotation nearest a reference triple.

    Parameters
    ----------
    matrices : (..., 3, 3) array_like
        Rotations.
    reference_euler : (..., 3) array_like [rad]
        Reference angles (X, Y, Z components), broadcast against ``matrices``; e.g. the
        target clip's own frame, so that the result lies on the clip's branch.
    order : str
        Euler order of the result and of the reference.

    Returns
    -------
    (..., 3) float64 array [rad]
        Of both solutions (a, b, c) and (a + pi, pi - b, c + pi), each component shifted
        by whole turns towards the reference, the one at the smaller Euclidean distance.
        Exactly at gimbal lock only one split of the coupled angles is considered.
    """
    reference = np.asarray(reference_euler, dtype=np.float64)
    principal = matrix_to_euler(matrices, order)
    candidates = [_shifted_towards(solution, reference) for solution in (principal, _other_solution(principal, order))]
    distances = [np.sum((candidate - reference) ** 2, axis=-1) for candidate in candidates]
    return np.where((distances[1] < distances[0])[..., None], candidates[1], candidates[0])


def euler_continuous(matrices, order: str, start=None) -> np.ndarray:
    """(n_frames, 3) Euler angles [rad] of (n_frames, 3, 3) rotations, each frame nearest the previous one.

    The vectorised counterpart of mathutils' ``Euler.make_compatible`` chained over frames
    (:func:`core.kinematics.continuous_euler`); frame 0 is nearest ``start`` (3,) [rad] if given,
    else the principal solution.
    """
    angles = matrix_to_euler(matrices, order)
    if start is not None:
        angles[0] = euler_nearest(np.asarray(matrices)[0], start, order)
    return continuous_euler(angles, order)


# --- the rotation channels of a clip -----------------------------------------------------------

@dataclass(frozen=True, eq=False)
class EulerLayout:
    """Where each bone's Euler channels are in a clip's value columns.

    Attributes
    ----------
    bones : tuple of str, (n_bones,)
        Bones with all three rotation_euler components, in channel order.
    orders : tuple of str, (n_bones,)
        Their Euler orders (from the skeleton; :data:`DEFAULT_ORDER` without one).
    columns : (n_bones, 3) int array
        Column of each bone's X, Y, Z rotation channel.
    partial : (n_partial,) int array
        Rotation columns of bones with fewer than three components: they have no
        rotation of their own to convert and stay Euler values.
    """

    bones: tuple
    orders: tuple
    columns: np.ndarray
    partial: np.ndarray

    @classmethod
    def of(cls, motion: Motion) -> "EulerLayout":
        by_bone: dict[str, dict[int, int]] = {}
        for column, channel in enumerate(motion.channels):
            if channel.property == ROTATION:
                by_bone.setdefault(channel.bone, {})[channel.index] = column
        full = [bone for bone, axes in by_bone.items() if len(axes) == 3]
        skeleton = motion.skeleton
        orders = tuple(skeleton.rotation_orders[skeleton.bone_index(bone)]
                       if skeleton is not None and bone in skeleton.bone_names else DEFAULT_ORDER for bone in full)
        columns = np.array([[by_bone[bone][axis] for axis in range(3)] for bone in full], dtype=np.intp)
        partial = [column for bone, axes in by_bone.items() if len(axes) < 3 for column in axes.values()]
        return cls(tuple(full), orders, columns.reshape(len(full), 3), np.array(sorted(partial), dtype=np.intp))

    @property
    def n_bones(self) -> int:
        return len(self.bones)

    def quaternions(self, values: np.ndarray) -> np.ndarray:
        """(n_frames, n_bones, 4) quaternions of (n_frames, n_channels) values (rotations [rad])."""
        eulers = np.asarray(values, dtype=np.float64)[:, self.columns]
        quaternions = np.empty(eulers.shape[:2] + (4,))
        for order in set(self.orders):  # one conversion per Euler order, not per bone
            bones = np.array([o == order for o in self.orders])
            quaternions[:, bones] = euler_to_quaternion(eulers[:, bones], order)
        return quaternions

    def matrices_to_eulers(self, matrices: np.ndarray, reference: np.ndarray | None) -> np.ndarray:
        """(n_frames, n_bones, 3) Euler angles [rad] of (n_frames, n_bones, 3, 3) rotations.

        Nearest ``reference`` (n_frames, n_bones, 3) [rad] frame by frame, or continuous over
        frames when there is no reference.
        """
        eulers = np.empty(matrices.shape[:3])
        for bone, order in enumerate(self.orders):
            eulers[:, bone] = (euler_continuous(matrices[:, bone], order) if reference is None
                               else euler_nearest(matrices[:, bone], reference[:, bone], order))
        return eulers

    def require_full(self, motion: Motion) -> None:
        """ValueError naming the first bone whose rotation has fewer than three Euler channels."""
        if self.partial.size:
            bone = motion.channels[self.partial[0]].bone
            raise ValueError(f"clip '{motion.name}': bone '{bone}' has fewer than 3 rotation_euler channels; "
                             "rotation vectors need all three")


def to_rotation_vector_values(values, layout: EulerLayout, reference) -> np.ndarray:
    """Clip values with every full Euler triple replaced by its rotation vector relative to ``reference``.

    Parameters
    ----------
    values : (n_frames, n_channels) array_like
        Rotations [rad] (Euler), other channels in their units.
    layout : EulerLayout
    reference : (n_bones, 4) array_like
        Per-bone reference orientation (e.g. the group's :func:`mean_orientation`).

    Returns
    -------
    (n_frames, n_channels) float64 array
        Column (bone, rotation_euler, i) holds component i [rad] of the bone's rotation vector
        ``log(reference^-1 q)``; partial-triple rotations and other channels are unchanged.
    """
    out = np.array(values, dtype=np.float64)
    if layout.n_bones:
        out[:, layout.columns] = relative_rotation_vectors(layout.quaternions(out), reference)
    return out


def from_rotation_vector_values(values, layout: EulerLayout, reference, branch=None) -> np.ndarray:
    """Inverse of :func:`to_rotation_vector_values`: rotation-vector columns back to Euler angles [rad].

    ``branch`` (n_frames, n_channels) [rad], e.g. the clip itself, gives per frame the Euler
    triple to be nearest; without it the angles are continuous over frames.
    """
    out = np.array(values, dtype=np.float64)
    if layout.n_bones:
        matrices = quaternion_to_matrix(from_relative_rotation_vectors(out[:, layout.columns], reference))
        near = None if branch is None else np.asarray(branch, dtype=np.float64)[:, layout.columns]
        out[:, layout.columns] = layout.matrices_to_eulers(matrices, near)
    return out


@dataclass(frozen=True, eq=False)
class RotationVectorChart:
    """A clip's rotations as rotation vectors relative to a per-bone reference orientation.

    Attributes
    ----------
    layout : EulerLayout
        Every rotated bone must have all three Euler channels.
    reference : (n_bones, 4) float array
        Reference orientation of each bone of ``layout`` (e.g. the group's mean orientation).
    """

    layout: EulerLayout
    reference: np.ndarray

    def to_rotation_vectors(self, values) -> np.ndarray:
        """(n_frames, n_channels) values, Euler [rad] -> rotation vectors [rad] in the same columns."""
        return to_rotation_vector_values(values, self.layout, self.reference)

    def to_euler(self, values, branch=None) -> np.ndarray:
        """(n_frames, n_channels) values, rotation vectors [rad] -> Euler [rad], nearest ``branch`` or continuous."""
        return from_rotation_vector_values(values, self.layout, self.reference, branch)
