"""Euler conversions, forward kinematics and pose distance against hand-computed cases."""

import numpy as np
import pytest

from core.kinematics import continuous_euler, euler_to_matrix, joint_positions, matrix_to_euler, pose_distance
from core.motion import EULER_ORDERS, Channel, Motion, Skeleton


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


ELEMENTAL = {"X": (rx, 0), "Y": (ry, 1), "Z": (rz, 2)}


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_to_matrix_is_the_product_in_blender_order(order):
    angles = np.array([0.3, -0.7, 1.1])
    (f1, i1), (f2, i2), (f3, i3) = (ELEMENTAL[a] for a in order)
    expected = f3(angles[i3]) @ f2(angles[i2]) @ f1(angles[i1])  # first letter applied first
    np.testing.assert_allclose(euler_to_matrix(angles, order), expected, atol=1e-14)


def test_euler_to_matrix_xyz_is_rz_ry_rx_and_broadcasts():
    angles = np.array([[0.1, 0.2, 0.3], [0.0, 0.0, np.pi / 2]])
    matrices = euler_to_matrix(angles, "XYZ")
    assert matrices.shape == (2, 3, 3)
    np.testing.assert_allclose(matrices[0], rz(0.3) @ ry(0.2) @ rx(0.1), atol=1e-14)
    np.testing.assert_allclose(matrices[1] @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-14)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_matrix_to_euler_round_trip(order):
    rng = np.random.default_rng(1)
    angles = rng.uniform(-1.4, 1.4, size=(200, 3))  # middle angle away from +-pi/2
    recovered = matrix_to_euler(euler_to_matrix(angles, order), order)
    np.testing.assert_allclose(recovered, angles, atol=1e-12)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_matrix_to_euler_at_gimbal_lock_gives_the_same_rotation(order):
    angles = np.array([0.4, 0.4, 0.4])
    angles["XYZ".index(order[1])] = np.pi / 2
    matrix = euler_to_matrix(angles, order)
    np.testing.assert_allclose(euler_to_matrix(matrix_to_euler(matrix, order), order), matrix, atol=1e-12)


def test_unknown_order_is_rejected_with_choices():
    with pytest.raises(ValueError, match="unknown Euler order 'XXY'.*XYZ"):
        euler_to_matrix(np.zeros(3), "XXY")


def nearest_solution_per_frame(angles, order):
    """The definition, one frame at a time: of (a, b, c) and (a + pi, pi - b, c + pi) the one nearer the last choice."""
    first, middle, last = ("XYZ".index(axis) for axis in order)
    choice = np.array(angles, dtype=np.float64)
    for frame in range(1, len(choice)):
        other = choice[frame].copy()
        other[[first, last]] += np.pi
        other[middle] = np.pi - other[middle]

        def wrapped(a, previous=choice[frame - 1]):
            return np.linalg.norm(np.mod(a - previous + np.pi, 2 * np.pi) - np.pi)

        if wrapped(other) < wrapped(choice[frame]):
            choice[frame] = other
    return np.unwrap(choice, axis=0)


def test_continuous_euler_unwinds_full_turns():
    angles = np.zeros((40, 3))
    angles[:, 1] = np.linspace(0, 4 * np.pi, 40)
    matrices = euler_to_matrix(angles, "XYZ")
    recovered = continuous_euler(matrix_to_euler(matrices, "XYZ"), "XYZ")
    assert np.abs(np.diff(recovered, axis=0)).max() < 0.5
    np.testing.assert_allclose(euler_to_matrix(recovered, "XYZ"), matrices, atol=1e-12)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_continuous_euler_follows_a_path_through_the_middle_angle_limit(order):
    path = np.zeros((50, 3))
    first, middle, last = ("XYZ".index(axis) for axis in order)
    path[:, first] = np.linspace(-0.5, 2.5, 50)
    path[:, middle] = np.linspace(1.0, 2.2, 50)  # past pi/2: the principal solution changes branch
    path[:, last] = np.linspace(0.3, -3.5, 50)
    principal = matrix_to_euler(euler_to_matrix(path, order), order)
    before = principal.copy()
    assert np.abs(np.diff(principal, axis=0)).max() > 1.0
    smooth = continuous_euler(principal, order)
    np.testing.assert_array_equal(principal, before)  # input not modified
    np.testing.assert_allclose(euler_to_matrix(smooth, order), euler_to_matrix(path, order), atol=1e-9)
    assert np.abs(np.diff(smooth, axis=0)).max() < 0.2
    np.testing.assert_allclose(smooth, path, atol=1e-9)  # frame 0 is principal, so the branch is the path's


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_continuous_euler_is_the_nearest_solution_frame_by_frame(order):
    rng = np.random.default_rng(4)
    for scale in (0.3, 1.5):  # small steps, and steps large enough to switch branch often
        path = np.cumsum(rng.normal(0.0, scale, (80, 3)), axis=0)
        principal = matrix_to_euler(euler_to_matrix(path, order), order)
        np.testing.assert_allclose(continuous_euler(principal, order), nearest_solution_per_frame(principal, order),
                                   rtol=0, atol=1e-12)


