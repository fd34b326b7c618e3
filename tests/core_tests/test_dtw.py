"""core.dtw against a plain reference DP, invariants, known warps, open ends and centring, medoid/DBA, bad input."""

import tracemalloc

import numpy as np
import pytest

from core import dtw as dtw_module
from core.dtw import (
    Barycenter,
    average_on_medoid,
    barycenter,
    distance_matrix,
    dtw,
    dtw_distance,
    dtw_pairs,
    medoid,
    warp,
    warp_path,
)


def window_limits(i, n, m, band):
    """Allowed columns [start, end) of row i, copied from dtaidistance's Python ``distance``
    (``j_start = max(0, i - max(0, r - c) - window + 1)``, ``j_end = min(c, i + max(0, c - r) + window)``)
    with ``window = band + 1``; no band = ``window = max(n, m)``."""
    window = max(n, m) if band is None else band + 1
    return max(0, i - max(0, n - m) - window + 1), min(m, i + max(0, m - n) + window)


def reference_dtw(x, y, band=None, skip=0):
    """Plain O(n m) DP, costs summed directly, backtracking by argmin (diagonal, vertical, horizontal).

    ``skip``: open ends on x, rows 0..skip may start at column 0 afresh, and the path ends on the row
    of n-1-skip..n-1 with the least D[i, m-1] (the last of equals)."""
    x = np.asarray(x, dtype=float).reshape(len(x), -1)
    y = np.asarray(y, dtype=float).reshape(len(y), -1)
    n, m = len(x), len(y)
    cost = ((x[:, None, :] - y[None, :, :]) ** 2).sum(axis=2)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(n):
        start, end = window_limits(i, n, m, band)
        for j in range(start, end):
            best = 0.0 if 0 < i <= skip and j == 0 else min(acc[i, j], acc[i, j + 1], acc[i + 1, j])
            acc[i + 1, j + 1] = cost[i, j] + best
    ends = acc[n - skip:, m]
    i, j = n - int(np.argmin(ends[::-1])), m
    path = [(i - 1, j - 1)]
    while not (j == 1 and i - 1 <= skip):
        step = int(np.argmin([acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1]]))
        i, j = (i - 1, j - 1) if step == 0 else (i - 1, j) if step == 1 else (i, j - 1)
        path.append((i - 1, j - 1))
    return np.sqrt(ends.min()), np.array(path[::-1])


def random_pair(seed, n, m, d):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, d)), rng.standard_normal((m, d))


SHAPES = [(1, 1, 1), (1, 7, 2), (9, 1, 3), (30, 30, 1), (25, 40, 1), (40, 23, 3), (33, 47, 93), (50, 50, 93)]


@pytest.mark.parametrize("n, m, d", SHAPES)
def test_matches_reference_dp(n, m, d):
    x, y = random_pair(n * 1000 + m * 10 + d, n, m, d)
    if d == 1:
        x, y = x[:, 0], y[:, 0]  # 1-D input means one channel
    expected_distance, expected_path = reference_dtw(x, y)
    distance, path = dtw(x, y)
    assert distance == pytest.approx(expected_distance, rel=1e-9)
    assert dtw_distance(x, y) == pytest.approx(expected_distance, rel=1e-9)
    assert path.dtype == np.intp and path.shape == expected_path.shape
    np.testing.assert_array_equal(path, expected_path)


@pytest.mark.parametrize("n, m, band", [(30, 30, 0), (30, 30, 3), (40, 25, 0), (40, 25, 2), (25, 40, 1),
                                        (37, 52, 5), (60, 20, 4), (20, 60, 0), (45, 45, 44), (45, 44, 43)])
def test_band_matches_reference_dp_with_dtaidistance_window(n, m, band):
    x, y = random_pair(7 * n + m + band, n, m, 3)
    expected_distance, expected_path = reference_dtw(x, y, band)
    distance, path = dtw(x, y, band=band)
    assert distance == pytest.approx(expected_distance, rel=1e-9)
    assert dtw_distance(x, y, band=band) == pytest.approx(expected_distance, rel=1e-9)
    np.testing.assert_array_equal(path, expected_path)
    for i, j in path:  # the path stays inside the documented window
        start, end = window_limits(i, n, m, band)
        assert start <= j < end


