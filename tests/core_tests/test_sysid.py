"""Subspace identification: recovery of known systems, options, robustness and errors."""

import numpy as np
import pytest

from core import lds, sysid
from core.lds import LDS


def known_system(rng, eigenvalues, m, p, feedthrough=True):
    """Real system with the given eigenvalues (complex ones listed once, conjugates implied)."""
    blocks = []
    for lam in eigenvalues:
        lam = complex(lam)
        blocks.append(np.array([[lam.real]]) if lam.imag == 0 else
                      np.array([[lam.real, lam.imag], [-lam.imag, lam.real]]))
    n = sum(b.shape[0] for b in blocks)
    A = np.zeros((n, n))
    start = 0
    for block in blocks:
        A[start:start + block.shape[0], start:start + block.shape[0]] = block
        start += block.shape[0]
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    D = rng.standard_normal((p, m)) if feedthrough else np.zeros((p, m))
    return LDS(Q @ A @ Q.T, rng.standard_normal((n, m)), rng.standard_normal((p, n)), D,
               rng.standard_normal(n), rng.standard_normal(p), rng.standard_normal(m))


def fit_percent(y, y_hat):
    spread = np.linalg.norm(y - y.mean(axis=0), axis=0)
    return 100 * (1 - np.linalg.norm(y - y_hat, axis=0) / spread)


def markov(lds, k):
    return np.stack([lds.C @ np.linalg.matrix_power(lds.A, j) @ lds.B for j in range(k)])


def sorted_eigenvalues(A):
    values = np.linalg.eigvals(A)
    return values[np.lexsort((values.imag, values.real))]


def input_signal(rng, n_frames, m, offset):
    return rng.standard_normal((n_frames, m)) + offset


EIGENVALUES = (0.9, 0.7 + 0.4j, 0.5)  # 4 states


@pytest.mark.parametrize("method", sysid.METHODS)
@pytest.mark.parametrize("m, p, feedthrough", [(1, 1, True), (2, 3, True), (2, 3, False), (3, 20, True)])
def test_noise_free_recovery(method, m, p, feedthrough):
    rng = np.random.default_rng(10 + m + p)
    true = known_system(rng, EIGENVALUES, m, p, feedthrough)
    u = input_signal(rng, 400, m, 2.0)
    y = true.simulate(u)
    model = sysid.identify(y, u, order=4, method=method, feedthrough=feedthrough)
    np.testing.assert_allclose(sorted_eigenvalues(model.A), sorted_eigenvalues(true.A), atol=1e-6)
    np.testing.assert_allclose(markov(model, 6), markov(true, 6), atol=1e-6)
    np.testing.assert_allclose(model.D, true.D, atol=1e-6)
    if not feedthrough:
        assert not model.D.any()
    assert fit_percent(y, model.simulate(u)).min() >= 99.0
    assert model.diagnostics["method"] == method and model.diagnostics["order"] == 4


@pytest.mark.parametrize("method", sysid.METHODS)
def test_noisy_recovery(method):
    rng = np.random.default_rng(20)
    true = known_system(rng, EIGENVALUES, 2, 4)
    u = input_signal(rng, 2000, 2, 0.0)
    clean = true.simulate(u)
    y = clean + 0.05 * clean.std(axis=0) * rng.standard_normal(clean.shape)
    model = sysid.identify(y, u, order=4, method=method)
    np.testing.assert_allclose(sorted_eigenvalues(model.A), sorted_eigenvalues(true.A), atol=0.03)
    np.testing.assert_allclose(markov(model, 4), markov(true, 4), atol=0.1 * np.abs(markov(true, 4)).max())
    assert fit_percent(clean, model.simulate(u)).min() >= 90.0


@pytest.mark.parametrize("m, p", [(1, 1), (2, 3), (1, 30)])
def test_auto_order_finds_true_order(m, p):
    rng = np.random.default_rng(30 + p)
    true = known_system(rng, EIGENVALUES, m, p)
    u = input_signal(rng, 500, m, 0.5)
    model = sysid.identify(true.simulate(u), u)
    assert model.n_states == 4
    assert model.diagnostics["order_rule"] == "auto"
    assert sysid.singular_value_gap_order(np.asarray(model.diagnostics["singular_values"]), 10) == 4