def test_continuous_euler_of_zero_and_one_frames_and_bad_order():
    assert continuous_euler(np.zeros((0, 3)), "XYZ").shape == (0, 3)
    np.testing.assert_array_equal(continuous_euler([[3.0, -1.0, 0.5]], "ZYX"), [[3.0, -1.0, 0.5]])
    with pytest.raises(ValueError, match="unknown Euler order 'XXY'.*XYZ"):
        continuous_euler(np.zeros((2, 3)), "XXY")


def rest_matrix(rotation, head):
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, head
    return matrix


def chain_motion(values, channels, rest, orders=("XYZ", "XYZ", "XYZ"), name="chain"):
    skeleton = Skeleton(("root", "mid", "tip"), np.array([-1, 0, 1]), np.array(rest), orders)
    return Motion(name, np.asarray(values, dtype=float), tuple(channels), skeleton=skeleton)


def all_channels(bones=("root", "mid", "tip")):
    channels = [Channel("root", "location", i) for i in range(3)]
    channels += [Channel(bone, "rotation_euler", i) for bone in bones for i in range(3)]
    return channels


def test_fk_of_a_straight_chain_by_hand():
    rest = [rest_matrix(np.eye(3), [0, 0, 0]), rest_matrix(np.eye(3), [0, 1, 0]), rest_matrix(np.eye(3), [0, 2, 0])]
    frames = np.zeros((3, 12))
    frames[1, 3 + 2] = np.pi / 2             # root 90 deg about Z
    frames[2, 0:3] = [1, 2, 3]               # root moved
    frames[2, 3 + 2] = np.pi / 2
    frames[2, 6 + 0] = np.pi / 2             # mid 90 deg about X
    heads = joint_positions(chain_motion(frames, all_channels(), rest))
    np.testing.assert_allclose(heads[0], [[0, 0, 0], [0, 1, 0], [0, 2, 0]], atol=1e-12)
    np.testing.assert_allclose(heads[1], [[0, 0, 0], [-1, 0, 0], [-2, 0, 0]], atol=1e-12)
    # Rz(90) Rx(90) (0, 1, 0) = Rz(90) (0, 0, 1) = (0, 0, 1)
    np.testing.assert_allclose(heads[2], [[1, 2, 3], [0, 2, 3], [0, 2, 4]], atol=1e-12)


def per_frame_reference(motion):
    """Straightforward per-frame 4x4 chain: W[b] = W[p] inv(rest[p]) rest[b] T(loc) R(euler)."""
    skeleton = motion.skeleton
    out = np.zeros((motion.n_frames, skeleton.n_bones, 3))
    for frame in range(motion.n_frames):
        world = []
        for bone, name in enumerate(skeleton.bone_names):
            location, euler = np.zeros(3), np.zeros(3)
            for column, channel in enumerate(motion.channels):
                if channel.bone == name:
                    target = location if channel.property == "location" else euler
                    target[channel.index] = motion.values[frame, column]
            local = np.eye(4)
            local[:3, :3] = euler_to_matrix(euler, skeleton.rotation_orders[bone])
            translate = np.eye(4)
            translate[:3, 3] = location
            parent = skeleton.parents[bone]
            base = skeleton.rest_matrices[bone] if parent < 0 else (
                world[parent] @ np.linalg.inv(skeleton.rest_matrices[parent]) @ skeleton.rest_matrices[bone])
            world.append(base @ translate @ local)
            out[frame, bone] = world[-1][:3, 3]
    return out


def test_fk_with_rotated_rest_frames_matches_a_per_frame_matrix_chain():
    rng = np.random.default_rng(2)
    rest = [rest_matrix(euler_to_matrix([0.2, -0.4, 0.9], "XYZ"), [0.5, -1.0, 2.0]),
            rest_matrix(euler_to_matrix([1.0, 0.3, -0.2], "ZXY"), [0.5, 0.5, 3.0]),
            rest_matrix(euler_to_matrix([-0.6, 0.8, 0.1], "YZX"), [1.5, 0.0, 3.5])]
    channels = all_channels() + [Channel("mid", "location", 1)]
    values = rng.normal(size=(7, len(channels)))
    motion = chain_motion(values, channels, rest, orders=("XYZ", "ZXY", "YZX"))
    np.testing.assert_allclose(joint_positions(motion), per_frame_reference(motion), atol=1e-12)


