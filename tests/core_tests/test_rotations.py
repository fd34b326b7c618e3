"""core.rotations: conversions, sign continuity, log/exp maps, Euler branches, geodesic error."""

import numpy as np
import pytest

from core import metrics, rotations
from core.kinematics import euler_to_matrix
from core.motion import EULER_ORDERS, Channel, Motion, Skeleton


def random_quaternions(rng, shape):
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def other_solution(angles, order):
    """The equivalent Euler triple (a + pi, pi - b, c + pi), plus a whole turn on the first axis."""
    first, middle, last = ("XYZ".index(axis) for axis in order)
    other = np.array(angles, dtype=float)
    other[..., first] += np.pi + 2 * np.pi
    other[..., middle] = np.pi - other[..., middle]
    other[..., last] -= np.pi
    return other


def test_quaternion_matrix_round_trip_and_euler_agreement():
    rng = np.random.default_rng(0)
    q = random_quaternions(rng, (50,))
    back = rotations.matrix_to_quaternion(rotations.quaternion_to_matrix(q))
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    angles = rng.uniform(-3, 3, size=(50, 3))
    for order in EULER_ORDERS:
        np.testing.assert_allclose(rotations.quaternion_to_matrix(rotations.euler_to_quaternion(angles, order)),
                                   euler_to_matrix(angles, order), atol=1e-12)


def test_product_composes_like_matrices_and_conjugate_inverts():
    rng = np.random.default_rng(1)
    p, q = random_quaternions(rng, (20,)), random_quaternions(rng, (20,))
    np.testing.assert_allclose(rotations.quaternion_to_matrix(rotations.quaternion_multiply(p, q)),
                               rotations.quaternion_to_matrix(p) @ rotations.quaternion_to_matrix(q), atol=1e-12)
    identity = rotations.quaternion_multiply(rotations.quaternion_conjugate(p), p)
    np.testing.assert_allclose(identity, np.tile([1.0, 0, 0, 0], (20, 1)), atol=1e-12)


def test_axis_angle_round_trip():
    values = np.array([[0.3, 0.0, 0.0, 2.0], [2.5, 1.0, -1.0, 0.5]])
    back = rotations.quaternion_to_axis_angle(rotations.axis_angle_to_quaternion(values))
    np.testing.assert_allclose(back[:, 0], values[:, 0])
    np.testing.assert_allclose(back[1, 1:], values[1, 1:] / np.linalg.norm(values[1, 1:]))


def test_sign_continuity_flips_only_signs_and_removes_jumps():
    t = np.linspace(0, 4 * np.pi, 200)
    smooth = rotations.quaternion_exp(np.stack([t, 0.2 * np.sin(t), 0 * t], axis=1))
    signs = np.where(np.random.default_rng(2).random(200) < 0.5, -1.0, 1.0)
    flipped = np.stack([smooth * signs[:, None], -smooth], axis=1)  # two "bones"
    continuous = rotations.continuous_quaternions(flipped)
    assert (np.sum(continuous[1:] * continuous[:-1], axis=-1) > 0).all()
    assert (continuous[0, :, 0] >= 0).all()
    np.testing.assert_allclose(np.abs(np.sum(continuous * flipped, axis=-1)), 1.0, atol=1e-12)


def test_log_exp_round_trip_including_tiny_and_large_angles():
    rng = np.random.default_rng(3)
    vectors = rng.normal(size=(100, 3))
    vectors *= rng.uniform(0, np.pi * 0.999, size=(100, 1)) / np.linalg.norm(vectors, axis=1, keepdims=True)
    vectors[:3] = [[0, 0, 0], [1e-10, 0, 0], [0, -3e-9, 1e-9]]
    np.testing.assert_allclose(rotations.quaternion_log(rotations.quaternion_exp(vectors)), vectors, atol=1e-12)
    q = rotations.quaternion_exp(vectors)
    np.testing.assert_allclose(rotations.quaternion_log(-q), vectors, atol=1e-12)


def test_relative_rotation_vectors_invert_and_are_zero_at_the_reference():
    rng = np.random.default_rng(4)
    q, reference = random_quaternions(rng, (30, 5)), random_quaternions(rng, (5,))
    vectors = rotations.relative_rotation_vectors(q, reference)
    back = rotations.from_relative_rotation_vectors(vectors, reference)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(rotations.relative_rotation_vectors(reference, reference), 0.0, atol=1e-12)


