"""Held-out scoring of LDS models: warm-start generation and the model order chosen by validation.

A model that fits its clip is not yet a model that generates one (DESIGN.md §6). Here a
model is judged the way it is used: identified on some clips, then driven by the input of a
clip it has not seen, with the initial state estimated from that clip's first ``warm_frames``
frames only, and scored on the frames after them.
"""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from . import blas_threads, sysid
from .lds import LDS
from .metrics import wrap_degrees

STATIC_ORDER = 0  # no states: the pose as the input's instantaneous image (sysid's static model)
NULL_ORDER = -1  # no model at all: zero output, so generation is the prior (and performer offset) alone
ORDER_CANDIDATES = (STATIC_ORDER, 1, 2, 3, 4, 6, 8, 12, 16)
MODELS = ("per-clip", "group")
LEAVE_ONE_OUT_MIN_CLIPS = 3  # group models leave a clip out from three clips; fewer hold out each clip's tail
TAIL_FRACTION = 0.3  # share of each clip held out when there are too few clips to leave one out
ORDER_TOLERANCE = 0.01  # the smallest order within 1 % of the best held-out error wins
# The search over ascending orders stops once this many fitted orders in a row each have a held-out
# error more than ORDER_SEARCH_MARGIN above the least so far: the larger orders, which cost the most
# to fit, rarely come back. On the validation curves of the default run on the shared CMU and HDM05
# groups and five synthetic walks (460 curves) it never changed the order chosen, and it fitted a
# quarter of the fit cost in reconstruction and a twelfth in generation (README, interactive speed).
ORDER_SEARCH_PATIENCE = 3
ORDER_SEARCH_MARGIN = 0.25


@dataclass(frozen=True)
class OrderChoice:
    """The order of one block chosen by held-out error.

    Attributes
    ----------
    order : int
        Number of states chosen.
    curve : dict of int to float
        Mean held-out rotation RMSE [deg] of every candidate order that all folds allow.
    rule : str
        ``"leave-one-clip-out"``, ``"nested leave-one-clip-out"`` (:func:`choose_order_on_folds` in
        generation: each fold left out is generated as the held-out clip is), ``"cross-clip"``
        (per-clip models: fitted on one clip, scored on each other clip) or ``"held-out tail"``.
    """

    order: int
    curve: dict
    rule: str
    ridge: float = 0.0
    ridge_curve: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        out = {"order": int(self.order), "rule": self.rule,
               "curve": {str(n): float(error) for n, error in sorted(self.curve.items())}}
        if self.ridge_curve:  # only when several ridge penalties were validated
            out["ridge"] = float(self.ridge)
            out["ridge_curve"] = {str(r): float(error) for r, error in sorted(self.ridge_curve.items())}
        return out


def null_model(n_outputs: int, n_inputs: int, input_offset=None) -> LDS:
    """The :data:`NULL_ORDER` model: no states, zero output whatever the (n_inputs,) input.

    ``input_offset`` (n_inputs,), default zeros, changes nothing of the output; blocks that share an
    input column must agree on it (:func:`core.lds.combine_blocks`), so give the training inputs' mean.
    """
    offset = np.zeros(n_inputs) if input_offset is None else np.asarray(input_offset, dtype=np.float64)
    return LDS(np.zeros((0, 0)), np.zeros((0, n_inputs)), np.zeros((n_outputs, 0)), np.zeros((n_outputs, n_inputs)),
               np.zeros(0), np.zeros(n_outputs), offset, 1.0,
               {"order": NULL_ORDER, "order_rule": "no model (zero output)"})


def warm_start(model: LDS, y: np.ndarray, u: np.ndarray | None, warm_frames: int) -> np.ndarray:
    """Simulate ``model`` with x0 estimated from the first ``warm_frames`` frames of ``y`` only.

    Parameters
    ----------
    model : LDS
    y : (n_frames, n_outputs) array
        The clip in the model's output units; only ``y[:warm_frames]`` is used.
    u : (n_frames, n_inputs) array or None
    warm_frames : int
        Frames [frames] that x0 is estimated from (at least 1).

    Returns
    -------
    (n_frames, n_outputs) array
        The generated output, all frames (the warm ones included).
    """
    n_frames = y.shape[0]
    u_warm = None if u is None or model.n_inputs == 0 else u[:warm_frames]
    x0 = model.estimate_initial_state(y[:warm_frames], u_warm)
    return model.simulate(u if model.n_inputs else None, x0, n_frames=n_frames)