@pytest.mark.parametrize("n, m, band", [(150, 170, 7), (170, 150, 12), (130, 130, 30)])
def test_band_spanning_several_chunks_matches_reference_dp(n, m, band):
    x, y = random_pair(3 * n + m + band, n, m, 4)
    assert n > dtw_module._chunk_rows(dtw_module._grid(n, m, band))  # several chunks of rows
    expected_distance, expected_path = reference_dtw(x, y, band)
    distance, path = dtw(x, y, band=band)
    assert distance == pytest.approx(expected_distance, rel=1e-9)
    assert dtw_distance(x, y, band=band) == pytest.approx(expected_distance, rel=1e-9)
    np.testing.assert_array_equal(path, expected_path)


def test_band_binds_and_is_widened_by_the_length_difference():
    x, y = random_pair(3, 20, 28, 2)
    free, _ = dtw(x, y)
    tight, path = dtw(x, y, band=0)
    assert tight > free * (1 + 1e-6)  # the band really constrains
    # band 0 on lengths 20 vs 28: row i may use columns i .. i + 8 (dtaidistance window 1)
    offsets = path[:, 1] - path[:, 0]
    assert offsets.min() >= 0 and offsets.max() <= 8
    assert dtw(x, y, band=100)[0] == pytest.approx(free, rel=1e-12)


def test_distance_is_the_cost_of_the_returned_path():
    x, y = random_pair(11, 64, 80, 5)
    for band in (None, 6):
        distance, path = dtw(x, y, band=band)
        along = np.sqrt(sum(((x[i] - y[j]) ** 2).sum() for i, j in path))
        assert distance == pytest.approx(along, rel=1e-12)
        steps = np.diff(path, axis=0)
        assert {tuple(s) for s in steps} <= {(1, 1), (1, 0), (0, 1)}
        assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (63, 79)


def test_band_zero_on_equal_lengths_is_euclidean():
    x, y = random_pair(5, 70, 70, 4)
    distance, path = dtw(x, y, band=0)
    assert distance == pytest.approx(np.linalg.norm(x - y), rel=1e-12)
    assert dtw_distance(x, y, band=0) == pytest.approx(np.linalg.norm(x - y), rel=1e-9)
    np.testing.assert_array_equal(path, np.column_stack([np.arange(70), np.arange(70)]))


def test_symmetric_in_distance():
    x, y = random_pair(6, 45, 61, 7)
    for band in (None, 3):
        assert dtw(x, y, band=band)[0] == pytest.approx(dtw(y, x, band=band)[0], rel=1e-12)
        assert dtw_distance(x, y, band=band) == pytest.approx(dtw_distance(y, x, band=band), rel=1e-9)


def known_warp(seed, n, m):
    """Non-decreasing map of m frames onto n frames with steps 0 or 1, covering every frame."""
    rng = np.random.default_rng(seed)
    steps = np.zeros(m - 1, dtype=int)
    steps[rng.choice(m - 1, size=n - 1, replace=False)] = 1
    return np.concatenate([[0], np.cumsum(steps)])


def test_recovers_a_known_time_warp():
    rng = np.random.default_rng(8)
    x = rng.standard_normal((40, 6)) + 50.0  # far from the origin: costs must not lose precision
    indices = known_warp(9, 40, 73)
    y = x[indices]
    distance, path = dtw(x, y)
    assert distance == 0.0
    np.testing.assert_array_equal(path, np.column_stack([indices, np.arange(73)]))
    assert dtw_distance(x, y) < 1e-6 * np.linalg.norm(x)
    # the other way round the repeats become vertical steps
    distance, path = dtw(y, x)
    assert distance == 0.0
    np.testing.assert_array_equal(path, np.column_stack([np.arange(73), indices]))