def test_stability_is_enforced_on_an_unstable_estimate():
    rng = np.random.default_rng(40)
    true = known_system(rng, (1.01, 0.6 + 0.3j), 1, 2)  # unstable plant, short record
    u = input_signal(rng, 150, 1, 0.0)
    y = true.simulate(u)
    raw = sysid.identify(y, u, order=3, stable=False)
    assert not raw.is_stable and not raw.diagnostics["stabilised"]
    fixed = sysid.identify(y, u, order=3, stable=True)
    assert fixed.is_stable and fixed.diagnostics["stabilised"]
    assert fixed.spectral_radius <= sysid.STABLE_RADIUS + 1e-12
    stable_part = np.sort(np.abs(np.linalg.eigvals(fixed.A)))[:2]
    np.testing.assert_allclose(stable_part, [np.hypot(0.6, 0.3)] * 2, atol=1e-6)
    assert np.isfinite(fixed.simulate(u)).all()


def test_stable_systems_stay_stable():
    rng = np.random.default_rng(41)
    for method in sysid.METHODS:
        true = known_system(rng, (0.99, 0.95 + 0.2j, 0.3), 2, 5)
        u = input_signal(rng, 300, 2, 1.0)
        y = true.simulate(u) + 0.1 * rng.standard_normal((300, 5))
        model = sysid.identify(y, u, order=8, method=method)
        assert model.is_stable


def test_stabilise_reflects_only_unstable_eigenvalues():
    rng = np.random.default_rng(42)
    A = known_system(rng, (1.25, 0.5, 1.0 + 0.5j, 0.3 + 0.2j), 1, 1).A
    radii = np.sort(np.abs(np.linalg.eigvals(sysid.stabilise(A))))
    expected = np.sort([1 / 1.25, 0.5, 1 / abs(1 + 0.5j), 1 / abs(1 + 0.5j), abs(0.3 + 0.2j), abs(0.3 + 0.2j)])
    np.testing.assert_allclose(radii, expected, atol=1e-9)


def test_x0_estimate_reproduces_known_initial_state():
    rng = np.random.default_rng(50)
    plant = known_system(rng, EIGENVALUES, 1, 3)
    true = LDS(plant.A, plant.B, plant.C, plant.D, 5 * plant.x0, plant.output_offset, np.zeros(1))
    u = input_signal(rng, 300, 1, 0.0)
    u -= u.mean(axis=0)  # the model's rest input (its input offset) is then the plant's
    y = true.simulate(u)
    model = sysid.identify(y, u, order=4)
    np.testing.assert_allclose(model.input_offset, 0.0, atol=1e-12)
    rest = np.zeros((60, 1))  # the free response C A^t x0 is basis-independent
    free_true = true.simulate(rest) - true.simulate(rest, np.zeros(4))
    free_model = model.simulate(rest) - model.simulate(rest, np.zeros(4))
    np.testing.assert_allclose(free_model, free_true, atol=1e-6)
    y2 = true.simulate(u, rng.standard_normal(4))
    np.testing.assert_allclose(model.simulate(u, model.estimate_initial_state(y2, u)), y2, atol=1e-6)
    without = sysid.identify(y, u, order=4, estimate_x0=False)
    assert not without.x0.any()
    assert fit_percent(y, without.simulate(u)).mean() < fit_percent(y, model.simulate(u)).mean() - 1.0


def test_joint_identification_of_three_clips():
    rng = np.random.default_rng(60)
    true = known_system(rng, EIGENVALUES, 1, 3)
    us = [input_signal(rng, length, 1, 0.0) for length in (150, 200, 120)]
    x0s = [rng.standard_normal(4) * 3 for _ in us]
    ys = [true.simulate(u, x0) for u, x0 in zip(us, x0s)]
    joint = sysid.identify(ys, us, order=4)
    np.testing.assert_allclose(sorted_eigenvalues(joint.A), sorted_eigenvalues(true.A), atol=1e-6)
    np.testing.assert_allclose(markov(joint, 5), markov(true, 5), atol=1e-6)
    for k, (y, u) in enumerate(zip(ys, us)):
        x0 = np.asarray(joint.diagnostics["x0_per_clip"][k])
        assert fit_percent(y, joint.simulate(u, x0)).min() > 99.9
        assert fit_percent(y, joint.simulate(u, joint.estimate_initial_state(y, u))).min() > 99.9
    np.testing.assert_allclose(joint.x0, joint.diagnostics["x0_per_clip"][0])
    concatenated = sysid.identify(np.vstack(ys), np.vstack(us), order=4)  # jumps between clips
    error_joint = np.abs(sorted_eigenvalues(joint.A) - sorted_eigenvalues(true.A)).max()
    error_concatenated = np.abs(sorted_eigenvalues(concatenated.A) - sorted_eigenvalues(true.A)).max()
    assert error_concatenated > 100 * max(error_joint, 1e-12)


