"""Rotation RMSE with wrapped differences, root position error and MATLAB-style fit %."""

import numpy as np
import pytest

from core.metrics import fit_percent, mean_fit_percent, root_position_error, rotation_rmse_per_frame, wrap_degrees
from core.motion import Channel, Motion

CHANNELS = (Channel("hip", "location", 0), Channel("hip", "location", 1), Channel("hip", "location", 2),
            Channel("hip", "rotation_euler", 0), Channel("knee", "rotation_euler", 0))


def clip(values, name="orig", channels=CHANNELS):
    return Motion(name, np.asarray(values, dtype=float), channels)


def test_wrap_to_half_open_interval():
    np.testing.assert_allclose(wrap_degrees([180.0, -180.0, 359.0, -358.0, 540.0, 10.0]),
                               [-180.0, -180.0, -1.0, 2.0, -180.0, 10.0])


def test_rotation_rmse_wraps_359_against_1_to_two_degrees():
    original = clip(np.deg2rad([[0, 0, 0, 359.0, 10.0]]))
    reconstruction = clip(np.deg2rad([[5, 5, 5, 1.0, 10.0]]), name="rec")
    # differences 2 deg and 0 deg over the two rotation channels; locations ignored
    np.testing.assert_allclose(rotation_rmse_per_frame(original, reconstruction), [np.sqrt(2.0)])


def test_rotation_rmse_per_frame_by_hand():
    original = clip(np.zeros((2, 5)))
    values = np.zeros((2, 5))
    values[0, 3:] = np.deg2rad([3.0, 4.0])
    values[1, 3:] = np.deg2rad([360.0 + 6.0, -8.0])
    np.testing.assert_allclose(rotation_rmse_per_frame(original, clip(values, "rec")),
                               [np.sqrt((9 + 16) / 2), np.sqrt((36 + 64) / 2)])


def test_root_position_error_is_euclidean_and_zero_without_root_location():
    original = clip(np.zeros((2, 5)))
    values = np.zeros((2, 5))
    values[1, :3] = [3.0, 4.0, 12.0]
    np.testing.assert_allclose(root_position_error(original, clip(values, "rec")), [0.0, 13.0])
    rotations_only = CHANNELS[3:]
    np.testing.assert_array_equal(
        root_position_error(clip(np.zeros((3, 2)), channels=rotations_only),
                            clip(np.ones((3, 2)), "rec", channels=rotations_only)), np.zeros(3))


def test_mismatched_clips_are_errors_naming_the_clip():
    original = clip(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="clip 'short' has 1 frames, clip 'orig' 2"):
        rotation_rmse_per_frame(original, clip(np.zeros((1, 5)), "short"))
    other = CHANNELS[:4] + (Channel("ankle", "rotation_euler", 0),)
    with pytest.raises(ValueError, match=r"clip 'odd' has channel ankle\.rotation_euler\[0\]"):
        root_position_error(original, clip(np.zeros((2, 5)), "odd", channels=other))
    no_rotation = CHANNELS[:3]
    with pytest.raises(ValueError, match="clip 'loc' has no rotation channels"):
        rotation_rmse_per_frame(clip(np.zeros((2, 3)), "loc", no_rotation), clip(np.zeros((2, 3)), "r", no_rotation))


def test_fit_percent_hand_cases():
    y = np.array([[1.0, 0.0], [-1.0, 2.0], [1.0, 4.0], [-1.0, 6.0]])
    np.testing.assert_allclose(fit_percent(y, y), [100.0, 100.0])
    np.testing.assert_allclose(fit_percent(y, np.tile(y.mean(axis=0), (4, 1))), [0.0, 0.0], atol=1e-12)
    y_hat = y.copy()
    y_hat[:, 0] *= 0.5   # error norm = half of |y - mean| -> 50 %
    y_hat[:, 1] = 3.0 - 3.0 * (y[:, 1] - 3.0)  # error = 4 |y - mean| -> -300 %
    np.testing.assert_allclose(fit_percent(y, y_hat), [50.0, -300.0])


def test_fit_percent_constant_channels_are_finite():
    y = np.column_stack([np.full(5, 2.0), np.arange(5.0)])
    exact = fit_percent(y, y)
    off = fit_percent(y, y + [0.1, 0.0])
    assert np.isfinite(exact).all() and np.isfinite(off).all()
    np.testing.assert_array_equal(exact, [100.0, 100.0])
    np.testing.assert_array_equal(off, [0.0, 100.0])
    assert mean_fit_percent(y, y + [0.1, 0.0]) == 100.0  # constant channel left out


def test_fit_percent_one_dimensional_and_shape_errors():
    y = np.sin(np.arange(20.0))
    assert fit_percent(y, y).shape == (1,)
    with pytest.raises(ValueError, match="y has shape .* y_hat"):
        fit_percent(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="y_hat contains NaN"):
        fit_percent(np.zeros((4, 1)), np.full((4, 1), np.nan))