def test_warp_on_a_known_warp():
    rng = np.random.default_rng(10)
    x = rng.standard_normal((30, 3))
    indices = known_warp(11, 30, 55)
    y = x[indices]
    np.testing.assert_allclose(warp(x, y), y, rtol=0, atol=1e-12)  # x onto y's timeline repeats frames
    np.testing.assert_allclose(warp(y, x), x, rtol=0, atol=1e-12)  # repeated frames average to themselves
    # a frame mapped to several different frames gets their mean
    reference = np.array([[0.0], [1.0], [2.0], [10.0]])
    target = np.array([[0.0], [1.5], [10.0]])
    np.testing.assert_allclose(warp(reference, target), [[0.0], [1.5], [10.0]])
    assert warp(reference, target).shape == (3, 1)


def traced_peak(call) -> int:
    """Peak memory [bytes] that tracemalloc sees allocated while ``call()`` runs."""
    tracemalloc.start()
    try:
        call()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak


def test_path_memory_is_one_byte_per_cell():
    x, y = random_pair(12, 3000, 3000, 8)
    peak = traced_peak(lambda: dtw(x, y))
    full_float_matrix = 3000 * 3000 * 8
    assert peak < 0.5 * full_float_matrix  # 9 MB of directions + a few MB of chunk buffers
    x, y = random_pair(13, 3000, 2800, 8)
    peak = traced_peak(lambda: dtw(x, y, band=20))
    assert peak < 0.1 * full_float_matrix  # grows with the band, not with n * m


def test_distance_only_memory_is_linear():
    x, y = random_pair(14, 4000, 4000, 8)
    peak = traced_peak(lambda: dtw_distance(x, y))
    assert peak < 4000 * 4000  # far below one byte per cell