def test_block_hankel_and_data_matrix_stay_inside_clips():
    x = np.arange(12.0).reshape(6, 2)
    H = sysid.block_hankel(x, 3)
    assert H.shape == (6, 4)
    np.testing.assert_array_equal(H[:, 1], np.r_[x[1], x[2], x[3]])
    ys = [np.full((7, 1), 1.0), np.full((5, 1), 2.0)]
    us = [np.zeros((7, 0)), np.zeros((5, 0))]
    D = sysid.data_matrix(ys, us, 2)  # windows of 4 frames: 4 + 2 columns
    assert D.shape == (1 + 4, 6)
    values = D[1:]
    assert all(np.unique(column).size == 1 for column in values.T)  # never mixes the two clips
    np.testing.assert_array_equal(values[0], [1, 1, 1, 1, 2, 2])


def test_output_only_identification_of_damped_oscillators():
    t = np.arange(400)
    y = np.column_stack([np.exp(-0.01 * t) * np.cos(0.2 * t), np.exp(-0.02 * t) * np.sin(0.5 * t + 1),
                         0.5 * np.exp(-0.01 * t) * np.cos(0.2 * t + 0.3)]) + np.array([1.0, -2.0, 3.0])
    for u in (None, np.zeros((400, 0))):
        model = sysid.identify(y, u, order=4)
        assert model.B.shape == (4, 0) and model.D.shape == (3, 0) and model.n_inputs == 0
        assert fit_percent(y, model.simulate(n_frames=400)).min() > 99.9
        np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(model.A))),
                                   np.exp([-0.02, -0.02, -0.01, -0.01]), atol=1e-6)
    assert sysid.identify(y).n_states == 4


def test_constant_channels_and_inputs():
    rng = np.random.default_rng(80)
    true = known_system(rng, EIGENVALUES, 2, 3)
    u = input_signal(rng, 300, 2, 0.0)
    y = true.simulate(u)
    y_padded = np.column_stack([np.full(300, 7.5), y[:, 0], np.zeros(300), y[:, 1:]])
    u_padded = np.column_stack([u[:, 0], np.full(300, -3.0), u[:, 1]])
    model = sysid.identify(y_padded, u_padded, order=4)
    y_hat = model.simulate(u_padded)
    assert np.isfinite(y_hat).all() and np.isfinite(model.C).all()
    np.testing.assert_allclose(y_hat[:, 0], 7.5, atol=1e-9)
    np.testing.assert_allclose(y_hat[:, 2], 0.0, atol=1e-9)
    assert not model.B[:, 1].any() and not model.C[[0, 2]].any()
    assert fit_percent(y, y_hat[:, [1, 3, 4]]).min() > 99.9
    assert model.diagnostics["constant_outputs"] == [0, 2] and model.diagnostics["constant_inputs"] == [1]
    flat = sysid.identify(np.full((50, 2), 3.0), u[:50])
    assert flat.n_states == 0 and np.allclose(flat.simulate(u[:50]), 3.0)


def test_rank_deficient_and_sine_inputs():
    rng = np.random.default_rng(90)
    true = known_system(rng, (0.8, 0.6 + 0.3j), 1, 2)
    t = np.arange(400)
    sine = np.sin(2 * np.pi * t / 37.0)[:, None] + 0.3 * np.sin(2 * np.pi * t / 11.0)[:, None]
    y = true.simulate(sine)
    model = sysid.identify(y, sine, order=3)
    assert fit_percent(y, model.simulate(sine)).min() > 99.9
    doubled = np.column_stack([sine, 2 * sine])  # rank 1 input with two channels
    model = sysid.identify(y, doubled, order=3)
    assert np.isfinite(model.B).all() and fit_percent(y, model.simulate(doubled)).min() > 99.9