def held_out_error(y: np.ndarray, estimate: np.ndarray, rotation_columns: np.ndarray, start: int) -> float:
    """Mean over frames ``start..`` of the per-frame RMSE [deg] over ``rotation_columns`` (wrapped).

    Both arrays are (n_frames, n_channels) in identification units (rotations in degrees).
    Without rotation columns every column counts, unwrapped (locations only).
    """
    if rotation_columns.size:
        difference = wrap_degrees(estimate[start:, rotation_columns] - y[start:, rotation_columns])
    else:
        difference = estimate[start:] - y[start:]
    return float(np.mean(np.sqrt(np.mean(difference ** 2, axis=1))))


def _folds(n_clips: int, model: str) -> tuple[str, list[tuple[list[int], list[int]]]]:
    """(rule, [(training clips, scored clips)]) for the clips 0..n_clips-1."""
    if model == "group" and n_clips >= LEAVE_ONE_OUT_MIN_CLIPS:
        return "leave-one-clip-out", [([k for k in range(n_clips) if k != held], [held]) for held in range(n_clips)]
    if model == "per-clip" and n_clips >= 2:
        return "cross-clip", [([k], [j for j in range(n_clips) if j != k]) for k in range(n_clips)]
    return "held-out tail", []


def choose_order(ys: Sequence[np.ndarray], us: Sequence[np.ndarray | None], *, model: str, warm_frames: int,
                 rotation_columns: np.ndarray, candidates: Sequence[int] = ORDER_CANDIDATES,
                 identify_options: dict | None = None, ridges: Sequence[float] = (0.0,),
                 fits: dict | None = None) -> OrderChoice:
    """The order whose models generate held-out clips best (see Notes).

    Parameters
    ----------
    ys : sequence of (n_frames_k, n_outputs) arrays
        One block's output per clip, identification units (rotations [deg]).
    us : sequence of (n_frames_k, n_inputs) arrays or None
        The matching inputs (None or zero columns: output-only models).
    model : {"per-clip", "group"}
        ``"group"``: one model identified jointly on several clips; ``"per-clip"``: a model of one clip.
    warm_frames : int
        Frames of each scored clip that its x0 is estimated from; they are not scored.
    rotation_columns : (n_rotations,) int array
        Columns of ``ys`` holding rotations [deg]; the error is their RMSE.
    candidates : sequence of int
        Orders to try; those the data do not allow are left out. :data:`NULL_ORDER` is no model
        (:func:`null_model`), the smallest of all.
    identify_options : dict, optional
        Keyword arguments of :func:`core.sysid.identify_orders` (method, feedthrough, ...).
    ridges : sequence of float
        Ridge penalties of B and D (:func:`core.sysid.identify`) validated with the order: the
        penalty of the least held-out error (the smaller within ``ORDER_TOLERANCE``), then its order.
    fits : dict, optional
        Receives the models of every fold trained on whole clips, ``{(training clip indices, ridge):
        {order: LDS}}``, for a caller that keeps the chosen order's model instead of identifying it
        again (``diagnostics["as_fixed_order"]`` of :func:`core.sysid.identify_orders` says when
        that model is the one ``identify`` would give).

    Returns
    -------
    OrderChoice

    Raises
    ------
    ValueError
        No candidate order is allowed by every fold, or a clip is too short (from identification).

    Notes
    -----
    Group models with three or more clips: leave one clip out, identify on the rest, generate the
    left-out clip. Per-clip models with two or more clips: identify on each clip, generate every
    other clip from its own input. Otherwise each clip's last ``TAIL_FRACTION`` is held out: the
    model is identified on the heads and generates the tails. Every generation starts from an
    x0 estimated on the scored clip's first ``warm_frames`` frames (:func:`warm_start`). The
    factorisation is shared between the orders of a fold (:func:`core.sysid.identify_orders`).
    The smallest order within ``ORDER_TOLERANCE`` of the least mean error is chosen.
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; choose from {MODELS}")
    rule, folds = _clip_folds(ys, us, model, fits)
    return choose_order_on_folds(folds, rule=rule, warm_frames=warm_frames, rotation_columns=rotation_columns,
                                 candidates=candidates, identify_options=identify_options, ridges=ridges,
                                 concurrent=True)


def _clip_folds(ys, us, model, fits: dict | None = None) -> tuple[str, list]:
    """(rule, [Fold]) of :func:`choose_order`'s scheme on the clips ``ys``, ``us``; ``fits`` as there."""
    rule, folds = _folds(len(ys), model)
    if folds and fits is not None:
        return rule, [Fold(functools.partial(_recorded_fit, fits, tuple(train), [ys[k] for k in train],
                                             [us[k] for k in train]), [(ys[j], us[j]) for j in test])
                      for train, test in folds]
    if not folds:
        cut = [int(round(y.shape[0] * (1.0 - TAIL_FRACTION))) for y in ys]
        heads = ([y[:c] for y, c in zip(ys, cut)], [None if u is None else u[:c] for u, c in zip(us, cut)])
        tails = ([y[c:] for y, c in zip(ys, cut)], [None if u is None else u[c:] for u, c in zip(us, cut)])
        ys, us = list(heads[0]) + list(tails[0]), list(heads[1]) + list(tails[1])
        n = len(cut)
        folds = [(list(range(n)), list(range(n, 2 * n)))]
    return rule, [Fold(functools.partial(identify_fold, [ys[k] for k in train], [us[k] for k in train]),
                       [(ys[j], us[j]) for j in test]) for train, test in folds]