def warped_group(seed):
    """A smooth base, noisy time-warped copies, the base itself at index 2, and an outlier at index 4."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 60)
    base = np.column_stack([np.sin(t), np.cos(2 * t), 0.5 * np.sin(3 * t)])
    group = []
    for k, noise in enumerate([0.05, 0.08, 0.0, 0.06, None, 0.07]):
        if noise is None:
            group.append(rng.standard_normal((55, 3)) * 2.0)
        elif noise == 0.0:
            group.append(base.copy())
        else:
            indices = known_warp(seed + k, 60, 60 + 5 * k)
            group.append(base[indices] + noise * rng.standard_normal((60 + 5 * k, 3)))
    return base, group


def test_distance_matrix_and_medoid_on_a_constructed_group():
    _, group = warped_group(20)
    distances = distance_matrix(group)
    assert distances.shape == (6, 6)
    np.testing.assert_array_equal(distances, distances.T)
    np.testing.assert_array_equal(np.diag(distances), 0.0)
    assert distances[0, 3] == pytest.approx(dtw_distance(group[0], group[3]), rel=1e-12)
    assert medoid(group) == 2
    assert int(np.argmax(distances.sum(axis=1))) == 4  # the outlier is farthest from all
    assert medoid(group, band=10) == 2


def test_barycenter_cost_never_rises_and_beats_the_medoid():
    _, group = warped_group(21)
    result = barycenter(group, iterations=8)
    assert isinstance(result, Barycenter)
    assert result.medoid == 2
    assert result.average.shape == group[2].shape
    assert 1 <= result.n_iterations <= 8 and len(result.costs) == result.n_iterations + 1
    assert np.all(np.diff(result.costs) <= 0)
    medoid_cost = sum(dtw(group[2], member)[0] ** 2 for member in group)
    assert result.costs[0] == pytest.approx(medoid_cost, rel=1e-12)
    assert result.costs[-1] < 0.99 * medoid_cost  # averaging really lowers the cost
    final_cost = sum(dtw(result.average, member)[0] ** 2 for member in group)
    assert final_cost == pytest.approx(result.costs[-1], rel=1e-9)


def test_barycenter_with_band_and_zero_iterations():
    _, group = warped_group(22)
    banded = barycenter(group, iterations=3, band=8)
    assert np.all(np.diff(banded.costs) <= 0)
    none = barycenter(group, iterations=0)
    assert none.n_iterations == 0
    np.testing.assert_array_equal(none.average, group[none.medoid])


def test_barycenter_of_identical_sequences_is_that_sequence():
    rng = np.random.default_rng(23)
    sequence = rng.standard_normal((40, 5))
    result = barycenter([sequence, sequence.copy(), sequence.copy()])
    np.testing.assert_allclose(result.average, sequence, rtol=0, atol=1e-12)
    assert result.medoid == 0
    np.testing.assert_array_equal(result.costs, 0.0)


def test_average_on_medoid_of_warped_copies_is_the_base():
    rng = np.random.default_rng(24)
    base = rng.standard_normal((35, 4))
    group = [base[known_warp(30 + k, 35, 35 + 4 * k)] for k in range(1, 4)] + [base]
    np.testing.assert_allclose(average_on_medoid(group, medoid_index=3), base, rtol=0, atol=1e-12)
    _, noisy = warped_group(25)
    expected = np.mean([warp(member, noisy[2]) for member in noisy], axis=0)
    np.testing.assert_allclose(average_on_medoid(noisy), expected, rtol=0, atol=1e-12)


def test_inputs_are_not_mutated():
    x, y = random_pair(26, 20, 25, 3)
    x_before, y_before = x.copy(), y.copy()
    dtw(x, y, band=2)
    barycenter([x, y])
    np.testing.assert_array_equal(x, x_before)
    np.testing.assert_array_equal(y, y_before)


@pytest.mark.parametrize("x, y, words", [
    (np.array([[0.0], [np.nan], [1.0]]), np.zeros((3, 1)), ["x", "nan", "frame 1"]),
    (np.zeros((3, 2)), np.array([[0.0, 1.0], [2.0, np.inf]]), ["y", "inf", "frame 1", "channel 1"]),
    (np.zeros((0, 3)), np.zeros((4, 3)), ["x", "no frames"]),
    (np.zeros((4, 0)), np.zeros((4, 0)), ["no channels"]),
    (np.zeros((2, 3, 4)), np.zeros((4, 3)), ["x", "shape", "(2, 3, 4)"]),
    (np.float64(1.0), np.zeros(4), ["x", "shape"]),
    (np.zeros((4, 3)), np.zeros((4, 2)), ["3 channels", "y has 2"]),
    (np.array(["a", "b"]), np.zeros(2), ["x", "dtype"]),
    (np.zeros(3, dtype=complex), np.zeros(3), ["dtype", "complex"]),
    (np.array([[1e200, 0.0]]), np.zeros((1, 2)), ["x is 1e+200", "beyond the supported magnitude"]),
])
def test_bad_input_raises_value_error(x, y, words):
    for function in (dtw, dtw_distance):
        with pytest.raises(ValueError) as caught:
            function(x, y)
        for word in words:
            assert word in str(caught.value)


@pytest.mark.parametrize("band", [-1, 2.5, "3", True])
def test_bad_band_raises_value_error(band):
    with pytest.raises(ValueError, match="band must be None or a non-negative integer"):
        dtw(np.zeros(4), np.zeros(5), band=band)
    assert dtw(np.zeros(4), np.ones(5), band=np.int64(1))[0] == pytest.approx(np.sqrt(5))


def test_bad_groups_raise_value_error():
    one = [np.zeros((5, 2))]
    with pytest.raises(ValueError, match="medoid needs at least 2 sequences, got 1"):
        medoid(one)
    with pytest.raises(ValueError, match="barycenter needs at least 2 sequences, got 1"):
        barycenter(one)
    with pytest.raises(ValueError, match="average_on_medoid needs at least 2 sequences, got 0"):
        average_on_medoid([])
    bad = [np.zeros((5, 2)), np.ones((6, 2)), np.zeros((4, 2))]
    bad[1][3, 0] = np.nan
    with pytest.raises(ValueError, match=r"sequence 1 \('walk_02'\) is nan at frame 3, channel 0"):
        medoid(bad, names=["walk_01", "walk_02", "walk_03"])
    with pytest.raises(ValueError, match="sequence 1 is nan at frame 3"):
        distance_matrix(bad)
    with pytest.raises(ValueError, match=r"sequence 1 \('b'\) has 3 channels but sequence 0 \('a'\) has 2"):
        barycenter([np.zeros((5, 2)), np.zeros((5, 3))], names=["a", "b"])
    with pytest.raises(ValueError, match="iterations must be a non-negative integer"):
        barycenter([np.zeros((5, 2)), np.ones((5, 2))], iterations=-1)
    with pytest.raises(ValueError, match="medoid_index 5 is out of range for 2 sequences"):
        average_on_medoid([np.zeros((5, 2)), np.ones((5, 2))], medoid_index=5)


def test_module_exports_the_contract():
    for name in ("dtw", "dtw_distance", "dtw_pairs", "warp", "distance_matrix", "medoid", "barycenter",
                 "average_on_medoid", "Barycenter"):
        assert name in dtw_module.__all__


def random_group(seed, k, d, shortest, longest):
    rng = np.random.default_rng(seed)
    return [rng.standard_normal((int(rng.integers(shortest, longest + 1)), d)) for _ in range(k)]


@pytest.mark.parametrize("seed, k, d, shortest, longest", [(40, 5, 3, 1, 40), (41, 6, 9, 20, 90), (42, 3, 93, 30, 60)])
@pytest.mark.parametrize("chunk", [None, 3])
def test_stacked_pairs_equal_one_by_one(monkeypatch, seed, k, d, shortest, longest, chunk):
    """All ordered pairs of a group with unequal lengths (1 frame included), in one wavefront
    stack: paths and distances exactly those of the single-pair row kernel, also with the sweep
    cut into many chunks of steps (``chunk`` 3)."""
    if chunk is not None:
        monkeypatch.setattr(dtw_module, "_WAVE_CHUNK", chunk)
    group = random_group(seed, k, d, shortest, longest)
    pairs = [(a, b) for a in group for b in group]
    assert dtw_module._stack_batches(pairs) == [list(range(len(pairs)))]  # one stack
    stacked_paths = dtw_module._many(pairs, None, True)
    stacked_distances = dtw_module._many(pairs, None, False)
    for (x, y), (distance, path), dp_distance in zip(pairs, stacked_paths, stacked_distances):
        expected_distance, expected_path = dtw(x, y)
        np.testing.assert_array_equal(path, expected_path)
        assert distance == expected_distance
        assert dp_distance == pytest.approx(dtw_distance(x, y), rel=1e-9, abs=1e-5)  # 0 comes out ~1e-6


@pytest.mark.parametrize("chains", [(1,), (2,), (3,), (8,)])
@pytest.mark.parametrize("chunk", [1, 4, 32])
@pytest.mark.parametrize("band", [None, 0, 2, 6])
def test_wavefront_matches_the_reference_dp(monkeypatch, chains, chunk, band):
    """Every layout (pairs alone or back to back in blocks of lanes), chunk size and band: paths
    and distances of a plain DP, on a group with unequal lengths (1 frame included)."""
    monkeypatch.setattr(dtw_module, "_CHAINS", chains)
    monkeypatch.setattr(dtw_module, "_WAVE_CHUNK", chunk)
    group = random_group(43 + chunk + (band or 0), 5, 2, 1, 25)
    pairs = [(a, b) for a in group for b in group if a is not b]
    paths = dtw_module._many(pairs, band, True)
    distances = dtw_module._many(pairs, band, False)
    for (x, y), (distance, path), dp_distance in zip(pairs, paths, distances):
        expected_distance, expected_path = reference_dtw(x, y, band)
        np.testing.assert_array_equal(path, expected_path)
        assert distance == pytest.approx(expected_distance, rel=1e-9)
        assert dp_distance == pytest.approx(expected_distance, rel=1e-9)


def integer_group(seed, k, d, shortest, longest):
    """Small integers (many exactly tied costs and paths), channel 0 constant, far from the origin."""
    rng = np.random.default_rng(seed)
    group = []
    for _ in range(k):
        values = rng.integers(-2, 3, size=(int(rng.integers(shortest, longest + 1)), d)).astype(float) + 1000.0
        values[:, 0] = 7.0
        group.append(values)
    return group


@pytest.mark.parametrize("band", [None, 3])
def test_ties_break_as_the_reference_dp_exactly(band):
    """On integer-valued sequences every cost and sum is exact, so ties are exact ties: both
    kernels must take the reference's steps (diagonal, then vertical, then horizontal) and give
    its distances bit for bit."""
    group = integer_group(60, 5, 3, 4, 30)
    pairs = [(a, b) for a in group for b in group if a is not b]
    stacked = dtw_module._many(pairs, band, True)
    matrix = distance_matrix(group, band=band)
    for (x, y), (distance, path) in zip(pairs, stacked):
        expected_distance, expected_path = reference_dtw(x, y, band)
        np.testing.assert_array_equal(path, expected_path)
        assert distance == expected_distance
        single_distance, single_path = dtw(x, y, band=band)  # the row kernel
        np.testing.assert_array_equal(single_path, expected_path)
        assert single_distance == expected_distance
        assert dtw_distance(x, y, band=band) == expected_distance
    for a, x in enumerate(group):
        for b, y in enumerate(group):
            if a != b:
                assert matrix[a, b] == reference_dtw(x, y, band)[0]


def test_centre_keeps_integers_and_constants_exact():
    x = np.array([[1000.0, 7.0, 0.25], [1003.0, 7.0, 0.5], [998.0, 7.0, 0.375]])
    y = np.array([[1001.0, 7.0, 0.3125]])
    centre = dtw_module._centre([x, y])
    assert centre[0] == 1000.0  # mean 1000.5 rounded to a multiple of 4 (spread 5)
    assert centre[1] == 7.0  # a constant channel: its value
    assert centre[2] == 0.25  # mean 0.359 rounded to a multiple of 0.25 (spread 0.25)


@pytest.mark.parametrize("chains", [(1,), (2,), (3,), (1, 2, 3, 4, 6, 8)])
def test_wavefront_layout_keeps_pairs_apart(monkeypatch, chains):
    """No grid position belongs to two pairs; every predecessor a pair's cell reads (up, left,
    diagonal) is that pair's own cell or a position no pair owns (inf); every cell lies in its
    step's swept lanes."""
    monkeypatch.setattr(dtw_module, "_CHAINS", chains)
    rng = np.random.default_rng(61)
    shapes = rng.integers(1, 30, size=(13, 2))
    layout = dtw_module._layout(shapes)
    owner = np.full((layout.n_steps, layout.n_lanes), -1)
    for p, (n, m) in enumerate(shapes):
        i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
        steps, lanes = layout.starts[p] + i + j, layout.lanes[p] + i
        assert (owner[steps, lanes] == -1).all()
        owner[steps, lanes] = p
        assert (lanes < layout.active[steps]).all() and (lanes >= 1).all()
    padded = np.pad(owner, ((2, 0), (1, 0)), constant_values=-1)  # steps -2, -1 and lane -1 own nothing
    for p, (n, m) in enumerate(shapes):
        i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
        steps, lanes = layout.starts[p] + i + j + 2, layout.lanes[p] + i + 1
        for read in (padded[steps - 1, lanes - 1], padded[steps - 1, lanes], padded[steps - 2, lanes - 1]):
            assert np.isin(read, (-1, p)).all()
    np.testing.assert_array_equal(layout.ends, layout.starts + shapes.sum(axis=1) - 2)