def test_as_many_inputs_as_outputs_93():
    rng = np.random.default_rng(100)
    true = known_system(rng, EIGENVALUES, 93, 93)
    u = input_signal(rng, 600, 93, 0.0)
    y = true.simulate(u)
    model = sysid.identify(y, u, order=4)
    assert model.diagnostics["horizon"] == 2
    np.testing.assert_allclose(markov(model, 3), markov(true, 3), atol=1e-6)
    assert fit_percent(y, model.simulate(u)).min() > 99.9


def test_modal_and_direct_normal_equations_agree():
    rng = np.random.default_rng(110)
    true = known_system(rng, EIGENVALUES, 2, 3)
    us = [rng.standard_normal((60, 2)), rng.standard_normal((40, 2))]
    ys = [rng.standard_normal((60, 3)), rng.standard_normal((40, 3))]
    basis = sysid._column_space(np.vstack(us)).basis
    modal = sysid._modal_basis(true.A)
    gram_m, rhs_m, V, series = sysid._normal_equations_modal(true.A, true.C, ys, us, 2, basis, modal)
    gram_d, rhs_d, _ = sysid._normal_equations_direct(true.A, true.C, ys, us, 2, basis)
    theta_m = np.linalg.solve(gram_m, rhs_m).reshape(4, 4)
    theta_d = np.linalg.solve(gram_d, rhs_d).reshape(4, 4)
    np.testing.assert_allclose(V @ theta_m, theta_d, rtol=1e-7, atol=1e-9)
    # the kept series give the states of those parameters without a second recursion
    B, x0s = V @ theta_m[:, :2], (V @ theta_m[:, 2:]).T
    np.testing.assert_allclose(sysid._modal_states(series, theta_m, modal), sysid._clip_states(true.A, B, x0s, us),
                               rtol=1e-10, atol=1e-10)


def test_estimate_bdx0_returns_the_states_of_its_parameters():
    rng = np.random.default_rng(111)
    true = known_system(rng, EIGENVALUES, 2, 3)
    us = [np.c_[rng.standard_normal((80, 2)), np.ones(80)], np.c_[rng.standard_normal((50, 2)), np.ones(50)]]
    ys = [rng.standard_normal((80, 3)), rng.standard_normal((50, 3))]
    direct = np.ones(3, dtype=bool)
    assert sysid._modal_basis(true.A) is not None
    B, D, x0s, states = sysid.estimate_bdx0(true.A, true.C, ys, us, direct, True)
    np.testing.assert_allclose(states, sysid._clip_states(true.A, B, x0s, us), rtol=1e-9, atol=1e-9)


def test_least_squares_by_normal_equations_matches_the_svd_and_falls_back_when_ill_conditioned():
    rng = np.random.default_rng(112)
    regressor = rng.standard_normal((300, 6)) * np.array([1e-3, 1.0, 10.0, 1e3, 1.0, 0.1])
    target = rng.standard_normal((300, 4))
    np.testing.assert_allclose(sysid._ridge_lstsq(regressor, target),
                               np.linalg.lstsq(regressor, target, rcond=None)[0], rtol=1e-10, atol=1e-12)
    penalty = np.full(6, 2.0)
    stacked = np.vstack([regressor, np.diag(np.sqrt(penalty))])
    np.testing.assert_allclose(sysid._ridge_lstsq(regressor, target, penalty),
                               np.linalg.lstsq(stacked, np.vstack([target, np.zeros((6, 4))]), rcond=None)[0],
                               rtol=1e-10, atol=1e-12)
    collinear = np.c_[regressor, regressor[:, 1]]  # rank 6 of 7: the minimum-norm solution, by the SVD
    assert sysid._normal_equations_solution(collinear, target) is None
    np.testing.assert_allclose(sysid._ridge_lstsq(collinear, target),
                               np.linalg.lstsq(collinear, target, rcond=None)[0], atol=1e-10)


def test_horizon_rule():
    assert sysid.choose_horizon([2000], 1, 1, 24) == 30
    assert sysid.choose_horizon([2000], 93, 93, 16) == 3
    assert sysid.choose_horizon([400], 30, 30, 16) == 3
    assert sysid.choose_horizon([30], 1, 1, 4) == 5  # the largest well-posed one
    assert sysid.choose_horizon([10], 93, 93, 4) == 2  # never below i_min


