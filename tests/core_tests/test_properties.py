"""Property-based tests of the core (hypothesis): odd shapes and values give a result or a named ValueError.

For random shapes, constant channels, NaN/inf, tiny frame counts and huge values, every
public entry point either returns finite numbers with the documented shapes or raises a
``ValueError`` whose message names the clip, sequence or argument — never NaN, never
another exception (RuntimeWarnings are errors in this suite, so overflow counts).
Examples are derandomised, so every run checks the same cases.
"""

import re
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from core import dtw, metrics, signals, sysid
from core.lds import LDS
from core.motion import LOCATION, ROTATION, Channel, Motion, Skeleton

PROFILE = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
NAMED = re.compile(r"clip|sequence|\bx\b|\by\b|\bu\b|y_hat|band|order|horizon|frame|channel|target|group|"
                   r"LDS|input|output|x0|simulation")

# Ordinary mocap magnitudes, and the huge ones an unscaled or corrupt file can bring.
ordinary = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
magnitudes = st.sampled_from([1.0, 1e-9, 1e6, 1e90, 1e100, 1e150, 1e300])  # the core supports up to 1e100


def arrays(rows, columns, elements=ordinary):
    return hnp.arrays(np.float64, st.tuples(rows, columns), elements=elements)


def raises_named(call):
    """The result of ``call()``, or None after a ValueError whose message names what is wrong."""
    try:
        result = call()
    except ValueError as error:
        assert NAMED.search(str(error)), f"ValueError without a name: {error}"
        event(f"ValueError: {re.sub(r'[-0-9.e+]+|nan|inf', '#', str(error))[:70]}")
        return None
    event("a result")
    return result


@st.composite
def poisoned(draw, values):
    """``values`` with some channels made constant, scaled, and perhaps one NaN/inf entry."""
    values = values.copy()
    if values.size and draw(st.booleans()):
        values[:, draw(st.integers(0, values.shape[1] - 1))] = draw(ordinary)
    values *= draw(magnitudes)
    if values.size and draw(st.integers(0, 4)) == 4:  # the simplest example is the unpoisoned one
        values[draw(st.integers(0, values.shape[0] - 1)), draw(st.integers(0, values.shape[1] - 1))] = \
            draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return values


def check_path(path, n, m):
    assert path.dtype.kind == "i" and path.ndim == 2 and path.shape[1] == 2
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(axis=1) >= 1).all()


# ---------------------------------------------------------------------------------------------
# DTW

@PROFILE
@given(st.data(), st.integers(1, 12), st.integers(1, 12), st.integers(1, 3),
       st.one_of(st.none(), st.integers(0, 6)))
def test_dtw_is_a_finite_path_cost_or_a_named_error(data, n, m, d, band):
    x = data.draw(poisoned(data.draw(arrays(st.just(n), st.just(d)))))
    y = data.draw(poisoned(data.draw(arrays(st.just(m), st.just(d)))))
    result = raises_named(lambda: dtw.dtw(x, y, band=band))
    if result is None:
        return
    distance, path = result
    assert np.isfinite(distance) and distance >= 0
    check_path(path, n, m)
    only = dtw.dtw_distance(x, y, band=band)
    assert only == pytest.approx(distance, rel=1e-9, abs=1e-300)
    warped = dtw.warp(x, y, band=band)
    assert warped.shape == (m, d) and np.isfinite(warped).all()


@PROFILE
@given(st.data(), st.integers(2, 4), st.integers(1, 3))
def test_group_dtw_functions_are_finite_or_a_named_error(data, k, d):
    group = [data.draw(poisoned(data.draw(arrays(st.integers(1, 8), st.just(d))))) for _ in range(k)]
    names = [f"clip{i}" for i in range(k)]
    matrix = raises_named(lambda: dtw.distance_matrix(group, names=names))
    if matrix is None:
        return
    assert matrix.shape == (k, k) and np.isfinite(matrix).all()
    np.testing.assert_array_equal(matrix, matrix.T)
    assert (np.diag(matrix) == 0).all()
    assert 0 <= dtw.medoid(group, names=names) < k
    result = dtw.barycenter(group, iterations=3, names=names)
    assert np.isfinite(result.average).all() and result.average.shape == group[result.medoid].shape
    assert np.isfinite(result.costs).all() and (np.diff(result.costs) <= 1e-9 * result.costs[0] + 1e-300).all()
    average = dtw.average_on_medoid(group, names=names)
    assert np.isfinite(average).all() and average.shape == group[result.medoid].shape


# ---------------------------------------------------------------------------------------------
# Input signals on random small groups

BONES = ("hip", "thigh", "shin")
SKELETON = Skeleton(BONES, np.array([-1, 0, 1]),
                    np.stack([np.eye(4) + np.pad(np.array([[0.0, -40.0 * k, 0.0]]).T, ((0, 1), (3, 0)))
                              for k in range(3)]), ("XYZ", "YXZ", "YXZ"))
CHANNELS = tuple([Channel("hip", LOCATION, i) for i in range(3)]
                 + [Channel(bone, ROTATION, i) for bone in BONES for i in range(3)])