def test_large_pairs_leave_the_stack_and_a_lone_pair_runs_on_the_row_kernel():
    short, long = np.zeros((10, 1)), np.zeros((1000, 1))
    pairs = [(short, short), (long, long), (short, short)]
    assert dtw_module._stack_batches(pairs) == [[1], [0, 2]]  # 10^6 cells: the row kernel
    x, y = random_pair(62, 30, 40, 3)
    (distance, path), = dtw_module._many([(x, y)], 4, True)
    expected_distance, expected_path = reference_dtw(x, y, 4)
    np.testing.assert_array_equal(path, expected_path)
    assert distance == pytest.approx(expected_distance, rel=1e-9)


def test_group_memory_is_bounded_by_the_cells():
    """Paths of all pairs of 8 clips of 150-300 frames: the stack's costs (8 bytes per grid
    position, ~1.5 positions per cell) and codes, not more."""
    group = random_group(63, 8, 20, 150, 300)
    cells = sum(len(a) * len(b) for i, a in enumerate(group) for b in group[i + 1:])
    pairs = [(a, b) for i, a in enumerate(group) for b in group[i + 1:]]
    peak = traced_peak(lambda: dtw_pairs(pairs))
    assert peak < 16 * cells


@pytest.mark.parametrize("band", [None, 0, 3, 100])
def test_group_functions_equal_their_pairwise_definitions(band):
    """distance_matrix, barycenter's alignments and average_on_medoid (stacked) against the
    single-pair functions, on a group with unequal lengths, with and without a band."""
    group = random_group(44 if band is None else 45 + band, 6, 4, 18, 60)
    distances = distance_matrix(group, band=band)
    for a, x in enumerate(group):
        for b, y in enumerate(group):
            expected = 0.0 if a == b else dtw_distance(x, y, band=band)
            assert distances[a, b] == pytest.approx(expected, rel=1e-12, abs=1e-9)
    centre = medoid(group, band=band)
    assert centre == int(np.argmin([sum(dtw_distance(x, y, band=band) for y in group) for x in group]))
    expected = np.mean([warp(member, group[centre], band=band) for member in group], axis=0)
    np.testing.assert_array_equal(average_on_medoid(group, band=band), expected)
    result = barycenter(group, iterations=2, band=band)
    assert result.costs[-1] == pytest.approx(sum(dtw(result.average, y, band=band)[0] ** 2 for y in group), rel=1e-12)