def test_bad_inputs_name_the_problem():
    rng = np.random.default_rng(120)
    y, u = rng.standard_normal((100, 3)), rng.standard_normal((100, 1))
    bad = y.copy()
    bad[17, 2] = np.nan
    with pytest.raises(ValueError, match=r"y \(clip 1\) is nan at frame 17, channel 2"):
        sysid.identify([y, bad], [u, u])
    with pytest.raises(ValueError, match="y has 100 frames but u has 99"):
        sysid.identify(y, u[:99])
    with pytest.raises(ValueError, match="dtype"):
        sysid.identify(y.astype(complex), u)
    with pytest.raises(ValueError, match="empty"):
        sysid.identify(np.zeros((0, 3)), None)
    with pytest.raises(ValueError, match=r"unknown method 'pem'; valid choices are \('moesp', 'n4sid', 'cva'\)"):
        sysid.identify(y, u, method="pem")
    with pytest.raises(ValueError, match="order 40 is larger than allowed: at most"):
        sysid.identify(y, u, order=40, horizon=5)
    with pytest.raises(ValueError, match="the clip has 50 frames; identification needs at least 92 frames"):
        sysid.identify(y[:50], u[:50], order=2, horizon=30)  # 2 i + i m + n
    with pytest.raises(ValueError, match="2 clips but u has 1"):
        sysid.identify([y, y], [u])
    with pytest.raises(ValueError, match="both be lists"):
        sysid.identify([y], u)
    with pytest.raises(ValueError, match="clip 1 has 2 outputs"):
        sysid.identify([y, y[:, :2]], [u, u])
    with pytest.raises(ValueError, match="order must be"):
        sysid.identify(y, u, order=-1)
    with pytest.raises(ValueError, match="horizon must be"):
        sysid.identify(y, u, horizon=1)
    with pytest.raises(ValueError, match="at least 7 frames"):
        sysid.identify(y[:3], u[:3], order=1)
    with pytest.raises(ValueError, match="clip 1 has 1 frame; identification needs at least 7 frames"):
        sysid.identify([y, y[:1]], [u, u[:1]])  # a single frame is all constant channels: still refused


def test_inputs_are_not_mutated():
    rng = np.random.default_rng(130)
    y, u = rng.standard_normal((80, 2)), rng.standard_normal((80, 1))
    y_copy, u_copy = y.copy(), u.copy()
    sysid.identify(y, u, order=2)
    np.testing.assert_array_equal(y, y_copy)
    np.testing.assert_array_equal(u, u_copy)


def test_minimum_frames_follows_the_column_rule():
    assert sysid.minimum_frames(3, 1, 2, 30) == 92  # 2 i + i m + n
    assert sysid.minimum_frames(93, 93) == 2 * 2 + 2 * 93 + 1  # auto: n = 1, i = 2
    assert sysid.minimum_frames(1, 0, 4) == 2 * 5 + 4  # i = ceil(4 / 1) + 1
    rng = np.random.default_rng(7)
    for m in (0, 2):
        T = sysid.minimum_frames(3, m, 2)
        y, u = rng.standard_normal((T, 3)), rng.standard_normal((T, m)) if m else None
        with pytest.warns(sysid.IdentificationWarning, match="ill-posed"):
            assert sysid.identify(y, u, order=2).n_states == 2  # the minimum itself is accepted
        with pytest.raises(ValueError, match=f"at least {T} frames"):
            sysid.identify(y[:-1], None if u is None else u[:-1], order=2)


def test_warnings_are_diagnostics_too():
    rng = np.random.default_rng(8)
    y, u = rng.standard_normal((400, 3)), rng.standard_normal((400, 1))
    model = sysid.identify(y, u, order=2)
    assert model.diagnostics["warnings"] == []  # well-posed, nothing to say
    with pytest.warns(sysid.IdentificationWarning) as caught:
        short = sysid.identify(y[:40], u[:40])
    assert short.diagnostics["warnings"] == [str(w.message) for w in caught]
    assert "40 frames" not in short.diagnostics["warnings"][0] and "columns for" in short.diagnostics["warnings"][0]


def test_a_failed_cholesky_is_reported():
    notes = []
    gram = np.array([[1.0, 2.0], [2.0, 1.0]])  # indefinite: Cholesky fails
    solution = sysid._solve_symmetric(gram, np.array([1.0, 0.0]), notes)
    assert np.isfinite(solution).all() and len(notes) == 1 and "Cholesky failed" in notes[0]
    assert sysid._solve_symmetric(np.eye(2), np.ones(2), notes) .tolist() == pytest.approx([1.0, 1.0])
    assert len(notes) == 1


