"""Keyframe reduction: hand cases, the tolerance as an invariant on every frame, nested key sets, pose tolerances."""

import numpy as np
import pytest

from core import keyframes


def test_constant_and_straight_curves_keep_their_ends_only():
    frames = np.arange(50, dtype=np.float64)
    values = np.stack([np.full(50, 0.25), 0.5 * frames - 3.0], axis=1)  # exact in float32
    reduction = keyframes.reduce_keys(values, 0.0)
    assert reduction.kept_frames(0).tolist() == [0, 49]
    assert reduction.kept_frames(1).tolist() == [0, 49]
    assert reduction.n_kept == 4 and reduction.n_keys == 100
    np.testing.assert_allclose(reduction.deviation, 0.0, atol=1e-14)  # the interpolation's rounding


def test_a_peak_is_kept_only_when_it_is_beyond_the_tolerance():
    values = np.array([[0.0], [1.0], [0.0]])
    assert keyframes.reduce_keys(values, 0.5).kept_frames(0).tolist() == [0, 1, 2]
    flat = keyframes.reduce_keys(values, 1.0)  # the peak is exactly 1 from the chord: within
    assert flat.kept_frames(0).tolist() == [0, 2]
    assert flat.deviation[:, 0].tolist() == [0.0, 1.0, 0.0]


def test_one_frame_keeps_its_key():
    reduction = keyframes.reduce_keys(np.array([[3.0, -1.0]]), 0.1)
    assert reduction.keep.tolist() == [[True, True]]


def smooth_curves(seed: int, n_frames: int = 400, n_curves: int = 12) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, n_frames)[:, None]
    frequencies = rng.uniform(0.5, 3.0, n_curves)
    return rng.normal(size=n_curves) * np.sin(frequencies * t + rng.uniform(0, np.pi, n_curves)) \
        + 1e-4 * rng.normal(size=(n_frames, n_curves))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("tolerance", [1e-3, 1e-2, 0.1])
def test_every_frame_is_drawn_within_the_tolerance(seed, tolerance):
    values = smooth_curves(seed)
    tolerances = tolerance * np.linspace(0.5, 2.0, values.shape[1])  # one per curve
    reduction = keyframes.reduce_keys(values, tolerances)
    drawn = keyframes.interpolate(values, reduction.keep)
    change = np.abs(drawn - values.astype(np.float32))
    assert (change <= tolerances).all()
    np.testing.assert_allclose(change, reduction.deviation, atol=1e-12)
    assert reduction.keep[0].all() and reduction.keep[-1].all()
    assert reduction.n_kept < 0.6 * reduction.n_keys  # smooth curves need few keys


def test_a_larger_tolerance_keeps_a_subset_of_the_keys():
    values = smooth_curves(3)
    fine, coarse = (keyframes.reduce_keys(values, t).keep for t in (1e-3, 1e-2))
    assert not (coarse & ~fine).any()
    assert coarse.sum() < fine.sum()


def test_noise_beyond_the_splitting_depth_keeps_every_frame_it_needs():
    values = np.random.default_rng(7).normal(size=(300, 2))  # every frame needed
    reduction = keyframes.reduce_keys(values, 1e-9)
    assert (reduction.deviation <= 1e-9).all()


@pytest.mark.parametrize("values, tolerances, message", [
    (np.zeros(5), 0.1, "shape"),
    (np.zeros((0, 2)), 0.1, "shape"),
    (np.array([[0.0], [np.nan]]), 0.1, "curve 0 is nan at frame index 1"),
    (np.zeros((4, 2)), -0.1, "tolerances"),
    (np.zeros((4, 2)), [0.1, 0.1, 0.1], "tolerances"),
    (np.zeros((4, 2)), np.inf, "tolerances"),
])
def test_bad_input_is_refused(values, tolerances, message):
    with pytest.raises(ValueError, match=message):
        keyframes.reduce_keys(values, tolerances)


def test_interpolate_needs_the_ends_kept():
    with pytest.raises(ValueError, match="first and last"):
        keyframes.interpolate(np.zeros((3, 1)), np.array([[True], [False], [False]]))


def test_pose_rotations_are_kept_within_the_angle_and_locations_within_the_length():
    values = smooth_curves(4, n_curves=4)
    angle_per_unit = np.array([1.0, 2.0, 1.0, 0.0])  # Euler, quaternion component, axis-angle, location
    reduction, report = keyframes.reduce_pose(values, angle_per_unit, tolerance_deg=0.5, location_tolerance=0.02)
    limits = np.array([np.radians(0.5), np.radians(0.5) / 2, np.radians(0.5), 0.02])
    assert (reduction.deviation <= limits).all()
    angles = np.degrees(reduction.deviation[:, :3] * angle_per_unit[:3])
    assert report.largest_rotation_change_deg == pytest.approx(angles.max())
    assert report.rotation_rms_change_deg == pytest.approx(np.sqrt((angles ** 2).mean(axis=1)).mean())
    assert report.largest_location_change == pytest.approx(reduction.deviation[:, 3].max())
    assert (report.n_kept, report.n_keys, report.n_frames) == (reduction.n_kept, values.size, values.shape[0])
    assert report.largest_rotation_change_deg <= 0.5
    assert report.describe().startswith(f"keys reduced to {100 * report.kept_share:.0f} % within 0.5°")
    assert keyframes.KeyReport.from_dict(report.as_dict(), report.n_frames) == report


def test_reports_combine_keys_summed_and_changes_at_their_largest():
    values = smooth_curves(5, n_curves=3)
    scale = np.array([1.0, 1.0, 0.0])
    (_, short), (_, long) = (keyframes.reduce_pose(v, scale, tolerance_deg=0.2, location_tolerance=0.01)
                             for v in (values[:100], values))
    both = keyframes.combined([short, long])
    assert (both.n_kept, both.n_keys, both.n_frames) == (short.n_kept + long.n_kept, short.n_keys + long.n_keys, 500)
    assert both.largest_rotation_change_deg == max(short.largest_rotation_change_deg,
                                                   long.largest_rotation_change_deg)
    assert both.rotation_rms_change_deg == pytest.approx(
        (100 * short.rotation_rms_change_deg + 400 * long.rotation_rms_change_deg) / 500)
    assert keyframes.combined([]) is None


@pytest.mark.parametrize("kwargs, message", [
    (dict(angle_per_unit=[1.0], tolerance_deg=0.1, location_tolerance=0.01), "angle_per_unit"),
    (dict(angle_per_unit=[1.0, -1.0], tolerance_deg=0.1, location_tolerance=0.01), "angle_per_unit"),
    (dict(angle_per_unit=[1.0, 0.0], tolerance_deg=0.0, location_tolerance=0.01), "tolerance_deg"),
    (dict(angle_per_unit=[1.0, 0.0], tolerance_deg=0.1, location_tolerance=np.nan), "location_tolerance"),
])
def test_bad_pose_tolerances_are_refused(kwargs, message):
    angle_per_unit = kwargs.pop("angle_per_unit")
    with pytest.raises(ValueError, match=message):
        keyframes.reduce_pose(np.zeros((5, 2)), angle_per_unit, **kwargs)