def test_mean_orientation_ignores_signs_and_recovers_a_symmetric_spread():
    centre = rotations.quaternion_exp(np.array([0.4, -1.0, 0.3]))
    offsets = np.array([[0.2, 0, 0], [-0.2, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    members = rotations.quaternion_multiply(centre, rotations.quaternion_exp(offsets))
    members[1] *= -1
    mean = rotations.mean_orientation(members)
    assert rotations.geodesic_angle(mean, centre) < 1e-9 and mean[0] >= 0
    per_bone = rotations.mean_orientation(np.stack([members, members], axis=1))
    assert per_bone.shape == (2, 4)


def test_geodesic_angle_of_known_rotations():
    a = rotations.quaternion_exp(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    b = rotations.quaternion_exp(np.array([[0.0, 0.5, 0.0], [3.0, 0.0, 0.0]]))
    np.testing.assert_allclose(rotations.geodesic_angle(a, b), [0.5, 3.0], atol=1e-12)
    np.testing.assert_allclose(rotations.geodesic_angle(b, -b), 0.0, atol=1e-7)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_nearest_finds_the_reference_branch_and_turn(order):
    rng = np.random.default_rng(5)
    angles = rng.uniform(-1.4, 1.4, size=(40, 3))
    target = other_solution(angles, order)  # another branch with whole turns
    result = rotations.euler_nearest(euler_to_matrix(angles, order), target + 0.05, order)
    np.testing.assert_allclose(result, target, atol=1e-9)
    np.testing.assert_allclose(rotations.euler_nearest(euler_to_matrix(angles, order), angles, order), angles,
                               atol=1e-9)


def test_euler_continuous_crosses_gimbal_lock_without_jumps():
    order = "YXZ"  # middle axis X, like the forearm through -90 deg
    t = np.linspace(0, 1, 101)
    angles = np.stack([-np.deg2rad(10 + 85 * np.sin(np.pi * t)), 0.3 * t, 0.1 * np.ones_like(t)], axis=1)
    result = rotations.euler_continuous(euler_to_matrix(angles, order), order, start=angles[0])
    np.testing.assert_allclose(euler_to_matrix(result, order), euler_to_matrix(angles, order), atol=1e-9)
    assert np.abs(np.diff(result, axis=0)).max() < np.deg2rad(10)
    np.testing.assert_allclose(result[0], angles[0], atol=1e-9)


def clip_with(values, name="clip"):
    channels = tuple([Channel("hip", "location", 0)] + [Channel(b, "rotation_euler", i)
                                                         for b in ("hip", "arm") for i in range(3)]
                     + [Channel("hand", "rotation_euler", 0)])
    rest = np.tile(np.eye(4), (3, 1, 1))
    skeleton = Skeleton(("hip", "arm", "hand"), np.array([-1, 0, 1]), rest, ("XYZ", "YXZ", "XYZ"))
    return Motion(name, values, channels, skeleton=skeleton)


def test_layout_finds_full_triples_and_partial_bones():
    layout = rotations.EulerLayout.of(clip_with(np.zeros((3, 8))))
    assert layout.bones == ("hip", "arm") and layout.orders == ("XYZ", "YXZ")
    np.testing.assert_array_equal(layout.columns, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(layout.partial, [7])
    with pytest.raises(ValueError, match="bone 'hand'"):
        layout.require_full(clip_with(np.zeros((3, 8))))


def test_rotation_vector_values_round_trip_onto_the_given_branch():
    rng = np.random.default_rng(6)
    values = rng.uniform(-1.2, 1.2, size=(25, 8))
    clip = clip_with(values)
    layout = rotations.EulerLayout.of(clip)
    reference = rotations.mean_orientation(layout.quaternions(values))
    vectors = rotations.to_rotation_vector_values(values, layout, reference)
    np.testing.assert_array_equal(vectors[:, [0, 7]], values[:, [0, 7]])
    back = rotations.from_rotation_vector_values(vectors, layout, reference, branch=values)
    np.testing.assert_allclose(back, values, atol=1e-9)
    continuous = rotations.from_rotation_vector_values(vectors, layout, reference)
    np.testing.assert_allclose(layout.quaternions(continuous) * np.sign(np.sum(
        layout.quaternions(continuous) * layout.quaternions(values), axis=-1))[..., None],
        layout.quaternions(values), atol=1e-9)


def test_equivalent_triples_give_equal_rotation_vectors_and_zero_geodesic_error():
    rng = np.random.default_rng(7)
    values = rng.uniform(-1.2, 1.2, size=(30, 8))
    flipped = values.copy()
    flipped[10:, 4:7] = other_solution(values[10:, 4:7], "YXZ")
    original, equivalent = clip_with(values), clip_with(flipped, "flipped")
    layout = rotations.EulerLayout.of(original)
    reference = rotations.mean_orientation(layout.quaternions(values))
    np.testing.assert_allclose(rotations.to_rotation_vector_values(flipped, layout, reference),
                               rotations.to_rotation_vector_values(values, layout, reference), atol=1e-9)
    np.testing.assert_allclose(metrics.geodesic_rmse_per_frame(original, equivalent), 0.0, atol=1e-6)
    assert metrics.rotation_rmse_per_frame(original, equivalent)[10:].min() > 10.0


def test_geodesic_rmse_is_the_rms_over_bones_in_degrees():
    values = np.zeros((2, 8))
    moved = values.copy()
    moved[1, 1] = np.deg2rad(30.0)  # hip turned 30 deg about X at frame 1; arm unchanged
    error = metrics.geodesic_rmse_per_frame(clip_with(values), clip_with(moved, "moved"))
    np.testing.assert_allclose(error, [0.0, np.sqrt(30.0 ** 2 / 2)], atol=1e-9)
    with pytest.raises(ValueError, match="frames"):
        metrics.geodesic_rmse_per_frame(clip_with(values), clip_with(values[:1], "short"))
