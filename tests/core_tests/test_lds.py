"""LDS model type: simulation, initial state, block combination, plain-data files."""

import json

import numpy as np
import pytest
import scipy.signal

from core.lds import LDS, combine_blocks, load, save


def random_lds(rng, n, m, p, rho=0.9):
    A = rng.standard_normal((n, n))
    A *= rho / np.max(np.abs(np.linalg.eigvals(A)))
    return LDS(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)),
               rng.standard_normal(n), rng.standard_normal(p), rng.standard_normal(m), dt=1 / 120,
               diagnostics={"method": "test", "singular_values": [3.0, 2.0, 1e-3]})


def test_simulate_matches_scipy_dlsim_with_offsets():
    rng = np.random.default_rng(1)
    lds = random_lds(rng, 4, 2, 3)
    u = rng.standard_normal((50, 2))
    _, expected, _ = scipy.signal.dlsim((lds.A, lds.B, lds.C, lds.D, 1.0), u - lds.input_offset, x0=lds.x0)
    np.testing.assert_allclose(lds.simulate(u), expected + lds.output_offset, rtol=1e-12, atol=1e-12)
    assert lds.simulate(u).shape == (50, 3)
    assert (lds.n_states, lds.n_inputs, lds.n_outputs) == (4, 2, 3)
    assert lds.is_stable and lds.spectral_radius == pytest.approx(0.9)


def test_output_only_model_needs_n_frames():
    rng = np.random.default_rng(2)
    lds = random_lds(rng, 3, 0, 2)
    y = lds.simulate(n_frames=20)
    assert y.shape == (20, 2)
    np.testing.assert_allclose(lds.simulate(np.zeros((20, 0))), y)
    with pytest.raises(ValueError, match="n_frames"):
        lds.simulate()


def test_estimate_initial_state_recovers_x0():
    rng = np.random.default_rng(3)
    lds = random_lds(rng, 5, 2, 4)
    u = rng.standard_normal((80, 2))
    x0 = rng.standard_normal(5)
    y = lds.simulate(u, x0)
    np.testing.assert_allclose(lds.estimate_initial_state(y, u), x0, rtol=1e-8, atol=1e-8)
    with pytest.raises(ValueError, match="frames"):
        lds.estimate_initial_state(y, u[:-1])


def test_validation_names_shapes():
    rng = np.random.default_rng(4)
    good = random_lds(rng, 2, 1, 1)
    with pytest.raises(ValueError, match=r"B has shape \(2, 3\), expected \(2, 1\)"):
        LDS(good.A, np.zeros((2, 3)), good.C, good.D, good.x0, good.output_offset, good.input_offset)
    with pytest.raises(ValueError, match="NaN or inf"):
        LDS(good.A * np.nan, good.B, good.C, good.D, good.x0, good.output_offset, good.input_offset)
    with pytest.raises(ValueError, match=r"u has shape \(10, 2\), expected \(n_frames, 1\)"):
        good.simulate(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="dtype"):
        good.simulate(np.array([["a"]]))


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_save_load_round_trip_is_exact(tmp_path, suffix):
    rng = np.random.default_rng(5)
    lds = random_lds(rng, 6, 2, 5)
    path = tmp_path / f"model{suffix}"
    save(lds, path)
    loaded = load(path)
    u = rng.standard_normal((40, 2))
    np.testing.assert_array_equal(loaded.simulate(u), lds.simulate(u))
    for name in ("A", "B", "C", "D", "x0", "output_offset", "input_offset"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(lds, name))
    assert loaded.dt == lds.dt and loaded.diagnostics == lds.diagnostics