def test_dtw_pairs_is_dtw_of_each_pair():
    group = random_group(50, 4, 3, 5, 30)
    pairs = [(group[0], group[1]), (group[2][:, 0], group[3][:, 0]), (group[1], group[1])]
    for band in (None, 2):
        for (x, y), (distance, path) in zip(pairs, dtw_pairs(pairs, band=band)):
            expected_distance, expected_path = dtw(x, y, band=band)
            assert distance == expected_distance
            np.testing.assert_array_equal(path, expected_path)
    assert dtw_pairs([]) == []
    with pytest.raises(ValueError, match="pair 1 x has 1 channels but pair 1 y has 2"):
        dtw_pairs([(np.zeros((3, 2)), np.zeros((4, 2))), (np.zeros((3, 1)), np.zeros((4, 2)))])
    with pytest.raises(ValueError, match="pair 0 x is nan at frame 1"):
        dtw_pairs([(np.array([0.0, np.nan]), np.zeros(3))])


# -- open ends (skip) and centred warps ------------------------------------------------------

@pytest.mark.parametrize("n, m, skip, band", [(30, 25, 6, None), (25, 40, 24, None), (40, 23, 0, None),
                                              (31, 33, 8, 4), (60, 45, 20, 30), (12, 12, 3, 0)])
