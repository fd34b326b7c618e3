"""core.limits: the magnitude gate and the default DTW band of long clips."""

import numpy as np
import pytest

from core import dtw, limits


def test_auto_band_is_unconstrained_up_to_the_threshold_then_grows_like_sqrt():
    assert limits.auto_band(limits.AUTO_BAND_FRAMES) is None
    assert [limits.auto_band(n) for n in (2001, 4000, 8000, 16000)] == [201, 283, 400, 566]
    cells = [n * limits.auto_band(n) for n in (4000, 16000)]
    assert cells[1] / cells[0] == pytest.approx(8, rel=0.01)  # n^1.5: sub-quadratic
    assert limits.resolve_band("auto", 100) is None and limits.resolve_band(7, 10 ** 6) == 7
    assert limits.resolve_band(None, 10 ** 6) is None


def test_magnitude_gate_names_the_entry():
    limits.check_magnitude(np.full((2, 2), limits.MAX_MAGNITUDE), "x")
    with pytest.raises(ValueError, match=r"clip 'walk' is -1e\+101 at frame 1, channel 0, beyond"):
        limits.check_magnitude(np.array([[0.0], [-1e101]]), "clip 'walk'")
    with pytest.raises(ValueError, match=r"x is 1e\+200 at frame 0, channel 1"):
        dtw.dtw(np.array([[0.0, 1e200]]), np.zeros((1, 2)))