def test_a_coarsened_order_grid_is_reported(monkeypatch):
    monkeypatch.setattr(sysid, "CANDIDATE_BUDGET", 1.0)
    rng = np.random.default_rng(9)
    with pytest.warns(sysid.IdentificationWarning, match="order grid coarsened"):
        model = sysid.identify(rng.standard_normal((300, 4)), rng.standard_normal((300, 1)))
    assert any("order grid coarsened" in text for text in model.diagnostics["warnings"])


def test_a_stabilisation_that_gives_up_is_reported(monkeypatch):
    A = np.diag([1.5, 0.5])
    assert sysid._stabilised(np.diag([0.5, 0.2]))[1:] == (False, [])
    fixed, stabilised, notes = sysid._stabilised(A)
    assert stabilised and notes == [] and np.max(np.abs(np.linalg.eigvals(fixed))) <= sysid.STABLE_RADIUS
    monkeypatch.setattr(sysid, "stabilise", lambda matrix: matrix)  # as if every scaling failed
    _, stabilised, notes = sysid._stabilised(A)
    assert stabilised and len(notes) == 1 and "stabilise gave up at order 2: spectral radius 1.5" in notes[0]


def test_order_zero_is_the_static_least_squares_model(tmp_path):
    rng = np.random.default_rng(4)
    u = rng.normal(size=(200, 3))
    gain = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, 1.0]])
    y = u @ gain.T + np.array([4.0, -1.0]) + 0.01 * rng.normal(size=(200, 2))
    model = sysid.identify(y, u, order=0)
    assert model.n_states == 0 and model.diagnostics["order_rule"] == "static (no states)"
    np.testing.assert_allclose(model.D, gain, atol=0.01)
    np.testing.assert_allclose(model.simulate(u), y, atol=0.05)
    assert model.estimate_initial_state(y[:5], u[:5]).shape == (0,)
    assert np.isfinite(model.diagnostics["fit"]) and model.diagnostics["fit"] > 99.0
    path = tmp_path / "static.json"
    lds.save(model, path)
    np.testing.assert_array_equal(lds.load(path).simulate(u), model.simulate(u))
    # shared with the dynamic orders in one call, and without feedthrough it is the mean
    models = sysid.identify_orders(y, u, orders=(0, 2))
    assert sorted(models) == [0, 2] and models[0].n_states == 0
    flat = sysid.identify(y, u, order=0, feedthrough=False)
    np.testing.assert_allclose(flat.simulate(u), np.broadcast_to(y.mean(axis=0), y.shape), atol=1e-9)


def test_scalings_weigh_channels_before_the_svd():
    rng = np.random.default_rng(7)
    t = np.arange(300)
    u = np.sin(0.1 * t)[:, None]
    big = 30.0 * np.sin(0.1 * t + 0.5)
    jitter = 0.05 * rng.normal(size=t.size)  # a finger's noise: tiny, and nothing to do with u
    y = np.column_stack([big, jitter])
    by_channel = sysid.identify(y, u, order=2, scaling="channel")
    by_block = sysid.identify(y, u, order=2, scaling="block")
    floored = sysid.identify(y, u, order=2, scaling="floor")
    # with one scale for the block the jitter no longer weighs as much as the signal
    def error(model):
        return np.sqrt(np.mean((model.simulate(u)[:, 0] - big) ** 2))

    assert error(by_block) <= error(by_channel) + 1e-9
    assert error(floored) <= error(by_channel) + 1e-9
    # equal spreads: every scaling is the same model
    even = np.column_stack([np.sin(0.1 * t + 0.5), np.cos(0.1 * t + 0.2)]) * 5.0
    a, b = sysid.identify(even, u, order=2), sysid.identify(even, u, order=2, scaling="block")
    np.testing.assert_allclose(a.simulate(u), b.simulate(u), atol=1e-6)
    with pytest.raises(ValueError, match="unknown scaling 'max'"):
        sysid.identify(y, u, order=2, scaling="max")


def _factor_invariants(lq):
    """What every later step reads of an LQ: the Gram matrices of L1 and L2 (its bases and signs are free)."""
    return lq.L1 @ lq.L1.T, lq.L2 @ lq.L2.T