def test_npz_is_plain_data(tmp_path):
    rng = np.random.default_rng(6)
    lds = random_lds(rng, 2, 0, 3)  # empty B and D keep their shapes
    save(lds, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as archive:
        assert archive["B"].shape == (2, 0)
        assert json.loads(str(archive["diagnostics"]))["method"] == "test"
    assert load(tmp_path / "m.npz").D.shape == (3, 0)


def test_save_load_errors(tmp_path):
    rng = np.random.default_rng(7)
    with pytest.raises(ValueError, match="suffix"):
        save(random_lds(rng, 1, 1, 1), tmp_path / "m.pkl")
    (tmp_path / "bad.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="missing"):
        load(tmp_path / "bad.json")


def test_combine_blocks_reproduces_each_block():
    rng = np.random.default_rng(8)
    first, second = random_lds(rng, 3, 1, 2), random_lds(rng, 2, 2, 3)
    second = LDS(second.A, second.B, second.C, second.D, second.x0, second.output_offset,
                 np.r_[first.input_offset, second.input_offset[1]], dt=first.dt)  # shares input 0 with the first block
    outputs, inputs = [np.array([4, 0]), np.array([1, 3, 2])], [np.array([0]), np.array([0, 1])]
    combined = combine_blocks([first, second], outputs, inputs, n_outputs=5, n_inputs=2)
    u = rng.standard_normal((30, 2))
    y = combined.simulate(u)
    np.testing.assert_allclose(y[:, outputs[0]], first.simulate(u[:, [0]]), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(y[:, outputs[1]], second.simulate(u), rtol=1e-12, atol=1e-12)
    assert combined.n_states == 5 and combined.is_stable
    assert combined.diagnostics["blocks"][0]["method"] == "test"


def test_combine_blocks_errors():
    rng = np.random.default_rng(9)
    first, second = random_lds(rng, 2, 1, 2), random_lds(rng, 2, 1, 2)
    with pytest.raises(ValueError, match=r"covered twice: \[1\], not covered: \[3\]"):
        combine_blocks([first, second], [[0, 1], [1, 2]], [[0], [1]], 4, 2)
    with pytest.raises(ValueError, match="different input offset"):
        combine_blocks([first, second], [[0, 1], [2, 3]], [[0], [0]], 4, 1)
    with pytest.raises(ValueError, match="out of range"):
        combine_blocks([first, second], [[0, 1], [2, 9]], [[0], [1]], 4, 2)
    with pytest.raises(ValueError, match="2 systems, 1 output"):
        combine_blocks([first, second], [[0, 1]], [[0], [1]], 4, 2)


def test_a_diverging_simulation_is_an_error_not_inf():
    model = LDS(np.array([[30.0]]), np.zeros((1, 0)), np.ones((1, 1)), np.zeros((1, 0)), np.ones(1),
                np.zeros(1), np.zeros(0))
    assert np.isfinite(model.simulate(n_frames=200)).all()  # 30^199 is still a float
    with pytest.raises(ValueError, match=r"simulation diverged: output not finite from frame 2\d\d of 400 "
                                         r"\(spectral radius 30\)"):
        model.simulate(n_frames=400)


@pytest.mark.parametrize("n_frames", [95, 96, 97, 400, 1001, 4099])
@pytest.mark.parametrize("n_states", [1, 5, 24])
def test_long_simulations_are_lifted_with_the_recursions_result(n_frames, n_states):
    """Chunks of ~sqrt(frames) (any remainder) give the frame-by-frame recursion's states to rounding."""
    from core.lds import _state_sequence, _stepped_state_sequence
    rng = np.random.default_rng(n_frames + n_states)
    A = rng.standard_normal((n_states, n_states))
    A *= 0.999 / np.max(np.abs(np.linalg.eigvals(A)))
    forcing, x0 = rng.standard_normal((n_frames, n_states)), rng.standard_normal(n_states)
    expected = _stepped_state_sequence(A, forcing, x0)
    np.testing.assert_allclose(_state_sequence(A, forcing, x0), expected, rtol=0, atol=1e-11 * np.abs(expected).max())


def test_a_lifted_power_that_overflows_falls_back_to_the_recursion():
    """A^K beyond float range but a zero start and zero forcing: zeros, not inf * 0 = NaN."""
    model = LDS(np.array([[1e4]]), np.zeros((1, 0)), np.ones((1, 1)), np.zeros((1, 0)), np.zeros(1),
                np.zeros(1), np.zeros(0))
    np.testing.assert_array_equal(model.simulate(n_frames=10_000), 0.0)