@dataclass(frozen=True)
class Fold:
    """One validation fold: ``fit(orders, options)`` gives ``{order: LDS}`` identified on the fold's
    training clips (:func:`core.sysid.identify_orders` keywords in ``options``); ``scored`` holds the
    (y (n_frames, n_outputs), u (n_frames, n_inputs) or None) clips its models generate."""

    fit: Callable[[Sequence[int], dict], dict]
    scored: Sequence[tuple]


def choose_order_on_folds(folds: Sequence[Fold], *, rule: str, warm_frames: int, rotation_columns: np.ndarray,
                          candidates: Sequence[int] = ORDER_CANDIDATES, identify_options: dict | None = None,
                          ridges: Sequence[float] = (0.0,), concurrent: bool = False) -> OrderChoice:
    """:func:`choose_order` on folds the caller builds: for validation whose folds' training data are
    not one set of clips with some left out (nested generation, where each fold builds its references,
    prior and inputs from its own training clips), and whose fits the caller may share between folds.
    ``rule`` names the scheme in the :class:`OrderChoice`; ``concurrent`` True lets the folds' ``fit``
    run in :func:`core.blas_threads.worker_count` threads at once (only for fits that are safe to: pure
    functions of their arrays); the rest is as in :func:`choose_order`."""
    ridges = sorted(float(r) for r in ridges)
    choices = [_order_by_folds(folds, rule, warm_frames, rotation_columns, candidates,
                               {**(identify_options or {}), "ridge": ridge}, concurrent) for ridge in ridges]
    return _best_ridge(ridges, choices)


def _best_ridge(ridges, choices) -> OrderChoice:
    """The choice of the ridge of the least held-out error (the smaller within ``ORDER_TOLERANCE``)."""
    if len(choices) == 1:
        return choices[0]
    errors = {ridge: min(choice.curve.values()) for ridge, choice in zip(ridges, choices)}
    best = min(errors.values())
    ridge = min(r for r, error in errors.items() if error <= best * (1.0 + ORDER_TOLERANCE))
    chosen = choices[ridges.index(ridge)]
    return OrderChoice(chosen.order, chosen.curve, chosen.rule, ridge, errors)


