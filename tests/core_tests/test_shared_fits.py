"""The fast paths of the order validation give what the plain ones give: models fitted when first read,
the ascending search that stops early, per-clip models kept from their validation fold, folds fitted in
threads. Results only: no test here measures time."""

import numpy as np
import pytest

from core import blas_threads, experiment, sysid, validation

WARM = 6
INPUTS = ("median", "sine")


def _errors(result, evaluation):
    table = result.results if evaluation == "reconstruction" else result.generated
    return {key: (item.rotation_rmse_deg, item.geodesic_rmse_deg, dict(item.block_orders), item.order_validation)
            for key, item in table.items()}


def _assert_same(first: dict, second: dict) -> None:
    """Two :func:`_errors` tables agree: the same orders chosen, errors equal to rounding (factorisations in one
    thread or two round differently; a clip that is its own input has errors near 1e-10 deg). Validation curves are
    not compared: a held-out generation by an ill-conditioned fit amplifies that rounding to several per cent."""
    assert first.keys() == second.keys()
    for key, (rotation, geodesic, orders, choices) in first.items():
        other = second[key]
        assert orders == other[2] and (rotation, geodesic) == pytest.approx(other[:2], rel=1e-6, abs=1e-6)
        assert {block: choice["order"] for block, choice in choices.items()} == \
            {block: choice["order"] for block, choice in other[3].items()}


def _run(group, **options):
    return experiment.run(group, inputs=INPUTS, evaluate=("reconstruction", "generation"), warm_frames=WARM,
                          max_order=6, **options)


@pytest.fixture(scope="module")
def fast(walk_group):
    return _run(walk_group)


def test_order_models_are_fitted_when_first_read_and_equal_identify(walk_group):
    ys = [clip.values[:, :6] for clip in walk_group[:2]]
    models = sysid.identify_orders(ys, None, orders=(0, 1, 2, 3))
    assert list(models) == [0, 1, 2, 3] and len(models) == 4 and 2 in models and 7 not in models
    assert models._pending == {1, 2, 3}  # the static model is made at once, the others wait
    second = models[2]
    assert models._pending == {1, 3} and models[2] is second  # fitted once
    alone = sysid.identify(ys, None, order=2, horizon=second.diagnostics["horizon"])
    np.testing.assert_array_equal(second.simulate(n_frames=50), alone.simulate(n_frames=50))


def test_reconstruction_keeps_the_validation_folds_models(walk_group, fast, monkeypatch):
    """Per-clip reconstruction identifies nothing after the validation when every fold's horizon is the one
    identify would choose, and gives exactly what identifying again gives."""
    calls = []
    original = sysid.identify
    monkeypatch.setattr(experiment.sysid, "identify", lambda *a, **k: calls.append(1) or original(*a, **k))
    kept = experiment.run(walk_group, inputs=INPUTS, max_order=6)
    assert not calls  # every fold's horizon is the one identify chooses on these clips
    monkeypatch.setattr(experiment.Experiment, "_kept_fold_model", lambda *args: None)
    again = experiment.run(walk_group, inputs=INPUTS, max_order=6)
    assert len(calls) == len(walk_group) * len(INPUTS) * len(kept.blocks)
    _assert_same(_errors(kept, "reconstruction"), _errors(again, "reconstruction"))
    _assert_same(_errors(fast, "reconstruction"), _errors(kept, "reconstruction"))


def test_the_early_stopping_search_chooses_what_the_full_search_chooses(walk_group, fast, monkeypatch):
    """Its curve is the full curve's first orders, with the same values, and the choice is the same."""
    monkeypatch.setattr(validation, "ORDER_SEARCH_PATIENCE", len(validation.ORDER_CANDIDATES) + 2)
    full = _run(walk_group)
    for evaluation in ("reconstruction", "generation"):
        for key, (rotation, geodesic, orders, choices) in _errors(fast, evaluation).items():
            full_rotation, full_geodesic, full_orders, full_choices = _errors(full, evaluation)[key]
            assert orders == full_orders and (rotation, geodesic) == pytest.approx((full_rotation, full_geodesic),
                                                                                   rel=1e-6, abs=1e-12)
            for block, choice in choices.items():
                curve, full_curve = choice["curve"], full_choices[block]["curve"]
                assert choice["order"] == full_choices[block]["order"]
                assert list(curve) == list(full_curve)[:len(curve)]
                assert curve == pytest.approx({n: full_curve[n] for n in curve}, rel=1e-6)


def test_folds_fitted_in_threads_give_the_sequential_results(walk_group, fast, monkeypatch):
    monkeypatch.setattr(blas_threads, "worker_count", lambda: 1)
    sequential = _run(walk_group)
    monkeypatch.setattr(blas_threads, "worker_count", lambda: 2)
    threaded = _run(walk_group)
    for evaluation in ("reconstruction", "generation"):
        _assert_same(_errors(threaded, evaluation), _errors(sequential, evaluation))
        _assert_same(_errors(threaded, evaluation), _errors(fast, evaluation))


@pytest.mark.parametrize("variable", ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"])
def test_a_process_told_to_use_one_thread_computes_in_one(monkeypatch, variable):
    """Dask starts its worker processes with both variables at 1: the core then adds no threads of its own."""
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    assert blas_threads.worker_count() >= 1
    monkeypatch.setenv(variable, "1")
    assert blas_threads.worker_count() == 1


@pytest.mark.skipif(not blas_threads._scipy_openblas() or not blas_threads._numpy_openblas(),
                    reason="numpy or scipy has no OpenBLAS of its own")
def test_single_holds_both_pools_to_one_thread_and_restores_them():
    scipy_pool, numpy_pool = blas_threads._scipy_openblas(), blas_threads._numpy_openblas()
    before = scipy_pool[1](), numpy_pool[1]()
    scipy_pool[0](2)
    numpy_pool[0](2)
    try:
        with blas_threads.single():
            assert scipy_pool[1]() == 1 and numpy_pool[1]() == 1
        assert scipy_pool[1]() == 2 and numpy_pool[1]() == 2
    finally:
        scipy_pool[0](before[0])
        numpy_pool[0](before[1])
