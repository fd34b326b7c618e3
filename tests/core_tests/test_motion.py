"""core.motion: unwrapping shares an already continuous clip and copies one it changes."""

import numpy as np

from core.motion import Channel, Motion

CHANNELS = (Channel("hip", "location", 0), Channel("hip", "rotation_euler", 0))


def test_unwrapped_returns_a_continuous_clip_itself_and_fixes_a_wrapped_one_in_a_copy():
    t = np.linspace(0.0, 1.0, 20)
    smooth = Motion("smooth", np.column_stack([t, 0.5 * np.sin(6 * t)]), CHANNELS)
    assert smooth.unwrapped() is smooth
    angles = np.linspace(2.5, 4.0, 20)
    wrapped_values = np.column_stack([t, np.angle(np.exp(1j * angles))])  # jumps by -2 pi past pi
    wrapped = Motion("wrapped", wrapped_values, CHANNELS)
    fixed = wrapped.unwrapped()
    assert fixed is not wrapped
    np.testing.assert_allclose(fixed.values[:, 1], angles, atol=1e-12)
    np.testing.assert_array_equal(wrapped.values, wrapped_values)  # the original is untouched