def _recorded_fit(fits: dict, train: tuple, ys, us, orders, options) -> dict:
    """:func:`identify_fold`, its models also kept in ``fits[(train, ridge)]`` (:func:`choose_order`)."""
    models = identify_fold(ys, us, orders, options)
    fits[(train, float(options.get("ridge", 0.0)))] = models
    return models


def identify_fold(ys, us, orders, options) -> dict:
    """{order: LDS} from :func:`core.sysid.identify_orders` on a fold's training clips (``us`` entries None
    for output-only clips), ``options`` its keywords: what a :class:`Fold`'s ``fit`` usually does."""
    return sysid.identify_orders(ys, _inputs(us), orders=orders, **options)


def _order_by_folds(folds: Sequence[Fold], rule, warm_frames, rotation_columns, candidates, options,
                    concurrent: bool = False) -> OrderChoice:
    """The smallest order within ``ORDER_TOLERANCE`` of the least mean held-out error over ``folds``.

    Orders are scored in ascending order, every fold at once, until ``ORDER_SEARCH_PATIENCE`` fitted
    orders in a row are each more than ``ORDER_SEARCH_MARGIN`` above the least error so far; the folds'
    models are read one order at a time, so those of the orders never reached are never fitted.
    """
    models = _fit_folds(folds, [n for n in candidates if n != NULL_ORDER], options, concurrent)
    expected = sum(len(fold.scored) for fold in folds)
    curve: dict[int, float] = {}
    worse = 0  # fitted orders in a row above the margin
    for n in sorted(set(candidates)):
        errors = _fold_errors(folds, models, n, warm_frames, rotation_columns)
        if not expected or errors is None:
            continue  # an order some fold does not allow is no candidate
        curve[n] = float(np.mean(errors))
        if n > STATIC_ORDER:
            worse = worse + 1 if curve[n] > min(curve.values()) * (1.0 + ORDER_SEARCH_MARGIN) else 0
            if worse >= ORDER_SEARCH_PATIENCE:
                break
    if not curve:
        raise ValueError(f"no order of {tuple(candidates)} is allowed in every fold; the clips are too short")
    best = min(curve.values())
    order = min(n for n, error in curve.items() if error <= best * (1.0 + ORDER_TOLERANCE))
    return OrderChoice(order, curve, rule, float(options.get("ridge", 0.0)))


def _fit_folds(folds, orders, options, concurrent: bool) -> list:
    """Every fold's ``fit(orders, options)``; with ``concurrent``, in threads when there are cores for it.

    A fit's subspace step is factorisations in LAPACK, which releases the GIL, so the folds' steps run
    on separate cores, each BLAS pool held to one thread (:func:`core.blas_threads.single`).
    """
    if not orders:
        return [{} for _ in folds]
    workers = min(blas_threads.worker_count(), len(folds)) if concurrent else 1
    if workers < 2:
        return [fold.fit(orders, options) for fold in folds]
    with blas_threads.single(), ThreadPoolExecutor(workers, thread_name_prefix="motion-lds-fold") as pool:
        return list(pool.map(lambda fold: fold.fit(orders, options), folds))


def _fold_errors(folds, models, order: int, warm_frames, rotation_columns) -> list[float] | None:
    """Held-out errors [deg] of ``order`` on every scored clip of ``folds`` (their ``models`` each a
    mapping of order to LDS), fold after fold; None when a fold does not allow the order."""
    errors = []
    for fold, fitted in zip(folds, models):
        if order == NULL_ORDER:
            y, u = fold.scored[0]
            model = null_model(y.shape[1], 0 if u is None else u.shape[1])
        elif order in fitted:
            model = fitted[order]
        else:
            return None
        errors.extend(held_out_error(y, warm_start(model, y, u, warm_frames), rotation_columns, warm_frames)
                      for y, u in fold.scored)
    return errors


def _inputs(us):
    """The inputs as identification wants them: None for output-only clips."""
    return None if all(u is None or u.shape[1] == 0 for u in us) else list(us)