def test_bones_without_channels_keep_their_rest_transform():
    rest = [rest_matrix(np.eye(3), [0, 0, 0]), rest_matrix(rz(0.5), [1, 0, 0]), rest_matrix(rz(0.5), [1, 2, 0])]
    channels = [Channel("root", "rotation_euler", 2)]  # no location, no mid/tip channels
    motion = chain_motion(np.array([[0.0], [np.pi]]), channels, rest)
    heads = joint_positions(motion)
    np.testing.assert_allclose(heads[0], [[0, 0, 0], [1, 0, 0], [1, 2, 0]], atol=1e-12)
    np.testing.assert_allclose(heads[1], [[0, 0, 0], [-1, 0, 0], [-1, -2, 0]], atol=1e-12)


def walking_chain(root_offset=(0.0, 0.0, 0.0), root_turn=0.0, n_frames=40):
    rest = [rest_matrix(np.eye(3), [0, 0, 0]), rest_matrix(np.eye(3), [0, 0, 1]), rest_matrix(np.eye(3), [0, 0, 2])]
    t = np.arange(n_frames)
    values = np.zeros((n_frames, 12))
    values[:, 0] = 0.1 * t + root_offset[0]
    values[:, 1] = root_offset[1]
    values[:, 2] = root_offset[2]
    values[:, 5] = root_turn
    values[:, 6] = 0.5 * np.sin(2 * np.pi * t / 20)
    values[:, 9] = 0.3 * np.sin(2 * np.pi * t / 10)
    return chain_motion(values, all_channels(), rest)


def test_pose_distance_is_zero_at_the_first_frame_and_peaks_at_one():
    distance = pose_distance(walking_chain())
    assert distance.shape == (40,)
    assert distance[0] == 0.0
    assert distance.max() == pytest.approx(1.0)
    assert (distance >= 0).all()


def test_pose_distance_is_invariant_to_root_translation_but_not_root_rotation():
    base = pose_distance(walking_chain())
    np.testing.assert_allclose(pose_distance(walking_chain(root_offset=(5.0, -3.0, 2.0))), base, atol=1e-12)
    turned_clip = walking_chain()
    values = turned_clip.values.copy()
    values[:, 4] = np.linspace(0.0, 1.0, 40)  # the root leans more and more: the body turns about it
    assert not np.allclose(pose_distance(turned_clip.with_values(values)), base)


def test_pose_distance_by_hand():
    rest = [rest_matrix(np.eye(3), [0, 0, 0]), rest_matrix(np.eye(3), [0, 1, 0]), rest_matrix(np.eye(3), [0, 2, 0])]
    values = np.zeros((3, 12))
    values[1, 6 + 2] = np.pi / 2   # mid turns 90 deg about Z: tip (0, 2) -> (-1, 1): moved sqrt(2)
    values[2, 6 + 2] = np.pi       # tip (0, 2) -> (0, 0): moved 2
    distance = pose_distance(chain_motion(values, all_channels(), rest))
    np.testing.assert_allclose(distance, [0.0, np.sqrt(2) / 2, 1.0], atol=1e-12)


def test_still_motion_gives_zeros_not_nan():
    rest = [rest_matrix(np.eye(3), [0, 0, 0]), rest_matrix(np.eye(3), [0, 1, 0]), rest_matrix(np.eye(3), [0, 2, 0])]
    values = np.tile(np.linspace(0.1, 1.2, 12), (5, 1))
    distance = pose_distance(chain_motion(values, all_channels(), rest))
    np.testing.assert_array_equal(distance, np.zeros(5))


def test_missing_skeleton_and_unknown_bone_are_errors_naming_the_clip():
    clip = Motion("noskel", np.zeros((3, 1)), (Channel("hip", "rotation_euler", 0),))
    with pytest.raises(ValueError, match="clip 'noskel' has no skeleton"):
        pose_distance(clip)
    rest = [rest_matrix(np.eye(3), [0, 0, i]) for i in range(3)]
    odd = chain_motion(np.zeros((2, 1)), [Channel("elbow", "rotation_euler", 0)], rest, name="odd")
    with pytest.raises(ValueError, match=r"clip 'odd'.*elbow\.rotation_euler\[0\]"):
        joint_positions(odd)