def test_open_ends_match_the_reference_dp(n, m, skip, band):
    x, y = random_pair(7 * n + m + skip, n, m, 3)
    expected_distance, expected_path = reference_dtw(x, y, band, skip)
    distance, path = dtw(x, y, band=band, skip=skip)
    assert distance == pytest.approx(expected_distance, rel=1e-9)
    np.testing.assert_array_equal(path, expected_path)
    assert path[0, 1] == 0 and path[0, 0] <= skip and path[-1, 1] == m - 1 and path[-1, 0] >= n - 1 - skip


@pytest.mark.parametrize("n, m, skip, band", [(120, 90, 50, None), (150, 170, 40, 7), (170, 150, 60, 12)])
def test_open_ends_spanning_several_chunks_match_the_reference_dp(monkeypatch, n, m, skip, band):
    monkeypatch.setattr(dtw_module, "_CHUNK_CELLS", 1)  # chunks of the minimum rows ...
    monkeypatch.setattr(dtw_module, "_MIN_CHUNK_ROWS", 16)
    monkeypatch.setattr(dtw_module, "_MIN_BAND_CHUNK_ROWS", 16)
    assert skip > 2 * dtw_module._chunk_rows(dtw_module._grid(n, m, band))  # ... so starts and ends cross chunks
    x, y = random_pair(n + m + skip, n, m, 4)
    expected_distance, expected_path = reference_dtw(x, y, band, skip)
    distance, path = dtw(x, y, band=band, skip=skip)
    assert distance == pytest.approx(expected_distance, rel=1e-9)
    np.testing.assert_array_equal(path, expected_path)