def test_streamed_lq_equals_the_data_matrix_factor(monkeypatch):
    rng = np.random.default_rng(140)
    lengths, p, m, i = (230, 171, 95), 3, 2, 4
    ys = [rng.normal(size=(n, p)).cumsum(0) for n in lengths]
    us = [np.c_[np.sin(np.arange(n) / 7.0), rng.normal(size=(n, m - 1))] for n in lengths]
    whole = sysid.lq_factor(sysid.data_matrix(ys, us, i), 1 + i * m, i * (m + p))
    for chunk in (16, 50, 4096):  # several chunks per clip, a partial last one, one chunk per clip
        monkeypatch.setattr(sysid, "LQ_CHUNK_COLUMNS", chunk)
        streamed = sysid.lq_factor_of_clips(ys, us, i)
        scale = np.abs(whole.L1).max() ** 2
        for a, b in zip(_factor_invariants(whole), _factor_invariants(streamed)):
            np.testing.assert_allclose(a, b, atol=1e-12 * scale)


def test_a_sine_inputs_past_adds_no_rounding_directions():
    # The past of a sine lies in the span of its future: after projecting off [1; U_f] its rows are
    # rounding noise. Reordering the data matrix's columns changes only that noise, so the weighted
    # SVD must not change (a QR made the noise directions of its own and Y_f's part along them moved L32).
    rng = np.random.default_rng(150)
    t = np.arange(400)
    u = np.sin(0.1 * t)[:, None]
    y = np.column_stack([30.0 * np.sin(0.1 * t + 0.5), 0.05 * rng.normal(size=t.size)])
    i = 10
    H = sysid.data_matrix([y], [u], i)
    order = rng.permutation(H.shape[1])
    for method in sysid.METHODS:
        s = sysid.weighted_svd(sysid.lq_factor(H, 1 + i, 3 * i), method)[1]
        shuffled = sysid.weighted_svd(sysid.lq_factor(H[:, order], 1 + i, 3 * i), method)[1]
        np.testing.assert_allclose(s[:4], shuffled[:4], rtol=1e-6, err_msg=method)


