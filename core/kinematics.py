"""Forward kinematics of a Motion's skeleton, Euler conversions, and the paper's pose distance."""

from __future__ import annotations

import numpy as np

from .motion import EULER_ORDERS, LOCATION, ROTATION, Motion

_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def _check_order(order: str) -> str:
    if order not in EULER_ORDERS:
        raise ValueError(f"unknown Euler order {order!r}; choose from {EULER_ORDERS}")
    return order


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) right-handed rotation by ``angle`` [rad] about coordinate axis 0, 1 or 2."""
    c, s = np.cos(angle), np.sin(angle)
    matrix = np.zeros(angle.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    matrix[..., axis, axis] = 1.0
    matrix[..., i, i] = c
    matrix[..., j, j] = c
    matrix[..., i, j] = -s
    matrix[..., j, i] = s
    return matrix


def euler_to_matrix(angles, order: str = "XYZ") -> np.ndarray:
    """Rotation matrices from Euler angles, Blender semantics.

    Parameters
    ----------
    angles : (..., 3) array_like [rad]
        Angles about X, Y and Z (Blender's ``rotation_euler`` components), whatever the order.
    order : str
        One of ``EULER_ORDERS``. ``"XYZ"`` means R = Rz @ Ry @ Rx: X is applied first.

    Returns
    -------
    (..., 3, 3) float64 array
    """
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1:] != (3,):
        raise ValueError(f"Euler angles have shape {angles.shape}, expected (..., 3)")
    first, second, third = (_AXIS_INDEX[a] for a in _check_order(order))
    return (_axis_rotation(third, angles[..., third])
            @ _axis_rotation(second, angles[..., second])
            @ _axis_rotation(first, angles[..., first]))


def matrix_to_euler(matrices, order: str = "XYZ") -> np.ndarray:
    """Euler angles [rad] (X, Y, Z components) of rotation matrices; inverse of :func:`euler_to_matrix`.

    Parameters
    ----------
    matrices : (..., 3, 3) array_like
        Rotation matrices (orthonormal, determinant 1).
    order : str
        One of ``EULER_ORDERS`` (Blender semantics).

    Returns
    -------
    (..., 3) float64 array [rad]
        The middle angle of the order lies in [-pi/2, pi/2], the others in (-pi, pi].

    Notes
    -----
    With R = R_k(c) R_j(b) R_i(a) (i applied first) and sign = +1 for the cyclic orders
    XYZ, YZX, ZXY (-1 otherwise): b = asin(-sign R[k, i]), a = atan2(sign R[k, j], R[k, k]),
    c = atan2(sign R[j, i], R[i, i]). At gimbal lock (cos b = 0) only a - sign c (or a + c)
    is defined; c is set to 0 and a carries the whole rotation.
    """
    matrices = np.asarray(matrices, dtype=np.float64)
    if matrices.shape[-2:] != (3, 3):
        raise ValueError(f"matrices have shape {matrices.shape}, expected (..., 3, 3)")
    i, j, k = (_AXIS_INDEX[a] for a in _check_order(order))
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sin_b = np.clip(-sign * matrices[..., k, i], -1.0, 1.0)
    cos_b = np.hypot(matrices[..., i, i], matrices[..., j, i])
    locked = cos_b < 1e-9
    b = np.arctan2(sin_b, cos_b)
    a = np.where(locked, np.arctan2(-sign * matrices[..., j, k], matrices[..., j, j]),
                 np.arctan2(sign * matrices[..., k, j], matrices[..., k, k]))
    c = np.where(locked, 0.0, np.arctan2(sign * matrices[..., j, i], matrices[..., i, i]))
    angles = np.empty(matrices.shape[:-2] + (3,))
    angles[..., i], angles[..., j], angles[..., k] = a, b, c
    return angles


def continuous_euler(angles, order: str) -> np.ndarray:
    """Euler angles [rad] made continuous over time: the same rotations, without 2 pi wraps or branch jumps.

    Parameters
    ----------
    angles : (n_frames, 3) array_like [rad]
        Angles about X, Y and Z in ``order`` (e.g. :func:`matrix_to_euler`'s principal ones).
    order : str
        One of ``EULER_ORDERS``.

    Returns
    -------
    (n_frames, 3) float64 array [rad]
        Frame for frame the same rotation as ``angles``; the input is not modified.

    Notes
    -----
    Each frame takes whichever of the two equivalent solutions, (a, b, c) or
    (a + pi, pi - b, c + pi) (a, b, c: first, middle, last axis of ``order``), continues
    the branch of frame 0; then every component is unwrapped. The branch switches at a
    frame where the principal solution lies nearer the previous frame's other solution
    than its principal one (distances of angle differences wrapped to [-pi, pi)), which
    is the frame-by-frame choice of the nearer solution, computed without a loop.
    """
    angles = np.asarray(angles, dtype=np.float64)
    first, middle, last = (_AXIS_INDEX[axis] for axis in _check_order(order))
    other = angles.copy()
    other[:, first] += np.pi
    other[:, middle] = np.pi - other[:, middle]
    other[:, last] += np.pi
    if angles.shape[0] > 1:
        stay = _wrapped_distance(angles[1:], angles[:-1])
        cross = _wrapped_distance(angles[1:], other[:-1])
        parity = np.concatenate([[0], np.cumsum(cross < stay)]) % 2
        angles = np.where(parity[:, None] == 1, other, angles)
    return np.unwrap(angles, axis=0)


def _wrapped_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Norm over the last axis of ``a - b`` with every component wrapped to [-pi, pi) [rad]."""
    difference = np.mod(a - b + np.pi, 2.0 * np.pi) - np.pi
    return np.linalg.norm(difference, axis=-1)


def _bone_channels(motion: Motion, property_name: str) -> np.ndarray:
    """(n_frames, n_bones, 3) values of one channel property per bone; absent channels are 0."""
    skeleton = motion.skeleton
    out = np.zeros((motion.n_frames, skeleton.n_bones, 3))
    lookup = {name: index for index, name in enumerate(skeleton.bone_names)}
    for column, channel in enumerate(motion.channels):
        if channel.property != property_name:
            continue
        if channel.bone not in lookup:
            raise ValueError(f"clip '{motion.name}': channel {channel} names a bone not in the skeleton")
        out[:, lookup[channel.bone], channel.index] = motion.values[:, column]
    return out


def _require_skeleton(motion: Motion) -> None:
    if not isinstance(motion, Motion):
        raise ValueError(f"{motion!r} is not a Motion")
    if motion.skeleton is None:
        raise ValueError(f"clip '{motion.name}' has no skeleton; forward kinematics (pose distance) needs one")


def joint_positions(motion: Motion) -> np.ndarray:
    """Armature-space bone heads per frame by forward kinematics.

    Parameters
    ----------
    motion : Motion
        A clip with a skeleton. Bones without channels keep their rest local transform;
        missing location components are 0, missing rotation components 0 rad.

    Returns
    -------
    (n_frames, n_bones, 3) float64 array [scene units]
        Heads only: a :class:`~core.motion.Skeleton` stores no tails (BVH End Sites).

    Raises
    ------
    ValueError
        If the clip has no skeleton or a channel names a bone the skeleton lacks.

    Notes
    -----
    ``W[b] = W[p] @ inv(rest[p]) @ rest[b] @ T(location[b]) @ R(euler[b])``
    (the Skeleton docstring), evaluated for all frames at once, one bone at a time.
    """
    return bone_transforms(motion)[0]


def bone_transforms(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pose_transforms` of a clip's own channels: heads (n_frames, n_bones, 3) [scene units]
    and armature-space rotations (n_frames, n_bones, 3, 3). Raises ValueError as :func:`joint_positions`."""
    _require_skeleton(motion)
    return pose_transforms(motion.skeleton, _bone_channels(motion, LOCATION), _bone_channels(motion, ROTATION))


def pose_transforms(skeleton, locations: np.ndarray, eulers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Armature-space heads and rotations of every bone, for all frames at once.

    Parameters
    ----------
    skeleton : Skeleton
    locations : (n_frames, n_bones, 3) float array [scene units]
        Pose-bone locations (Blender ``pose_bone.location``).
    eulers : (n_frames, n_bones, 3) float array [rad]
        Euler angles by axis (X, Y, Z) in each bone's rotation order.

    Returns
    -------
    heads : (n_frames, n_bones, 3) float array [scene units]
    world_rotations : (n_frames, n_bones, 3, 3) float array
    """
    rest = skeleton.rest_matrices
    n_frames = locations.shape[0]
    world_rotation = np.empty((n_frames, skeleton.n_bones, 3, 3))
    heads = np.empty((n_frames, skeleton.n_bones, 3))
    for bone, parent in enumerate(skeleton.parents):
        offset = rest[bone] if parent < 0 else np.linalg.solve(rest[parent], rest[bone])
        rotation = euler_to_matrix(eulers[:, bone], skeleton.rotation_orders[bone])
        local_head = locations[:, bone] @ offset[:3, :3].T + offset[:3, 3]
        local_rotation = offset[:3, :3] @ rotation
        if parent < 0:
            heads[:, bone], world_rotation[:, bone] = local_head, local_rotation
        else:
            parent_rotation = world_rotation[:, parent]
            heads[:, bone] = heads[:, parent] + np.einsum("fij,fj->fi", parent_rotation, local_head)
            world_rotation[:, bone] = parent_rotation @ local_rotation
    return heads, world_rotation


def pose_distance(motion: Motion) -> np.ndarray:
    """The paper's pose distance (3.2.3): how far each frame's pose is from the first frame's.

    Parameters
    ----------
    motion : Motion
        A clip with a skeleton.

    Returns
    -------
    (n_frames,) float64 array, in [0, 1]
        0 at frame 0, maximum 1.0; all zeros if the pose never changes.

    Notes
    -----
    ``p[t, b]`` = head of bone b relative to the (first) root's head at frame t;
    ``d[t] = || p[t] - p[0] ||`` (Frobenius norm over all bones) and ``d / max(d)``.
    Invariant to root translation; not to root rotation, which turns the whole body
    about the root.
    """
    heads = joint_positions(motion)
    root = int(np.flatnonzero(motion.skeleton.parents < 0)[0])
    relative = heads - heads[:, root:root + 1]
    distance = np.linalg.norm((relative - relative[0]).reshape(motion.n_frames, -1), axis=1)
    scale = np.abs(relative[0]).max(initial=0.0)
    peak = distance.max()
    # rounding leaves ~1e-15 * scale of "motion" in a still clip; that is no motion
    if peak <= 1e-12 * max(scale, 1.0):
        return np.zeros(motion.n_frames)
    return distance / peak