def test_skip_zero_is_the_closed_dtw_bit_for_bit():
    x, y = random_pair(5, 47, 52, 6)
    closed_distance, closed_path = reference_dtw(x, y)
    distance, path = dtw(x, y, skip=0)
    np.testing.assert_array_equal(path, closed_path)
    assert distance == pytest.approx(closed_distance, rel=1e-12)
    np.testing.assert_array_equal(warp(x, y), warp(x, y, skip=0, centred=False))


def _cycles(n_frames, start, channels=3):
    """(n_frames, channels) a smooth periodic motion sampled from phase ``start`` [frames] on, period 40 frames."""
    t = np.arange(start, start + n_frames)[:, None]
    return np.sin(2 * np.pi * t / 40 + np.arange(channels)) + 0.3 * np.cos(4 * np.pi * t / 40)


def test_a_clip_cut_inside_the_reference_is_matched_at_its_own_phase():
    reference, clip = _cycles(160, 0), _cycles(100, 27)  # the clip starts 27 frames into the reference
    path = warp_path(reference, clip, skip=40)
    assert path[0, 0] == 27 and path[-1, 0] == 126
    np.testing.assert_allclose(warp(reference, clip, skip=40), clip, atol=1e-12)
    closed = warp(reference, clip)  # forced to start at frame 0 and end at the last: wrong at both ends
    assert np.abs(closed - clip).max() > 0.5


def test_a_centred_warp_ignores_a_constant_offset_and_keeps_the_references_values():
    reference = _cycles(120, 0)
    rng = np.random.default_rng(3)
    timeline = np.sort(rng.uniform(0, 119, 90))
    timeline[0], timeline[-1] = 0, 119
    clip = np.array([np.interp(timeline, np.arange(120), column) for column in reference.T]).T
    posture = np.array([1.5, -2.0, 0.7])
    centred = warp_path(reference, clip + posture, centred=True)
    np.testing.assert_array_equal(centred, warp_path(reference, clip, centred=True))
    assert not np.array_equal(warp_path(reference, clip + posture), centred)  # the offset bends a plain DTW
    warped = warp(reference, clip + posture, centred=True)
    assert np.abs(warped - clip).mean() < 0.05  # the reference's values, not the clip's offset


@pytest.mark.parametrize("skip", [-1, 2.5, "3", True])
def test_bad_skip_raises_value_error(skip):
    with pytest.raises(ValueError, match="skip must be a non-negative integer"):
        dtw(np.zeros(4), np.zeros(5), skip=skip)
    with pytest.raises(ValueError, match="skip must be a non-negative integer"):
        warp(np.zeros(4), np.zeros(5), skip=skip)


def test_bad_centred_raises_value_error_and_a_large_skip_frees_the_whole_reference():
    with pytest.raises(ValueError, match="centred must be True or False"):
        warp(np.zeros(4), np.zeros(5), centred="yes")
    x, y = random_pair(2, 20, 6, 2)
    assert dtw(x, y, skip=1000)[0] == pytest.approx(dtw(x, y, skip=19)[0])
    assert "warp_path" in dtw_module.__all__