def test_chunked_unit_responses_give_the_same_normal_equations(monkeypatch):
    rng = np.random.default_rng(160)
    true = known_system(rng, EIGENVALUES, 2, 3)
    us = [rng.standard_normal((60, 2)), rng.standard_normal((41, 2))]
    ys = [rng.standard_normal((60, 3)), rng.standard_normal((41, 3))]
    basis = sysid._column_space(np.vstack(us)).basis
    whole = sysid._normal_equations_direct(true.A, true.C, ys, us, 2, basis)
    monkeypatch.setattr(sysid, "_RESPONSE_CELLS", 7 * 4 * 4 * 4)  # 7 frames at a time
    chunked = sysid._normal_equations_direct(true.A, true.C, ys, us, 2, basis)
    np.testing.assert_allclose(chunked[0], whole[0], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(chunked[1], whole[1], rtol=1e-10, atol=1e-10)


def test_identification_memory_does_not_hold_the_data_matrix():
    import tracemalloc
    rng = np.random.default_rng(170)
    n, p = 12000, 12
    t = np.arange(n) / 120.0
    y = np.stack([np.sin(2 * np.pi * (1 + 0.1 * k) * t + k) for k in range(p)], 1) + 0.05 * rng.normal(size=(n, p))
    u = np.stack([np.sin(2 * np.pi * (1 + 0.1 * k) * t + k + 0.3) for k in range(p)], 1)
    tracemalloc.start()
    try:
        model = sysid.identify(y, u, order=6, horizon=20)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    data_matrix_bytes = (1 + 2 * 20 * 2 * p) * (n - 39) * 8  # 92 MB: what forming H alone would take
    assert model.n_states == 6
    assert peak < 0.5 * data_matrix_bytes, f"peak {peak / 2 ** 20:.0f} MiB"


def test_a_full_rank_triangular_factor_is_sliced_and_equals_the_data_matrix_factor(monkeypatch):
    # generic inputs: both diagonal triangles have full rank, so no row-space SVD is needed
    rng = np.random.default_rng(141)
    lengths, p, m, i = (230, 171, 95), 3, 2, 4
    ys = [rng.normal(size=(n, p)).cumsum(0) for n in lengths]
    us = [rng.normal(size=(n, m)) for n in lengths]
    whole = sysid.lq_factor(sysid.data_matrix(ys, us, i), 1 + i * m, i * (m + p))

    def general(*args, **kwargs):
        raise AssertionError("the general path was taken for a full-rank factor")

    monkeypatch.setattr(sysid, "_lq_from_factor", general)
    streamed = sysid.lq_factor_of_clips(ys, us, i)
    scale = np.abs(whole.L1).max() ** 2
    for a, b in zip(_factor_invariants(whole), _factor_invariants(streamed)):
        np.testing.assert_allclose(a, b, atol=1e-12 * scale)
    past = streamed.n_past
    assert np.allclose(np.triu(streamed.L2[:past, :past], 1), 0.0)  # L22 stays lower-triangular


def test_a_triangle_is_proven_of_full_rank_only_when_it_is():
    rng = np.random.default_rng(142)
    well = np.tril(rng.normal(size=(40, 40))) + 5.0 * np.eye(40)
    assert sysid._proven_full_rank(well)
    deficient = well.copy()
    deficient[7] = 0.5 * deficient[3]  # row 7 in the span of row 3: rank 39
    assert not sysid._proven_full_rank(np.tril(deficient))
    for pivot in (1e-8, 1e-13, 0.0):  # the proof never claims a triangle whose singular values fail the rule
        near = well.copy()
        near[9, 9] = pivot
        s = np.linalg.svd(near, compute_uv=False)
        assert not sysid._proven_full_rank(near) or s[-1] > sysid._RANK_RTOL * s[0]
    assert sysid._proven_full_rank(np.zeros((0, 0)))


def test_a_factor_whose_first_block_alone_has_full_rank_equals_the_data_matrix_factor():
    # generic inputs but a repeated output channel: block 1 is proven, W_p is rank-deficient
    rng = np.random.default_rng(145)
    lengths, m, i = (230, 171, 95), 2, 4
    ys = []
    for n in lengths:
        y = rng.normal(size=(n, 2)).cumsum(0)
        ys.append(np.c_[y, y[:, :1]])
    us = [rng.normal(size=(n, m)) for n in lengths]
    p = 3
    whole = sysid.lq_factor(sysid.data_matrix(ys, us, i), 1 + i * m, i * (m + p))
    streamed = sysid.lq_factor_of_clips(ys, us, i)
    scale = np.abs(whole.L1).max() ** 2
    for a, b in zip(_factor_invariants(whole), _factor_invariants(streamed)):
        np.testing.assert_allclose(a, b, atol=1e-10 * scale)
    for method in sysid.METHODS:
        np.testing.assert_allclose(sysid.weighted_svd(streamed, method)[1][:6],
                                   sysid.weighted_svd(whole, method)[1][:6], rtol=1e-6, err_msg=method)


def test_the_feedthrough_least_squares_equals_lstsq():
    rng = np.random.default_rng(143)
    u = np.c_[rng.normal(size=(300, 3)), np.ones(300)]
    target = rng.normal(size=(300, 5))
    space = sysid._column_space(u)
    np.testing.assert_allclose(space.least_squares(target), np.linalg.lstsq(u, target, rcond=None)[0], atol=1e-12)
    rank_deficient = np.c_[u, u[:, :1]]  # a repeated column: the minimum-norm solution, as lstsq's
    np.testing.assert_allclose(sysid._column_space(rank_deficient).least_squares(target),
                               np.linalg.lstsq(rank_deficient, target, rcond=None)[0], atol=1e-10)


def test_left_singular_vectors_of_a_wide_matrix_equal_the_svds():
    rng = np.random.default_rng(144)
    for shape in ((30, 70), (12, 12), (20, 5)):
        matrix = rng.normal(size=shape)
        U, s = sysid._left_singular_vectors(matrix)
        U_svd, s_svd, _ = np.linalg.svd(matrix, full_matrices=False)
        np.testing.assert_allclose(s, s_svd, rtol=1e-12)
        np.testing.assert_allclose(np.abs(U.T @ U_svd), np.eye(len(s)), atol=1e-8)  # the same vectors up to sign


def test_more_clips_add_columns_not_rows_to_the_automatic_horizon():
    one = sysid.choose_horizon([400], 3, 3, 8)
    assert sysid.choose_horizon([400, 400, 400], 3, 3, 8) == one  # three such clips: the same horizon
    assert sysid.choose_horizon([300, 500], 3, 3, 8) == one  # the average clip decides
    assert sysid.choose_horizon([200, 200], 3, 3, 8) < one