@st.composite
def motion_groups(draw, min_clips=1):
    """2-3 clips of a 3-bone skeleton, 1-10 frames each, values possibly constant, huge or bad."""
    group = []
    for index in range(draw(st.integers(max(min_clips, 2), 3))):
        values = draw(arrays(st.integers(1, 10), st.just(len(CHANNELS))))
        values[:, 3:] /= 1e3  # radians of ordinary size before the poisoning
        values = draw(poisoned(values))
        motion = raises_named(lambda index=index, values=values: Motion(f"clip{index}", values, CHANNELS, 30.0,
                                                                        SKELETON))
        if motion is None:
            return None
        group.append(motion)
    return group


@PROFILE
@given(motion_groups(), st.sampled_from(signals.INPUT_KINDS), st.sampled_from(signals.NORMALIZATIONS),
       st.booleans())
def test_every_input_kind_is_finite_or_a_named_error(group, kind, normalize, exclude_root):
    if group is None:
        return
    options = {} if kind == "zero" else {"normalize": normalize}
    if kind in signals.GROUP_KINDS:
        options["exclude_root"] = exclude_root
    u = raises_named(lambda: signals.make_input(kind, group, 0, **options))
    if u is None:
        return
    expected = {"pose_distance": 1, "sine": 1, "zero": 0}.get(kind, len(CHANNELS) - 6 * exclude_root)
    assert u.shape == (group[0].n_frames, expected) and np.isfinite(u).all()


# ---------------------------------------------------------------------------------------------
# Identification and simulation

@PROFILE
@given(st.data(), st.integers(1, 40), st.integers(1, 3), st.integers(0, 2),
       st.sampled_from(sysid.METHODS), st.sampled_from(["auto", 1, 2]))
def test_identify_gives_a_finite_model_or_a_named_error(data, n_frames, p, m, method, order):
    y = data.draw(poisoned(data.draw(arrays(st.just(n_frames), st.just(p)))))
    u = data.draw(poisoned(data.draw(arrays(st.just(n_frames), st.just(m))))) if m else None
    with warnings.catch_warnings():  # identification warnings are expected on tiny clips, not errors
        warnings.simplefilter("ignore", sysid.IdentificationWarning)
        model = raises_named(lambda: sysid.identify(y, u, order=order, method=method))
    if model is None:
        return
    for name in ("A", "B", "C", "D", "x0", "output_offset", "input_offset"):
        assert np.isfinite(getattr(model, name)).all(), name
    simulated = raises_named(lambda: model.simulate(u if m else None, n_frames=n_frames))
    if simulated is not None:
        assert simulated.shape == (n_frames, p) and np.isfinite(simulated).all()


@PROFILE
@given(st.data(), st.integers(0, 4), st.integers(1, 3), st.integers(0, 2), st.integers(1, 300))
def test_simulate_is_finite_or_a_named_error(data, n, p, m, n_frames):
    scale = data.draw(st.sampled_from([0.5, 1.0, 2.0, 20.0]))  # spectral radius around and far above 1
    A = data.draw(arrays(st.just(n), st.just(n), st.floats(-1, 1)))
    A = scale * A / max(1.0, np.max(np.abs(np.linalg.eigvals(A)), initial=0.0)) if n else A
    B, C, D = (data.draw(arrays(st.just(r), st.just(c))) for r, c in ((n, m), (p, n), (p, m)))
    model = LDS(A, B, C, D, data.draw(arrays(st.just(n), st.just(1)))[:, 0], np.zeros(p), np.zeros(m))
    u = data.draw(poisoned(data.draw(arrays(st.just(n_frames), st.just(m))))) if m else None
    y = raises_named(lambda: model.simulate(u, n_frames=n_frames))
    if y is not None:
        assert y.shape == (n_frames, p) and np.isfinite(y).all()


# ---------------------------------------------------------------------------------------------
# Metrics

@PROFILE
@given(motion_groups(min_clips=2))
def test_metrics_are_finite_or_a_named_error(group):
    if group is None:
        return
    original = group[0]
    other = original.with_values(group[1].values[:original.n_frames], name="other") \
        if group[1].n_frames >= original.n_frames else None
    if other is None:
        return
    rmse = raises_named(lambda: metrics.rotation_rmse_per_frame(original, other))
    if rmse is not None:
        assert rmse.shape == (original.n_frames,) and np.isfinite(rmse).all() and (rmse >= 0).all()
        assert (rmse <= 180.0 + 1e-9).all()  # wrapped differences
    root = raises_named(lambda: metrics.root_position_error(original, other))
    if root is not None:
        assert root.shape == (original.n_frames,) and np.isfinite(root).all()
    fit = raises_named(lambda: metrics.fit_percent(original.values, other.values))
    if fit is not None:
        assert fit.shape == (len(CHANNELS),) and np.isfinite(fit).all() and (fit <= 100.0).all()


@PROFILE
@given(st.integers(-5, 5), st.integers(1, 12), st.integers(-20, 20), st.integers(-20, 20))
def test_a_frame_range_keeps_scene_frame_numbers_or_names_the_clip(frame_start, n_frames, first, last):
    values = np.arange(n_frames * len(CHANNELS), dtype=float).reshape(n_frames, -1) / 1e3
    clip = Motion("walk", values, CHANNELS, 30.0, SKELETON, frame_start=frame_start)
    part = raises_named(lambda: clip.frames(first, last))
    if part is not None:
        assert part.frame_start == first and part.n_frames == last - first + 1
        np.testing.assert_array_equal(part.values, values[first - frame_start:last - frame_start + 1])
    else:
        assert not frame_start <= first <= last <= frame_start + n_frames - 1
