"""Subspace identification of linear dynamical systems from motion clips (MOESP, N4SID, CVA).

The algorithm is a sequence of small named steps, each testable on its own:

1. :func:`_prepare` — validate, remove the means, drop constant channels, scale to unit variance;
2. :func:`block_hankel` / :func:`data_matrix` — past/future block Hankel matrices per clip,
   stacked column-wise (no column crosses a clip boundary);
3. :func:`lq_factor` — LQ factorisation (QR of the transposed data matrix);
4. :func:`weighted_svd` — MOESP / N4SID (oblique projection) / CVA weighting and SVD;
5. :func:`choose_horizon`, :func:`singular_value_gap_order` and the simulation check — orders;
6. :func:`realise_ac` — A and C from the shift invariance of the extended observability matrix;
7. :func:`stabilise` — reflect / shrink eigenvalues onto radius < 1 (real Schur form);
8. :func:`estimate_bdx0` — B, D and x0 by least squares on the simulated output,
   then :func:`refit_cd` — C and D by least squares on the simulated state.
"""

from __future__ import annotations

import functools
import math
import threading
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.linalg
import scipy.signal

from . import blas_threads
from .choices import METHODS, SCALINGS  # noqa: F401  (SCALINGS: how channels are weighted, _prepare)
from .lds import LDS, _state_sequence
from .limits import check_magnitude

ORDER_RULES = ("auto", "gap")  # simulation fit on the data / largest Hankel singular-value gap (MATLAB-like)
DEFAULT_MAX_ORDER = 24
MAX_HORIZON = 30
MAX_HANKEL_ROWS = 1200
LQ_CHUNK_COLUMNS = 2048  # data-matrix columns per QR update (lq_factor_of_clips): ~20 MB at 1200 rows
_QR_BLOCK = 32  # LAPACK tpqrt's block size
_RANK_RTOL = 1e-10  # singular values below this share of the largest are rounding (rank of data-matrix blocks)
_NORMAL_EQUATIONS_RCOND = 1e-8  # least squares by the normal equations above this reciprocal condition
_KEPT_SERIES_CELLS = 1 << 23  # modal series kept for the states (_normal_equations_modal): 64 MB
_RESPONSE_CELLS = 1 << 21  # entries of the unit responses propagated at a time (_normal_equations_direct): 16 MB
FIT_TOLERANCE = 0.5
STABLE_RADIUS = 0.9999
CANDIDATE_BUDGET = 4.0e9
ORDER_GRID = (1, 2, 3, 4, 6, 8, 10, 12, 16, 20, 24, 32, 48, 64)
MODAL_CONDITION_LIMIT = 1.0e8
STABILISE_SCALINGS = 50
_CONSTANT_RTOL = 1e-12
VARIANCE_FLOOR = 0.1  # "floor": no channel's scale below this share of the block's RMS standard deviation


class IdentificationWarning(UserWarning):
    """A model that needs caution; every such warning is also in ``diagnostics["warnings"]``."""


@dataclass(frozen=True, eq=False)
class _Prepared:
    """Centred, scaled data of the non-constant channels, and how to undo it."""

    ys: tuple  # (T_k, n_active_outputs) per clip
    us: tuple  # (T_k, n_active_inputs) per clip
    output_offset: np.ndarray  # (n_outputs,)
    input_offset: np.ndarray  # (n_inputs,)
    output_scale: np.ndarray  # (n_active_outputs,)
    input_scale: np.ndarray  # (n_active_inputs,)
    output_active: np.ndarray  # (n_outputs,) bool
    input_active: np.ndarray  # (n_inputs,) bool
    # what every order's fit derives from the inputs alone, computed once (_feedthrough_space)
    derived: dict = field(default_factory=dict, repr=False)


@dataclass(frozen=True, eq=False)
class _Candidate:
    """A model of one order in scaled units, with its simulation fit [%]."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0s: np.ndarray  # (n_clips, n_states)
    offset: np.ndarray  # (n_outputs,) equilibrium output added to the centred output
    fit: float
    stabilised: bool
    notes: tuple = ()  # warnings about this candidate (stabilisation failed, least-squares fallback)


@blas_threads.limited()
def identify(y, u=None, order="auto", method="moesp", feedthrough=True, stable=True,
             estimate_x0=True, horizon="auto", max_order=None, dt: float = 1.0, scaling: str = "channel",
             ridge: float = 0.0) -> LDS:
    """Identify ``x[t+1] = A x[t] + B u[t], y[t] = C x[t] + D u[t]`` by subspace identification.

    Parameters
    ----------
    y : (n_frames, n_outputs) array, or list of such arrays (one per clip)
        Output, e.g. pose channels [deg] / [cm]. A 1-D array is one channel.
    u : (n_frames, n_inputs) array, None, (n_frames, 0), or list matching ``y``
        Input. None or zero channels gives an output-only (stochastic) realisation
        driven by x0 alone.
    order : "auto", "gap" or int
        Number of states; "auto" chooses it by simulation fit (see Notes), "gap" at the largest
        gap of the singular values up to ``max_order`` (MATLAB n4sid's default rule).
    method : {"moesp", "n4sid", "cva"}
        Weighting of the subspace step.
    feedthrough : bool
        Estimate D; False fixes D = 0.
    stable : bool
        Force every eigenvalue of A inside the unit circle (radius <= ``STABLE_RADIUS``).
    estimate_x0 : bool
        Estimate the initial state by least squares; False fixes x0 = 0.
    horizon : "auto" or int
        Number of block rows i of the past and of the future Hankel matrices.
    max_order : int, optional
        Upper bound for the automatic order (default ``DEFAULT_MAX_ORDER``).
    dt : float
        Sampling interval [s] stored in the model.
    scaling : {"channel", "block", "floor"}
        Weight of each channel in the subspace step: ``"channel"`` scales every channel to unit
        variance (so finger jitter weighs as much as a knee); ``"block"`` divides all outputs
        (and all inputs) by one RMS standard deviation, keeping their relative sizes;
        ``"floor"`` is per channel but never below ``VARIANCE_FLOOR`` of that RMS.
    ridge : float
        Ridge penalty ``ridge * n_frames * (|B|^2 + |D|^2)`` on the input gains, in the scaled units
        of the subspace step (unit-variance inputs and outputs; B in the state basis of Γ); the
        equilibrium offset and x0 are not penalised. 0 (default): plain least squares.

    Returns
    -------
    LDS
        In y's units: ``simulate(u)`` reproduces y of the first clip (``x0`` is the first
        clip's initial state; ``diagnostics["x0_per_clip"]`` holds all of them).

    Raises
    ------
    ValueError
        Bad shapes or dtypes, NaN/inf (naming clip, frame and channel), mismatched frames
        between y and u, a clip shorter than :func:`minimum_frames` (stating the minimum),
        an order above the allowed maximum, an unknown method.

    Warns
    -----
    IdentificationWarning
        When the data matrix is ill-posed (no horizon gives as many columns as rows),
        the order grid was coarsened (``CANDIDATE_BUDGET``), :func:`stabilise` could not
        bring the spectral radius within ``STABLE_RADIUS``, or the normal equations of
        B, D, x0 were not positive definite (least-squares fallback). The same texts are
        listed in ``diagnostics["warnings"]``.

    Notes
    -----
    Data matrix per clip (Van Overschee & De Moor 1996, ch. 4; Verhaegen 1994), i block rows:
    ``H = [U_f; U_p; Y_p; Y_f] = L Q`` (LQ; L lower triangular). With the row blocks of L
    numbered (1: U_f, 2: W_p = [U_p; Y_p], 3: Y_f):

    * MOESP (PO-MOESP, Verhaegen 1994): SVD of ``L32`` (= Y_f Π⊥(U_f) W_pᵀ up to Q);
    * N4SID: SVD of the oblique projection ``O_i = Y_f /_{U_f} W_p = L32 L22⁺ [L21 L22]``;
    * CVA (Larimore 1990): SVD of ``W1 L32`` with ``W1 = (Y_f Π⊥(U_f) Y_fᵀ)^(-1/2)``.

    ``Γ_i = W1⁻¹ U_1 S_1^(1/2)``; ``C = Γ_i[:p]``, ``A = Γ_i[:-p]⁺ Γ_i[p:]``. Then B, D, x0
    minimise the simulation error ``Σ_t |y[t] - C A^t x0 - Σ_k C A^(t-1-k) B u[k] - D u[t]|²``
    (MATLAB n4sid style), followed by C, D on the simulated state.

    Order rule ("auto"): orders up to ``n_high = min(max_order, (i-1) p, #singular
    values)`` are candidates; ``max_order`` defaults to ``DEFAULT_MAX_ORDER`` (lowered for
    short clips so that the horizon fits). Coarse-to-fine, the orders of ``ORDER_GRID``,
    n_high and the largest singular-value gap ``argmax_n s_n / s_(n+1)`` are each realised
    and fitted (A, C from Γ, stabilised if asked, B, D, x0, then C, D); then every order
    between the chosen grid order and the one below it. The chosen order is the smallest
    whose simulation fit (MATLAB fit %, mean over channels, on the identification data)
    is within ``FIT_TOLERANCE`` percentage points of the best candidate. Singular values
    alone are not trusted because on motion data they decay without a gap while the
    simulation error keeps falling; the tolerance keeps noise from buying extra states.
    When the estimated cost exceeds ``CANDIDATE_BUDGET`` flops only the gap order,
    n_high and three orders in between are fitted.

    Horizon rule ("auto", :func:`choose_horizon`): the largest i for which the data
    matrix is well-posed per clip (at least as many columns ``Σ_k (T_k - 2i + 1)`` as K times
    its rows ``1 + 2 i (m + p)`` for K clips: an average clip would be well-posed alone), at
    least ``i_min = max(2, ceil(n/p) + 1)`` so that (i-1) p >= n for the shift invariance, at
    most ``min(MAX_HORIZON, MAX_HANKEL_ROWS / (2 (m + p)))`` to bound the cost; n is ``order``
    or the order bound. One output channel thus gets a long horizon (n + 1 .. 30 block rows),
    93 channels a short one (2 .. 6). More clips add columns, not rows: they average the
    projections rather than lengthen them, so the data matrix never becomes square, where the
    projected future nearly interpolates the data, and the cost grows with the clips, not with
    their cube.

    References
    ----------
    P. Van Overschee, B. De Moor, *Subspace Identification for Linear Systems*, Kluwer 1996.
    M. Verhaegen, "Identification of the deterministic part of MIMO state space models
    given in innovations form from input-output data", Automatica 30(1), 1994.
    W. E. Larimore, "Canonical variate analysis in identification, filtering and adaptive
    control", Proc. 29th IEEE CDC, 1990.
    """
    _check_options(order, method, horizon, max_order, feedthrough, stable, estimate_x0)
    _check_ridge(ridge)
    order = order if order in ORDER_RULES else int(order)
    horizon = horizon if horizon == "auto" else int(horizon)
    max_order = None if max_order is None else int(max_order)
    prepared = _prepare(*_as_clips(y, u), scaling=scaling)
    n_outputs, n_inputs = prepared.ys[0].shape[1], prepared.us[0].shape[1]
    lengths = [clip.shape[0] for clip in prepared.ys]
    if order == 0:
        return _static_model(prepared, method, feedthrough, dt, ridge)
    check_frames(lengths, max(n_outputs, 1), n_inputs, order, horizon)
    if n_outputs == 0:
        return _constant_model(prepared, method, dt)
    n_cap = _order_bound(lengths, n_outputs, order, max_order, horizon)
    i, s, gamma, n_allowed, notes = _subspace(prepared, n_cap, horizon, method)
    if isinstance(order, int) and order > n_allowed:
        raise ValueError(f"order {order} is larger than allowed: at most {n_allowed} with horizon {i}, "
                         f"{n_outputs} non-constant output channels and {sum(lengths)} frames")
    fit_one = functools.partial(_fit_order, gamma, prepared=prepared, feedthrough=feedthrough,
                                stable=stable, estimate_x0=estimate_x0, ridge=ridge)
    if isinstance(order, int):
        chosen, fits = fit_one(order), {}
    elif order == "gap":
        chosen, fits = fit_one(singular_value_gap_order(s, min(n_cap, n_allowed))), {}
    else:
        chosen, fits, grid_notes = _choose_order(fit_one, s, min(n_cap, n_allowed), prepared, n_inputs, estimate_x0)
        notes += grid_notes
    rule = "fixed" if isinstance(order, int) else order
    diagnostics = _diagnostics(chosen, method, i, rule, s, fits, feedthrough, lengths, notes)
    return _to_physical(chosen, prepared, dt, diagnostics)


@blas_threads.limited()
def identify_orders(y, u=None, orders=(1, 2, 4, 8), method="moesp", feedthrough=True, stable=True,
                    estimate_x0=True, horizon="auto", dt: float = 1.0, scaling: str = "channel",
                    ridge: float = 0.0) -> OrderModels:
    """Models of several fixed orders from one subspace step (steps 1-5 shared, 6-8 per order).

    Parameters
    ----------
    y, u, method, feedthrough, stable, estimate_x0, horizon, dt, scaling, ridge
        As in :func:`identify`.
    orders : sequence of int
        Candidate numbers of states (>= 1). The horizon is sized for the largest.

    Returns
    -------
    OrderModels
        A read-only mapping of int to LDS: one model per order that the data allow (at most
        ``(i - 1) p`` states); larger orders are left out, so callers see which candidates exist.
        Steps 6-8 of an order run when its model is first read, so a search that stops early
        fits only the orders it reads. Each model is exactly
        what ``identify(y, u, order=n, horizon=<the shared horizon>, ...)`` returns, and
        ``diagnostics["as_fixed_order"]`` is True when it is also what ``identify(y, u, order=n,
        horizon=horizon, ...)`` returns (the horizon rule picks the shared horizon for n too),
        so a caller that fitted the orders for validation can keep the chosen one.

    Raises
    ------
    ValueError
        As :func:`identify`; also when ``orders`` is empty or holds a non-positive order.
    """
    orders = sorted({int(n) for n in orders})
    if not orders or orders[0] < 0:
        raise ValueError(f"orders must be a non-empty sequence of non-negative integers, got {orders!r}")
    _check_options(orders[-1], method, horizon, None, feedthrough, stable, estimate_x0)
    _check_ridge(ridge)
    prepared = _prepare(*_as_clips(y, u), scaling=scaling)
    static = {0: _static_model(prepared, method, feedthrough, dt, ridge)} if orders[0] == 0 else {}
    orders = [n for n in orders if n > 0]
    if not orders:
        return OrderModels(static)
    lengths = [clip.shape[0] for clip in prepared.ys]
    check_frames(lengths, max(prepared.ys[0].shape[1], 1), prepared.us[0].shape[1], orders[0], horizon)
    if prepared.ys[0].shape[1] == 0:
        return OrderModels({**static, **{n: _constant_model(prepared, method, dt) for n in orders[:1]}})
    n_outputs, n_inputs = prepared.ys[0].shape[1], prepared.us[0].shape[1]
    n_cap = _order_bound(lengths, n_outputs, orders[-1], None, horizon)
    i, s, gamma, n_allowed, notes = _subspace(prepared, n_cap, horizon, method)

    def fit(n: int) -> LDS:
        chosen = _fit_order(gamma, n, prepared=prepared, feedthrough=feedthrough, stable=stable,
                            estimate_x0=estimate_x0, ridge=ridge)
        diagnostics = _diagnostics(chosen, method, i, "fixed", s, {}, feedthrough, lengths, notes)
        diagnostics["as_fixed_order"] = horizon != "auto" or choose_horizon(lengths, n_outputs, n_inputs, n) == i
        return _to_physical(chosen, prepared, dt, diagnostics)

    return OrderModels(static, [n for n in orders if n <= n_allowed], fit)


class OrderModels(Mapping):
    """{order: LDS} of :func:`identify_orders`: the given models, and those of ``orders`` fitted by
    ``fit(order)`` when first read (each once). A fit's factorisations are small (the normal equations of
    B and x0), so both BLAS pools stay at one thread for it (:func:`core.blas_threads.single`): on a
    loaded machine scipy's two spinning threads made each Cholesky 60x slower (89 ms, not 1.5)."""

    def __init__(self, models: dict, orders=(), fit: Callable[[int], LDS] | None = None) -> None:
        self._models = dict(models)
        self._pending = {int(n) for n in orders} - set(self._models)
        self._fit = fit
        self._lock = threading.Lock()  # a model read from two threads is fitted once

    def __getitem__(self, order: int) -> LDS:
        if order in self._pending:
            with self._lock, blas_threads.single():
                if order in self._pending:
                    self._models[order] = self._fit(order)
                    self._pending.discard(order)
        return self._models[order]

    def __iter__(self):
        return iter(sorted(set(self._models) | self._pending))

    def __len__(self) -> int:
        return len(self._models) + len(self._pending)

    def __contains__(self, order) -> bool:
        return order in self._models or order in self._pending


def _diagnostics(chosen: _Candidate, method, i, rule, s, fits, feedthrough, lengths, notes) -> dict:
    """What :attr:`LDS.diagnostics` records of an identification (plain data); emits the warnings."""
    return {"method": method, "horizon": int(i), "order": int(chosen.A.shape[0]), "order_rule": rule,
            "singular_values": s.tolist(), "fit": chosen.fit, "candidate_fits": fits,
            "stabilised": chosen.stabilised, "feedthrough": bool(feedthrough),
            "n_clips": len(lengths), "n_frames": lengths, "warnings": _emit(list(notes) + list(chosen.notes))}


def _subspace(prepared: _Prepared, n_cap: int, horizon, method: str):
    """Steps 2-4 for data sized for ``n_cap`` states: (horizon i, singular values, Γ_i, largest order, notes).

    The clips must already have :func:`minimum_frames`; ``notes`` warns of an ill-posed data matrix.
    """
    lengths = [clip.shape[0] for clip in prepared.ys]
    n_outputs, n_inputs = prepared.ys[0].shape[1], prepared.us[0].shape[1]
    i = choose_horizon(lengths, n_outputs, n_inputs, n_cap) if horizon == "auto" else int(horizon)
    lq = lq_factor_of_clips(prepared.ys, prepared.us, i)
    U1, s, w1_inverse = weighted_svd(lq, method)
    n_allowed = min((i - 1) * n_outputs, s.size, sum(lengths) - 1, _data_order_bound(lengths, n_inputs, i))
    return i, s, (w1_inverse @ U1) * np.sqrt(s), n_allowed, _posedness_notes(lengths, n_outputs, n_inputs, i)


def _emit(notes) -> list[str]:
    """Each distinct note once, in order, through ``warnings.warn``; returns them for the diagnostics."""
    unique = list(dict.fromkeys(notes))
    for note in unique:
        warnings.warn(note, IdentificationWarning, stacklevel=5)  # _emit, _diagnostics, identify, its decorator, caller
    return unique


def minimum_frames(n_outputs: int, n_inputs: int, order="auto", horizon="auto") -> int:
    """Fewest frames per clip that :func:`identify` accepts.

    Parameters
    ----------
    n_outputs, n_inputs : int
        Non-constant output and input channels (``n_outputs`` at least 1).
    order : "auto", "gap" or int
        Fixed order n, or a rule (then n = 1, the smallest candidate).
    horizon : "auto" or int
        Fixed horizon i, or "auto" (then ``i = max(2, ceil(n / n_outputs) + 1)``, the
        smallest horizon the shift invariance allows).

    Returns
    -------
    int
        ``2 i + i n_inputs + n`` [frames].

    Notes
    -----
    A clip of T frames gives ``T - 2 i + 1`` columns of the data matrix. Projecting out
    the known rows ``[1; U_f]`` (rank up to ``1 + i n_inputs``) must leave at least n
    columns, or no n-dimensional state space can be seen in the remaining row space.
    More frames than this still give an ill-posed data matrix (fewer columns than the
    ``1 + 2 i (n_inputs + n_outputs)`` rows) up to about ``2 i (n_inputs + n_outputs + 1)``
    frames: :func:`identify` accepts it and warns (``IdentificationWarning``), because
    in-sample fits stay close while held-out errors grow (``bench/horizon.py``).
    """
    n = int(order) if _is_int(order) else 1  # "auto" and "gap" may choose a single state
    i = max(2, math.ceil(n / max(int(n_outputs), 1)) + 1) if horizon == "auto" else int(horizon)
    return 2 * i + i * int(n_inputs) + n


def check_frames(lengths, n_outputs: int = 1, n_inputs: int = 0, order="auto", horizon="auto", *,
                 names=None) -> None:
    """ValueError naming the first clip shorter than :func:`minimum_frames`.

    Parameters
    ----------
    lengths : sequence of int
        Frames per clip.
    n_outputs, n_inputs, order, horizon
        As in :func:`minimum_frames`; the defaults give the smallest minimum of any
        identification (a check before the channels of each block are known).
    names : sequence of str, optional
        Clip names for the message; default "clip k" (or "the clip" for one clip).
    """
    minimum = minimum_frames(n_outputs, n_inputs, order, horizon)
    for k, length in enumerate(lengths):
        if length < minimum:
            clip = f"clip '{names[k]}'" if names is not None else f"clip {k}" if len(lengths) > 1 else "the clip"
            raise ValueError(f"{clip} has {length} frame{'s' if length != 1 else ''}; identification needs at least "
                             f"{minimum} frames per clip (order {order}, horizon {horizon}, {n_outputs} output and "
                             f"{n_inputs} input channels)")


def _data_order_bound(lengths, n_inputs: int, i: int) -> int:
    """States the data matrix can show: its columns less the rank of ``[1; U_f]`` (see :func:`minimum_frames`)."""
    columns = sum(max(0, length - 2 * i + 1) for length in lengths)
    return max(1, columns - 1 - i * n_inputs)


def _posedness_notes(lengths, n_outputs: int, n_inputs: int, i: int) -> list[str]:
    """A warning when the data matrix of horizon i has fewer columns than rows (ill-posed)."""
    columns = sum(max(0, length - 2 * i + 1) for length in lengths)
    rows = 1 + 2 * i * (n_inputs + n_outputs)
    if columns >= rows:
        return []
    needed = 2 * i + rows - 1
    return [f"ill-posed data matrix: horizon {i} gives {columns} columns for {rows} rows ({n_outputs} outputs, "
            f"{n_inputs} inputs); about {needed} frames per clip make it well-posed. The model may reconstruct "
            "its own clip well but generalise badly"]


def _fit_order(gamma, n, *, prepared, feedthrough, stable, estimate_x0, ridge=0.0) -> _Candidate:
    """Steps 6-8 for one order n, in scaled units.

    B, D, x0 and C, D are estimated with a constant extra input (ones): it absorbs the
    constant forcing that mean removal leaves on the centred state. Its B column b_c is
    then folded into an equilibrium state ``x_c = (I - A)⁻¹ b_c``, shifting the output
    offset by ``C x_c + d_c`` and each x0 by ``-x_c``; when I - A is (nearly) singular the
    model is refitted without it. Without x0 estimation the clips start at rest and the
    constant input only has feedthrough (an output offset). ``ridge`` penalises the gains of the
    real inputs (not of the constant one, nor x0).
    """
    n_outputs, n_inputs = prepared.ys[0].shape[1], prepared.us[0].shape[1]
    A, C = realise_ac(gamma[:, :n], n_outputs)
    A, stabilised, notes = _stabilised(A) if stable and n else (A, False, [])
    for constant in (True, False):
        us = [np.hstack([u, np.ones((u.shape[0], 1))]) for u in prepared.us] if constant else list(prepared.us)
        direct = np.r_[np.full(n_inputs, bool(feedthrough)), [True] if constant else []].astype(bool)
        dynamic = np.r_[np.ones(n_inputs, bool), [estimate_x0] if constant else []].astype(bool)
        penalty = ridge * sum(u.shape[0] for u in us) * np.r_[np.ones(n_inputs), [0.0] if constant else []]
        solve_notes = []  # of the attempt kept only
        B, D, x0s, states = estimate_bdx0(A, C, prepared.ys, us, direct, estimate_x0, dynamic, notes=solve_notes,
                                          penalty=penalty,
                                          feedthrough_space=_feedthrough_space(prepared, us, direct))
        C_fit, D = refit_cd(A, B, x0s, prepared.ys, us, direct, penalty=penalty, states=states)
        # the refit's own fitted values are the model's simulation (folding x_c below changes no output)
        fit = float(np.mean(_fit_percent(prepared.ys, [states @ C_fit.T + np.vstack(us) @ D.T])))
        offset = np.zeros(n_outputs)
        if not constant:
            break
        gain = np.eye(n) - A
        if n == 0 or np.linalg.cond(gain) < 1e10:
            equilibrium = np.linalg.solve(gain, B[:, -1]) if n else np.zeros(0)
            offset = C_fit @ equilibrium + D[:, -1]
            B, D, x0s = B[:, :-1], D[:, :-1], x0s - equilibrium
            break
    return _Candidate(A, B, C_fit, D, x0s, offset, fit, stabilised, tuple(notes + solve_notes))


def _feedthrough_space(prepared: _Prepared, us, direct: np.ndarray) -> _ColumnSpace:
    """:func:`_column_space` of the feedthrough columns of ``us`` (the prepared inputs, with or without the
    constant column), once per identification: it is the same for every order."""
    key = (len(direct), direct.tobytes())
    if key not in prepared.derived:
        prepared.derived[key] = _column_space(np.vstack(us)[:, direct])
    return prepared.derived[key]


def _stabilised(A: np.ndarray):
    """(A stabilised if needed, whether it was, [a warning if :func:`stabilise` gave up])."""
    if np.max(np.abs(np.linalg.eigvals(A))) <= STABLE_RADIUS:
        return A, False, []
    A = stabilise(A)
    radius = np.max(np.abs(np.linalg.eigvals(A)))
    if radius <= STABLE_RADIUS:
        return A, True, []
    return A, True, [f"stabilise gave up at order {A.shape[0]}: spectral radius {radius:.6g} > {STABLE_RADIUS} "
                     f"after {STABILISE_SCALINGS} scalings (A is nearly defective); the model may diverge"]


def _choose_order(fit_one, s, n_high, prepared, n_inputs, estimate_x0):
    """Automatic order: singular-value gap plus simulation check (see :func:`identify` Notes).

    Coarse-to-fine: the orders of ``ORDER_GRID`` up to n_high, n_high and the gap order
    are fitted; then every order between the chosen grid order and the grid order below
    it, so the result is the smallest order within ``FIT_TOLERANCE`` of the best fit.
    Returns (chosen candidate, {order: fit}, notes).
    """
    n_gap = singular_value_gap_order(s, n_high)
    grid = sorted({n for n in ORDER_GRID if n <= n_high} | {n_high, n_gap})
    n_frames = sum(clip.shape[0] for clip in prepared.ys)
    width = n_inputs + 1 + (len(prepared.ys) if estimate_x0 else 0)
    cost = sum((n * width) ** 2 * n_frames for n in grid)
    notes = []
    if cost > CANDIDATE_BUDGET:
        coarse = sorted({n_gap, n_high} | {max(1, round(n_high * k / 4)) for k in (1, 2, 3)})
        notes.append(f"order grid coarsened to {coarse} (of {grid}): about {cost:.2g} flops exceed the budget "
                     f"of {CANDIDATE_BUDGET:.2g}; the order may be above the smallest that fits as well")
        grid = coarse
    models = {n: fit_one(n) for n in grid}
    for _ in range(2):  # second pass only fills the gap below the chosen grid order
        best = max(model.fit for model in models.values())
        chosen = min(n for n, model in models.items() if model.fit >= best - FIT_TOLERANCE)
        below = max((n for n in models if n < chosen), default=0)
        for n in range(below + 1, chosen):
            models[n] = fit_one(n)
    return models[chosen], {str(n): models[n].fit for n in sorted(models)}, notes


def singular_value_gap_order(s: np.ndarray, n_high: int) -> int:
    """Order at the largest ratio ``s[n-1] / s[n]`` for n = 1 .. n_high (1-based orders).

    Singular values below ``1e-12 s[0]`` count as ``1e-12 s[0]`` so that exact zeros do
    not produce infinite ratios.
    """
    n_high = max(1, min(n_high, s.size - 1))
    if s.size < 2 or s[0] <= 0:
        return 1
    floor = np.maximum(s[: n_high + 1], 1e-12 * s[0])
    return int(np.argmax(floor[:-1] / floor[1:])) + 1


def choose_horizon(lengths, n_outputs: int, n_inputs: int, n_states: int) -> int:
    """Automatic number of block rows i (rule in :func:`identify` Notes).

    Parameters
    ----------
    lengths : sequence of int
        Frames per clip.
    n_outputs, n_inputs : int
        Non-constant channels.
    n_states : int
        Fixed order, or the upper bound of the automatic order.

    Returns
    -------
    int
        ``clip(i_wellposed, i_min, i_cap)`` with ``i_min = max(2, ceil(n/p) + 1)``,
        ``i_cap = max(i_min, min(MAX_HORIZON, MAX_HANKEL_ROWS // (2 (m + p))))`` and
        ``i_wellposed`` the largest i whose data matrix has at least as many columns
        (``Σ_k (T_k - 2i + 1)``) as the number of clips K times its rows (``1 + 2 i (m + p)``).
    """
    i_min = max(2, math.ceil(n_states / n_outputs) + 1)
    i_cap = max(i_min, min(MAX_HORIZON, MAX_HANKEL_ROWS // (2 * (n_inputs + n_outputs))))
    i_values = np.arange(i_min, i_cap + 1)
    lengths = np.asarray(lengths)
    columns = np.array([np.clip(lengths - 2 * i + 1, 0, None).sum() for i in i_values])
    well_posed = i_values[columns >= lengths.size * (1 + 2 * i_values * (n_inputs + n_outputs))]
    return int(well_posed.max()) if well_posed.size else i_min


def _order_bound(lengths, n_outputs: int, order, max_order, horizon) -> int:
    """The order the horizon rule is sized for: ``order``, or the automatic order's upper bound.

    For the automatic order the bound ``max_order`` (default ``DEFAULT_MAX_ORDER``) is
    lowered, when the shortest clip is too short, to the largest order whose minimal
    horizon still fits: ``(floor(T_min / 2) - 1) p`` (or ``(horizon - 1) p``).
    """
    if order not in ORDER_RULES:
        return order
    bound = max_order or DEFAULT_MAX_ORDER
    i_fit = horizon if horizon != "auto" else min(lengths) // 2
    return max(1, min(bound, (i_fit - 1) * n_outputs))


def block_hankel(x: np.ndarray, n_block_rows: int) -> np.ndarray:
    """Block Hankel matrix of one clip.

    Parameters
    ----------
    x : (n_frames, n_channels) array
    n_block_rows : int

    Returns
    -------
    (n_block_rows * n_channels, n_frames - n_block_rows + 1) array
        Block row k, column j holds ``x[k + j]``.
    """
    windows = np.lib.stride_tricks.sliding_window_view(x, n_block_rows, axis=0)  # (N, d, r)
    return windows.transpose(2, 1, 0).reshape(n_block_rows * x.shape[1], windows.shape[0])


def data_matrix(ys, us, i: int) -> np.ndarray:
    """``[1; U_f; U_p; Y_p; Y_f]`` with i past and i future block rows, clips side by side.

    Parameters
    ----------
    ys, us : sequences of (n_frames_k, n_outputs) and (n_frames_k, n_inputs) arrays
    i : int

    Returns
    -------
    (1 + 2 i (n_inputs + n_outputs), sum_k (n_frames_k - 2 i + 1)) array
        Each column is a window of 2i consecutive frames of one clip. The first row is
        ones: a constant known input, so that the transient of the mean removal (a
        constant forcing of the centred state) is projected out with U_f.
    """
    blocks = []
    for y, u in zip(ys, us):
        hu, hy = block_hankel(u, 2 * i), block_hankel(y, 2 * i)
        split_u, split_y = i * u.shape[1], i * y.shape[1]
        blocks.append(np.vstack([np.ones((1, hu.shape[1])), hu[split_u:], hu[:split_u], hy[:split_y], hy[split_y:]]))
    return np.hstack(blocks)


@dataclass(frozen=True, eq=False)
class LQ:
    """Blocks of ``H = L Q`` for the row partition (1: [1; U_f], 2: W_p = [U_p; Y_p], 3: Y_f).

    ``L1`` (rows, r) are the coordinates of every row of H on an orthonormal basis of the
    row space of block 1 (rank r, found by SVD, so rank-deficient inputs such as a sine
    are handled exactly); ``L2`` (rows of blocks 2-3, rows of blocks 2-3) is the factor of
    blocks 2 and 3 after projecting out block 1 on orthonormal rows, the first of them spanning
    W_p (``L22``, ``L32``: the first columns; ``L33`` lower-triangular), rank-revealing too.
    """

    L1: np.ndarray
    L2: np.ndarray
    n_first: int
    n_past: int


def lq_factor_of_clips(ys, us, i: int) -> LQ:
    """:func:`lq_factor` of ``data_matrix(ys, us, i)`` without forming the data matrix.

    The R factor of ``H^T`` is updated chunk by chunk of about ``LQ_CHUNK_COLUMNS`` columns
    (``R <- qr([R; chunk^T])`` by LAPACK's triangular-pentagonal QR, which costs what one QR of
    ``H^T`` costs), each chunk's windows written straight into a Fortran-ordered buffer, so memory
    stays at one chunk plus the (n_rows, n_rows) factor whatever the clips' length. Block 1 is then
    projected out in the coordinates of ``H = R^T Q``: equal to :func:`lq_factor` up to the signs and
    the choice of orthonormal basis, which no later step depends on.
    """
    n_outputs, n_inputs = ys[0].shape[1], us[0].shape[1]
    n_rows = 1 + 2 * i * (n_inputs + n_outputs)
    R = np.zeros((n_rows, n_rows), order="F")  # a zero R is the factor of no columns
    tpqrt, = scipy.linalg.get_lapack_funcs(("tpqrt",), (R,))
    buffer = np.empty((max(LQ_CHUNK_COLUMNS, n_rows), n_rows), order="F")
    for y, u in zip(ys, us):
        n_columns = y.shape[0] - 2 * i + 1
        for start in range(0, n_columns, len(buffer)):
            width = min(len(buffer), n_columns - start)
            # LAPACK needs a contiguous chunk: a shorter last one is the buffer's first cells reshaped
            chunk = buffer.reshape(-1, order="F")[:width * n_rows].reshape((width, n_rows), order="F")
            _write_windows(chunk.T, y, u, i, start, width)
            R, _, _, info = tpqrt(0, min(n_rows, _QR_BLOCK), R, chunk, overwrite_a=True, overwrite_b=True)
            if info != 0:
                raise np.linalg.LinAlgError(f"QR of the data matrix failed (LAPACK tpqrt info {info})")
    del buffer, chunk
    R[np.tri(n_rows, k=-1, dtype=bool)] = 0.0  # below the diagonal LAPACK leaves its reflectors
    return _lq_from_triangular(R.T, 1 + i * n_inputs, i * (n_inputs + n_outputs))


def _write_windows(out: np.ndarray, y: np.ndarray, u: np.ndarray, i: int, start: int, width: int) -> None:
    """Columns ``start .. start + width - 1`` of one clip's :func:`data_matrix` into ``out`` (n_rows, width)."""
    m, p = u.shape[1], y.shape[1]
    out[0] = 1.0
    row = 1
    for x, lags in ((u, range(i, 2 * i)), (u, range(i)), (y, range(i)), (y, range(i, 2 * i))):
        for lag in lags:  # block row ``lag`` of the clip's block Hankel matrix: x[lag + j]
            out[row:row + x.shape[1]] = x[start + lag:start + lag + width].T
            row += x.shape[1]
    assert row == out.shape[0] == 1 + 2 * i * (m + p)


def _lq_from_factor(L: np.ndarray, n_first: int, n_past: int, triangular: bool = False,
                    first_full_rank: bool = False) -> LQ:
    """:class:`LQ` from any ``H = L Q`` with orthonormal rows of Q (``L = H``, ``Q = I`` included).

    Rank-revealing twice (relative tolerance ``_RANK_RTOL``): block 1's row space by SVD of its
    coefficients, then, off it, the row space of W_p. A W_p row that block 1 already explains
    (the past of a sine input lies in the span of its future) leaves only rounding noise; a QR
    would make that noise a direction of its own, and Y_f's component along it, arbitrary, would
    enter L32. Here only W_p's genuine directions carry L22 and L32; the rest of Y_f is L33.

    A ``triangular`` (lower) L has block 1 in Q's first ``n_first`` directions and W_p in the first
    ``n_first + n_past``: the row spaces are found on those columns only, which hold all of them.
    When block 1's triangle is also of ``first_full_rank``, it spans exactly Q's first ``n_first``
    directions: no SVD finds them, and W_p's rows are left on the next ``n_past`` alone.
    """
    if triangular and first_full_rank:
        coordinates = L[:, :n_first].copy()
        rest = L[n_first:].copy()
        rest[:, :n_first] = 0.0
        past_columns = slice(n_first, n_first + n_past)
    else:
        first_width = n_first if triangular else L.shape[1]
        basis = _row_space(L[:n_first, :first_width])  # (r, first_width): directions of block 1's rows
        coordinates = L[:, :first_width] @ basis.T
        rest = L[n_first:].copy()
        rest[:, :first_width] -= coordinates[n_first:] @ basis
        past_columns = slice(0, n_first + n_past if triangular else L.shape[1])
    past, future = rest[:n_past, past_columns], rest[n_past:]
    directions = _row_space(past)  # (r_past, columns of past_columns)
    L2 = np.zeros((rest.shape[0], rest.shape[0]))
    L2[:n_past, :len(directions)] = past @ directions.T
    L2[n_past:, :len(directions)] = future[:, past_columns] @ directions.T
    future[:, past_columns] -= L2[n_past:, :len(directions)] @ directions
    R = np.linalg.qr(future.T, mode="r")
    L2[n_past:, n_past:n_past + R.shape[0]] = R.T
    return LQ(coordinates, L2, n_first, n_past)


def _lq_from_triangular(L: np.ndarray, n_first: int, n_past: int) -> LQ:
    """:func:`_lq_from_factor` of a lower-triangular ``L`` (n_rows, n_rows), by slicing when it can.

    Row r of a triangular factor lies in the span of Q's first r + 1 rows. When block 1's diagonal
    triangle has full rank (every singular value above ``_RANK_RTOL`` of the largest, the rule of
    :func:`_row_space`), its rows span exactly Q's first ``n_first`` rows, so projecting them out
    zeroes those columns; when W_p's triangle then has full rank too, L22, L32 and L33 are L's
    own blocks. That is the classical LQ: two triangles are tested (:func:`_proven_full_rank`) instead
    of two row-space SVDs and a QR. Any block not proven of full rank (a sine's lags, fewer columns
    than rows, or too ill-conditioned for the proof) takes the general path, whose SVDs decide.
    """
    first_full_rank = _proven_full_rank(L[:n_first, :n_first])
    if not (first_full_rank and _proven_full_rank(L[n_first:n_first + n_past, n_first:n_first + n_past])):
        return _lq_from_factor(L, n_first, n_past, triangular=True, first_full_rank=first_full_rank)
    L2 = L[n_first:, n_first:].copy()
    L2[:n_past, n_past:] = 0.0  # already zero in a triangular factor; explicit for the blocks' contract
    return LQ(L[:, :n_first].copy(), L2, n_first, n_past)


def _proven_full_rank(triangle: np.ndarray) -> bool:
    """True when every singular value of the lower ``triangle`` (n, n) is provably above ``_RANK_RTOL``
    times the largest (the rule of :func:`_row_space`); False when that is not proven (True when empty).

    By its inverse, a third of the flops of the singular values' bidiagonalisation:
    ``s_min / s_max >= 1 / (sqrt(|T|_1 |T|_inf) sqrt(|T^-1|_1 |T^-1|_inf))``.
    """
    if triangle.size == 0:
        return True
    inverse, info = scipy.linalg.lapack.dtrtri(triangle, lower=1)
    if info != 0 or not np.isfinite(inverse).all():
        return False
    inverse = np.tril(inverse)  # LAPACK leaves the input's strict upper triangle (zeros here) as it was
    with np.errstate(over="ignore"):  # a near-singular triangle's inverse overflows the product: not proven
        return bool(1.0 / np.sqrt(_norm_product(triangle) * _norm_product(inverse)) > _RANK_RTOL)


def _thin_svd(matrix: np.ndarray):
    """(U, s, vt) of the thin SVD; LAPACK's divide and conquer (gesdd) first, its QR iteration (gesvd) when
    that does not converge, which gesdd does not always on the triangular factors' blocks."""
    try:
        return np.linalg.svd(matrix, full_matrices=False)
    except np.linalg.LinAlgError:
        return scipy.linalg.svd(matrix, full_matrices=False, lapack_driver="gesvd")


def _norm_product(matrix: np.ndarray) -> float:
    """``|M|_1 |M|_inf``, whose square root bounds the 2-norm from above."""
    magnitude = np.abs(matrix)
    return float(magnitude.sum(axis=0).max() * magnitude.sum(axis=1).max())


def _row_space(rows: np.ndarray) -> np.ndarray:
    """(r, k) orthonormal basis of the row space of ``rows`` (n, k), singular values above
    ``_RANK_RTOL`` times the largest."""
    if rows.size == 0:
        return np.zeros((0, rows.shape[1]))
    _, s, vt = _thin_svd(rows)
    return vt[_significant(s)]


def _significant(s: np.ndarray) -> np.ndarray:
    """(r,) bool: the non-increasing singular values ``s`` (r,) above ``_RANK_RTOL`` times the largest
    (none when all are zero); the rank rule of every rank-revealing step here."""
    return s > _RANK_RTOL * s[0] if s.size and s[0] > 0 else np.zeros(s.size, dtype=bool)


def lq_factor(H: np.ndarray, n_first: int, n_past: int) -> LQ:
    """LQ factorisation of the data matrix (QR of the transpose), block 1 rank-revealing.

    Parameters
    ----------
    H : (n_rows, n_columns) array
        Data matrix, rows ordered as in :func:`data_matrix`.
    n_first, n_past : int
        Rows of block 1 ([1; U_f]) and block 2 (W_p).
    """
    return _lq_from_factor(H, n_first, n_past)  # H = H I: the identity's rows are orthonormal


def weighted_svd(lq: LQ, method: str):
    """Weighted SVD of the projected future outputs.

    Returns
    -------
    U1 : (i n_outputs, r) array
        Left singular vectors.
    s : (r,) array
        Singular values, non-increasing.
    w1_inverse : (i n_outputs, i n_outputs) array
        Inverse of the row weighting (identity for MOESP and N4SID).
    """
    past = lq.n_past
    L22, L32, L33 = lq.L2[:past, :past], lq.L2[past:, :past], lq.L2[past:, past:]
    w1_inverse = np.eye(L32.shape[0])
    if method == "moesp":
        weighted = L32
    elif method == "n4sid":
        oblique = np.linalg.lstsq(L22.T, L32.T, rcond=None)[0].T  # L32 L22^+
        weighted = oblique @ np.hstack([lq.L1[lq.n_first:lq.n_first + past], L22])
    else:
        values, vectors = np.linalg.eigh(L32 @ L32.T + L33 @ L33.T)
        values = np.maximum(values, 1e-10 * max(values.max(), 1e-300))
        w1_inverse = (vectors * np.sqrt(values)) @ vectors.T
        weighted = ((vectors / np.sqrt(values)) @ vectors.T) @ L32
    U, s = _left_singular_vectors(weighted)
    return U, s, w1_inverse


def _left_singular_vectors(matrix: np.ndarray):
    """(U (rows, r), s (r,)) of the thin SVD of ``matrix`` (rows, columns), r = min(rows, columns).

    A wide matrix is first reduced to its square triangular factor (``matrix = R^T Q^T``, which has
    the same U and s): the right singular vectors, which nothing here reads, then cost nothing.
    """
    if matrix.shape[1] > matrix.shape[0]:
        matrix = scipy.linalg.qr(matrix.T, mode="r", check_finite=False)[0][:matrix.shape[0]].T
    U, s, _ = _thin_svd(matrix)
    return U, s


def realise_ac(gamma: np.ndarray, n_outputs: int):
    """A and C from the extended observability matrix Γ (i n_outputs, n).

    ``C = Γ[:p]`` and ``A`` the least-squares solution of ``Γ[:-p] A = Γ[p:]``.
    """
    C = gamma[:n_outputs].copy()
    A = np.linalg.lstsq(gamma[:-n_outputs], gamma[n_outputs:], rcond=None)[0]
    return A, C


def stabilise(A: np.ndarray, radius: float = STABLE_RADIUS) -> np.ndarray:
    """A with every eigenvalue of modulus > radius reflected (λ → λ/|λ|²) and shrunk to ≤ radius.

    Works on the real Schur form ``A = Z T Zᵀ``: each 1x1 or 2x2 diagonal block of T with
    eigenvalue modulus ρ > radius is scaled by ``min(1/ρ, radius)/ρ``; Z is orthogonal, so
    the other eigenvalues and the conditioning are untouched. For a strongly non-normal A
    (high orders on short clips) rounding in ``Z T Zᵀ`` can move eigenvalues back outside;
    then the whole matrix is scaled by ``radius / ρ(A)`` until the computed spectral radius
    is within ``radius`` (mathematically one scaling suffices; the computed eigenvalues of
    a near-defective matrix are themselves uncertain, so it is checked as computed).
    The result can still exceed ``radius`` after ``STABILISE_SCALINGS`` scalings; the
    caller checks (:func:`identify` then warns).
    """
    T, Z = scipy.linalg.schur(A, output="real")
    n = T.shape[0]
    k = 0
    while k < n:  # one step per diagonal block (at most n), not per matrix cell
        size = 2 if k + 1 < n and T[k + 1, k] != 0 else 1
        block = T[k:k + size, k:k + size]
        rho = abs(block[0, 0]) if size == 1 else math.sqrt(abs(np.linalg.det(block)))
        if rho > radius:
            T[k:k + size, k:k + size] = block * (min(1.0 / rho, radius) / rho)
        k += size
    stabilised = Z @ T @ Z.T
    for _ in range(STABILISE_SCALINGS):  # computed eigenvalues of a near-defective A are themselves inexact
        rho = np.max(np.abs(np.linalg.eigvals(stabilised))) if n else 0.0
        if rho <= radius:
            break
        stabilised = stabilised * (radius / rho)
    return stabilised


def estimate_bdx0(A, C, ys, us, direct, estimate_x0: bool, dynamic=None, *, notes=None, penalty=None,
                  feedthrough_space=None):
    """B, D and per-clip x0 minimising the simulation error, A and C fixed.

    Parameters
    ----------
    A : (n, n), C : (p, n) arrays
    ys, us : sequences of (T_k, p) and (T_k, m) arrays (centred)
    direct : (m,) bool array
        Input columns with feedthrough; D is zero in the other columns.
    estimate_x0 : bool
    dynamic : (m,) bool array, optional
        Input columns that drive the state (default all); B is zero in the other columns.
    notes : list, optional
        Receives a warning text when the normal equations were not positive definite.
    penalty : (m,) float array, optional
        Ridge weight per input column, added to the normal equations of its B entries (in the
        modal coordinates of B) and of its D column; default none.
    feedthrough_space : _ColumnSpace, optional
        ``_column_space(vstack(us)[:, direct])``, which depends on the inputs only: callers that
        fit several orders to the same inputs pass it once computed.

    Returns
    -------
    B : (n, m), D : (p, m), x0s : (n_clips, n) arrays
    states : (sum of T_k, n) array
        The state sequences of the clips under these B and x0, stacked (for :func:`refit_cd`).

    Notes
    -----
    D is eliminated by projecting every regressor and the output onto the orthogonal
    complement of the feedthrough input columns (``Π⊥ = I - U U⁺`` over all frames), then
    recovered as ``D = (Y - Ŷ_x)ᵀ U⁺``. The regressors of B and x0 are the output
    responses to their unit entries; in the real modal basis of A they are first-order
    filters of each input channel (``scipy.signal.lfilter``, one per eigenvalue), so the
    normal equations are the (n m)² product of a (T, n m) array with itself combined with
    the (n, n) spatial Gram ``(C V)ᵀ C V``, instead of a (T p, n m) regression matrix.
    When A's eigenvectors are ill-conditioned the state responses to unit entries are
    propagated directly (``_normal_equations_direct``, memory T n² m).
    """
    n, m, n_clips = A.shape[0], us[0].shape[1], len(ys)
    dynamic = np.ones(m, dtype=bool) if dynamic is None else np.asarray(dynamic, dtype=bool)
    n_extra, m_dynamic = (n_clips if estimate_x0 else 0), int(dynamic.sum())
    u_all = np.vstack(us)
    D = np.zeros((C.shape[0], m))
    B, x0s = np.zeros((n, m)), np.zeros((n_clips, n))
    series = None  # the modal series of the clips, when kept: the states are their combination
    space = _column_space(u_all[:, direct]) if feedthrough_space is None else feedthrough_space
    basis_u = space.basis
    if n and m_dynamic + n_extra:
        drives = [u[:, dynamic] for u in us]
        modal = _modal_basis(A)
        if modal is not None:
            gram, rhs, V, series = _normal_equations_modal(A, C, ys, drives, n_extra, basis_u, modal)
        else:
            gram, rhs, V = _normal_equations_direct(A, C, ys, drives, n_extra, basis_u)
        if penalty is not None:  # theta is (n, m_dynamic + n_extra) row-major: B's columns first
            ridge = np.zeros((n, m_dynamic + n_extra))
            ridge[:, :m_dynamic] = np.asarray(penalty)[dynamic]
            gram = gram + np.diag(ridge.ravel())
        theta = _solve_symmetric(gram, rhs, notes).reshape(n, m_dynamic + n_extra)
        B[:, dynamic] = V @ theta[:, :m_dynamic]
        x0s = (V @ theta[:, m_dynamic:]).T if estimate_x0 else x0s
    states = _clip_states(A, B, x0s, us) if series is None else _modal_states(series, theta, modal)
    if direct.any():
        residual = np.vstack(ys) - states @ C.T
        if penalty is None or not np.any(np.asarray(penalty)[direct]):
            D[:, direct] = space.least_squares(residual).T
        else:
            D[:, direct] = _ridge_lstsq(u_all[:, direct], residual, np.asarray(penalty)[direct]).T
    return B, D, x0s, states


def _clip_states(A, B, x0s, us) -> np.ndarray:
    """(sum of T_k, n) the state sequences ``x[t+1] = A x[t] + B u[t]`` from each clip's x0, stacked."""
    return np.vstack([_state_sequence(A, u @ B.T, x0) for u, x0 in zip(us, x0s)])


def _ridge_lstsq(regressor: np.ndarray, target: np.ndarray, penalty=None) -> np.ndarray:
    """argmin_X |regressor X - target|^2 + sum_j penalty[j] |X[j]|^2; plain least squares without penalty.

    ``regressor`` (T, k), ``target`` (T, ...), ``penalty`` (k,) or None; returns (k, ...). By the
    Jacobi-scaled normal equations when LAPACK's condition estimate of them is above
    ``_NORMAL_EQUATIONS_RCOND`` (then X carries at most that many lost digits, below any reported
    figure, for a tenth of the SVD's time); otherwise by the SVD (minimum norm, any rank).
    """
    solution = _normal_equations_solution(regressor, target, penalty)
    if solution is not None:
        return solution
    if penalty is None or not np.any(penalty):
        return np.linalg.lstsq(regressor, target, rcond=None)[0]
    root = np.sqrt(np.asarray(penalty, dtype=np.float64))
    stacked = np.vstack([regressor, np.diag(root)])
    return np.linalg.lstsq(stacked, np.vstack([target, np.zeros((root.size,) + target.shape[1:])]), rcond=None)[0]


def _normal_equations_solution(regressor: np.ndarray, target: np.ndarray, penalty=None):
    """:func:`_ridge_lstsq` by Cholesky of the Jacobi-scaled Gram, or None when that is not well conditioned."""
    k = regressor.shape[1]
    if k == 0 or regressor.shape[0] < k:
        return None
    gram = regressor.T @ regressor
    if penalty is not None:
        gram[np.diag_indices(k)] += np.asarray(penalty, dtype=np.float64)
    diagonal = np.diag(gram)
    if not np.all(np.isfinite(diagonal)) or np.any(diagonal <= 0):
        return None
    scaled, scale = _jacobi_scaled(gram)
    factor, info = scipy.linalg.lapack.dpotrf(scaled, lower=0)
    if info != 0:
        return None
    rcond, info = scipy.linalg.lapack.dpocon(factor, np.linalg.norm(scaled, 1))
    if info != 0 or not rcond > _NORMAL_EQUATIONS_RCOND:
        return None
    shape = (-1,) + (1,) * (target.ndim - 1)
    solution, info = scipy.linalg.lapack.dpotrs(factor, (regressor.T @ target) / scale.reshape(shape))
    return solution / scale.reshape(shape) if info == 0 else None


@dataclass(frozen=True, eq=False)
class _ColumnSpace:
    """The thin SVD ``X = basis diag(s) vt`` of a (T, m) regressor, singular values above ``_RANK_RTOL``
    of the largest only (rank r): the projection off its columns and its minimum-norm least squares."""

    basis: np.ndarray  # (T, r) orthonormal
    s: np.ndarray  # (r,)
    vt: np.ndarray  # (r, m)

    def least_squares(self, target: np.ndarray) -> np.ndarray:
        """(m, k) the minimum-norm ``argmin_X |regressor X - target|`` for a (T, k) target."""
        return self.vt.T @ ((self.basis.T @ target) / self.s[:, None])


def _column_space(u_all: np.ndarray) -> _ColumnSpace:
    """:class:`_ColumnSpace` of the (T, m) input (rank-revealing SVD)."""
    if u_all.shape[1] == 0:
        return _ColumnSpace(np.zeros((u_all.shape[0], 0)), np.zeros(0), np.zeros((0, 0)))
    U, s, vt = _thin_svd(u_all)
    keep = _significant(s)
    return _ColumnSpace(U[:, keep], s[keep], vt[keep])


def _modal_basis(A):
    """Real modal basis of A, or None when the eigenvectors are too ill-conditioned.

    Returns (eigenvalues, V, source, column, sign): ``V`` (n, n) real with columns Re v and
    Im v for each complex pair. For slot q the output regressor of parameter (q, j) is
    ``Σ_c sign[q, c] (C V)[:, column[q, c]] s[t, source[q, c], j]`` where ``s`` holds the
    real (slot q1) and imaginary (slot q2) parts of the modal filter outputs.
    """
    eigenvalues, vectors = np.linalg.eig(A)
    n = A.shape[0]
    first = np.flatnonzero(eigenvalues.imag > 0)  # LAPACK: pairs adjacent, positive imaginary part first
    second = first + 1
    if second.size and (second.max() >= n or not np.allclose(eigenvalues[second], eigenvalues[first].conj())):
        return None
    V = vectors.real.copy()
    V[:, second] = vectors[:, first].imag
    if np.linalg.cond(V) > MODAL_CONDITION_LIMIT:
        return None
    slots = np.arange(n)
    source, column = np.stack([slots, slots], 1), np.stack([slots, slots], 1)
    sign = np.tile([1.0, 0.0], (n, 1))
    source[first], column[first], sign[first] = np.c_[first, second], np.c_[first, second], [1.0, -1.0]
    source[second], column[second], sign[second] = np.c_[second, first], np.c_[first, second], [1.0, 1.0]
    return eigenvalues, V, source, column, sign


def _modal_series(eigenvalues, u, n_extra, clip_index):
    """Real and imaginary parts of ``f[t] = Σ_{k<t} λ^(t-1-k) u[k]`` per mode; (n, m + n_extra, T).

    The x0 columns hold ``λ^t`` in the column of their own clip and zero elsewhere. Time is the
    last axis so that every filter writes one contiguous row (the (T, n (m + n_extra)) regressor
    is the transposed reshape, Fortran-ordered, with no copy).
    """
    T, m, n = u.shape[0], u.shape[1], eigenvalues.size
    series = np.zeros((n, m + n_extra, T))
    signals = np.ascontiguousarray(u.T)  # (m, T): lfilter along the last axis writes rows
    for q in np.flatnonzero(eigenvalues.imag >= 0):  # one filter per mode or conjugate pair
        pair = eigenvalues[q].imag > 0
        lam = eigenvalues[q] if pair else eigenvalues[q].real
        filtered = scipy.signal.lfilter([0.0, 1.0], [1.0, -lam], signals, axis=-1) if m else np.zeros((0, T))
        free = _powers(lam, T)
        series[q, :m] = filtered.real
        if n_extra:
            series[q, m + clip_index] = free.real
        if pair:
            series[q + 1, :m] = filtered.imag
            if n_extra:
                series[q + 1, m + clip_index] = free.imag
    return series


def _powers(lam, n_frames: int) -> np.ndarray:
    """``λ^t`` for t = 0 .. n_frames - 1 (real or complex like λ) by a running product: a complex or
    negative ``λ ** t`` goes through ``exp(t log λ)`` per frame, over ten times slower (relative error
    about t eps either way)."""
    factors = np.full(n_frames, lam)
    if n_frames:
        factors[0] = 1.0
    return np.cumprod(factors)


def _normal_equations_modal(A, C, ys, us, n_extra, basis_u, modal):
    """Normal equations of B and x0 in the real modal basis ``V`` of A: (gram, rhs, V).

    One clip's modal series at a time; the projection off ``basis_u`` enters through
    :class:`_ProjectedProducts`, so no projected copy of the series is made.
    """
    eigenvalues, V, source, column, sign = modal
    n = A.shape[0]
    W = C @ V
    products = _ProjectedProducts(basis_u)
    keep = n * (us[0].shape[1] + n_extra) * sum(y.shape[0] for y in ys) <= _KEPT_SERIES_CELLS
    kept = []
    for k, (y, u) in enumerate(zip(ys, us)):
        series = _modal_series(eigenvalues, u, n_extra, k)
        products.add(series.reshape(-1, series.shape[-1]).T, y @ W)
        if keep:
            kept.append(series)
    width = us[0].shape[1] + n_extra
    temporal = products.gram().reshape(n, width, n, width)
    projected = products.cross().reshape(n, n, width)  # (output mode w, mode i, column j)
    spatial = W.T @ W
    gram = np.zeros((n, width, n, width))
    for c in (0, 1):
        for c2 in (0, 1):
            weight = np.outer(sign[:, c], sign[:, c2]) * spatial[np.ix_(column[:, c], column[:, c2])]
            gram += weight[:, None, :, None] * temporal[source[:, c]][:, :, source[:, c2], :]
    rhs = sum(sign[:, c, None] * projected[column[:, c], source[:, c], :] for c in (0, 1))
    return gram.reshape(n * width, n * width), rhs.ravel(), V, (kept if keep else None)


def _modal_states(series, theta: np.ndarray, modal) -> np.ndarray:
    """(sum of T_k, n) the clips' states under the parameters ``theta`` (n, width) of
    :func:`_normal_equations_modal`, from its per-clip modal series (n, width, T_k): the regressors
    of the state itself, so no second recursion runs.

    Slot q's parameters act through ``Σ_c sign[q, c] V[:, column[q, c]] series[source[q, c]]``;
    ``source[:, 0]`` is the identity and ``source[:, 1]`` swaps the slots of each conjugate pair.
    """
    _, V, source, column, sign = modal
    swap = source[:, 1]
    out = []
    for clip_series in series:
        own = np.matmul(theta[:, None, :], clip_series)[:, 0, :]  # (n, T): θ[q] · series[q]
        paired = np.matmul(theta[swap][:, None, :], clip_series)[:, 0, :][swap]  # θ[q] · series[swap[q]]
        out.append((V[:, column[:, 0]] @ (sign[:, 0, None] * own) + V[:, column[:, 1]] @ (sign[:, 1, None] * paired)).T)
    return np.vstack(out)


def _normal_equations_direct(A, C, ys, us, n_extra, basis_u):
    """Normal equations from the state responses to unit entries of B and x0 (any A).

    The responses (frames, n, n * width) are propagated ``_RESPONSE_CELLS`` entries at a time
    and folded into the products at once, so memory does not grow with the clips' length.
    """
    n = A.shape[0]
    values, vectors = np.linalg.eigh(C.T @ C)
    factor = np.sqrt(np.maximum(values, 0.0))[:, None] * vectors.T
    weighted = _ProjectedProducts(basis_u)  # rows (frame, state) of factor @ responses: the Gram
    responses = _ProjectedProducts(basis_u)  # rows frame of the responses, against y C: the rhs
    for k, (y, u) in enumerate(zip(ys, us)):
        for start, chunk in _unit_responses(A, u, n_extra, k):
            frames = slice(start, start + len(chunk))
            weighted.add(np.einsum("ab,tbk->tak", factor, chunk), per_row=n)
            responses.add(chunk.reshape(len(chunk), -1), (y[frames] @ C))
    K = n * (us[0].shape[1] + n_extra)
    rhs = np.einsum("ak->k", responses.cross().reshape(n, n, K).diagonal(axis1=0, axis2=1).T)
    return weighted.gram(), rhs, np.eye(n)


def _unit_responses(A, u, n_extra, clip_index):
    """State responses P[t, :, q, j] to e_q u_j (and to x0 = e_q for this clip's x0 column).

    Yields (first frame, (frames, n, n * width) chunk) of about ``_RESPONSE_CELLS`` entries each.
    """
    T, m, n = u.shape[0], u.shape[1], A.shape[0]
    width = m + n_extra
    current = np.zeros((n, n, width))
    if n_extra:
        current[:, :, m + clip_index] = np.eye(n)
    identity = np.eye(n)[:, :, None]
    step = max(1, _RESPONSE_CELLS // current.size)
    for start in range(0, T, step):
        responses = np.empty((min(step, T - start), n, n, width))
        for offset in range(len(responses)):  # sequential state recursion, vectorised over all unit entries
            responses[offset] = current
            current = (A @ current.reshape(n, -1)).reshape(n, n, width)
            current[:, :, :m] += identity * u[start + offset]
        yield start, responses.reshape(len(responses), n, -1)


class _ProjectedProducts:
    """``F^T F`` and ``G^T F`` of regressors F and targets G, both projected off ``basis``'s
    columns along time (``P = I - B B^T``, B (T, r) orthonormal), accumulated block by block.

    ``(P F)^T P F = F^T F - (B^T F)^T B^T F`` and likewise for G, so neither projected array is
    formed. Blocks are added in time order; a block of ``per_row`` rows per frame (F (t, rows, K))
    projects each row position along time on its own.
    """

    def __init__(self, basis: np.ndarray) -> None:
        self.basis, self.frame = basis, 0
        self.ff = self.gf = self.bf = self.bg = 0.0

    def add(self, F: np.ndarray, G: np.ndarray | None = None, per_row: int = 0) -> None:
        b = self.basis[self.frame:self.frame + F.shape[0]]
        self.frame += F.shape[0]
        if per_row:  # F (t, rows, K): row position a of every frame is one regressor series
            flat = F.reshape(-1, F.shape[-1])
            self.ff = self.ff + flat.T @ flat
            self.bf = self.bf + np.einsum("tr,tak->rak", b, F)
            return
        self.ff = self.ff + F.T @ F
        self.bf = self.bf + b.T @ F
        if G is not None:
            self.gf = self.gf + G.T @ F
            self.bg = self.bg + b.T @ G

    def gram(self) -> np.ndarray:
        if self.basis.shape[1] == 0:
            return self.ff
        bf = np.reshape(self.bf, (-1, np.shape(self.ff)[-1]))
        return self.ff - bf.T @ bf

    def cross(self) -> np.ndarray:
        if self.basis.shape[1] == 0:
            return self.gf
        return self.gf - np.transpose(self.bg) @ self.bf


def _solve_symmetric(gram: np.ndarray, rhs: np.ndarray, notes=None) -> np.ndarray:
    """Solve the PSD normal equations with Jacobi scaling and a ridge of 1e-10 (relative).

    Cholesky first; when it fails (not positive definite in floating point) a
    minimum-norm least-squares solution, noted in ``notes`` (a list) when given.
    """
    scaled, scale = _jacobi_scaled(gram)
    scaled[np.diag_indices_from(scaled)] += 1e-10
    try:
        solution = scipy.linalg.cho_solve(scipy.linalg.cho_factor(scaled), rhs / scale)
    except np.linalg.LinAlgError:
        solution = np.linalg.lstsq(scaled, rhs / scale, rcond=1e-12)[0]
        if notes is not None:
            notes.append(f"B, D, x0 normal equations ({gram.shape[0]} unknowns) not positive definite: "
                         "Cholesky failed, least-squares solution used (parameters poorly determined)")
    return solution / scale


def _jacobi_scaled(gram: np.ndarray):
    """(scaled, scale): the symmetric (k, k) ``gram`` with unit diagonal, ``gram / outer(scale, scale)``,
    and its (k,) ``scale`` = sqrt of the diagonal (1 where that is zero)."""
    scale = np.sqrt(np.maximum(np.diag(gram), 0.0))
    scale[scale == 0] = 1.0
    return gram / np.outer(scale, scale), scale


def refit_cd(A, B, x0s, ys, us, direct, penalty=None, states=None):
    """C and D by least squares on the simulated state ``[X U_d] [C D_d]ᵀ ≈ Y`` (A, B, x0 fixed).

    ``direct`` (m,) bool marks the input columns with feedthrough; ``penalty`` (m,), optional, the
    ridge weight of each input column's D (C is not penalised); ``states`` (sum of T_k, n), optional,
    the clips' state sequences under A, B, x0 when already simulated (:func:`estimate_bdx0` returns them).
    """
    n, m = A.shape[0], B.shape[1]
    states = _clip_states(A, B, x0s, us) if states is None else states
    regressor = np.hstack([states, np.vstack(us)[:, direct]])
    C, D = np.zeros((ys[0].shape[1], n)), np.zeros((ys[0].shape[1], m))
    if regressor.shape[1]:
        weights = None if penalty is None else np.r_[np.zeros(n), np.asarray(penalty)[direct]]
        solution = _ridge_lstsq(regressor, np.vstack(ys), weights).T
        C, D[:, direct] = solution[:, :n], solution[:, n:]
    return C, D


def _fit_percent(ys, y_hats) -> np.ndarray:
    """MATLAB fit per channel, 100 (1 - |y - ŷ| / |y - mean y|), over all clips (centred data)."""
    y, y_hat = np.vstack(ys), np.vstack(y_hats)
    spread = np.linalg.norm(y - y.mean(axis=0), axis=0)
    return 100.0 * (1.0 - np.linalg.norm(y - y_hat, axis=0) / np.where(spread > 0, spread, 1.0))


def _to_physical(model: _Candidate, prepared: _Prepared, dt, diagnostics) -> LDS:
    """Undo scaling and re-insert constant channels (zero rows of C, D; zero columns of B, D)."""
    n = model.A.shape[0]
    p_full, m_full = prepared.output_active.size, prepared.input_active.size
    B, C, D = np.zeros((n, m_full)), np.zeros((p_full, n)), np.zeros((p_full, m_full))
    B[:, prepared.input_active] = model.B / prepared.input_scale
    C[prepared.output_active] = model.C * prepared.output_scale[:, None]
    D[np.ix_(prepared.output_active, prepared.input_active)] = (
        model.D * prepared.output_scale[:, None] / prepared.input_scale)
    diagnostics["x0_per_clip"] = model.x0s.tolist()
    diagnostics["constant_outputs"] = np.flatnonzero(~prepared.output_active).tolist()
    diagnostics["constant_inputs"] = np.flatnonzero(~prepared.input_active).tolist()
    output_offset = prepared.output_offset.copy()
    output_offset[prepared.output_active] += model.offset * prepared.output_scale
    diagnostics["output_mean"] = prepared.output_offset.tolist()
    return LDS(model.A, B, C, D, model.x0s[0], output_offset, prepared.input_offset, dt, diagnostics)


def _static_model(prepared: _Prepared, method, feedthrough, dt, ridge=0.0) -> LDS:
    """Order 0: no states, ``y = offset + D (u - input offset)`` with D by least squares over every clip.

    The model that says the pose is the input's instantaneous image; with no (or a zero) input
    it is the training clips' mean. Order selection compares the dynamic orders against it.
    """
    n_inputs = prepared.us[0].shape[1]
    D = np.zeros((prepared.ys[0].shape[1], n_inputs))
    if feedthrough and n_inputs:
        u_all = np.vstack(prepared.us)
        D = _ridge_lstsq(u_all, np.vstack(prepared.ys), np.full(n_inputs, ridge * u_all.shape[0])).T
    fit = float(np.mean(_fit_percent(prepared.ys, [u @ D.T for u in prepared.us]))) if D.shape[0] else 100.0
    static = _Candidate(np.zeros((0, 0)), np.zeros((0, n_inputs)), np.zeros((D.shape[0], 0)), D,
                        np.zeros((len(prepared.ys), 0)), np.zeros(D.shape[0]), fit, False)
    diagnostics = {"method": method, "horizon": 0, "order": 0, "order_rule": "static (no states)",
                   "singular_values": [], "fit": fit, "candidate_fits": {}, "stabilised": False,
                   "n_clips": len(prepared.ys), "n_frames": [clip.shape[0] for clip in prepared.ys], "warnings": []}
    return _to_physical(static, prepared, dt, diagnostics)


def _constant_model(prepared: _Prepared, method, dt) -> LDS:
    """All outputs constant: a model without states whose output is the offset."""
    empty = _Candidate(np.zeros((0, 0)), np.zeros((0, prepared.us[0].shape[1])),
                       np.zeros((0, 0)), np.zeros((0, prepared.us[0].shape[1])),
                       np.zeros((len(prepared.ys), 0)), np.zeros(0), 100.0, False)
    diagnostics = {"method": method, "horizon": 0, "order": 0, "order_rule": "all outputs constant",
                   "singular_values": [], "fit": 100.0, "candidate_fits": {}, "stabilised": False,
                   "n_clips": len(prepared.ys), "n_frames": [clip.shape[0] for clip in prepared.ys], "warnings": []}
    return _to_physical(empty, prepared, dt, diagnostics)


def _prepare(ys, us, scaling: str = "channel") -> _Prepared:
    """Step 1: offsets (means over all clips), constant channels, scaling (``SCALINGS``)."""
    if scaling not in SCALINGS:
        raise ValueError(f"unknown scaling {scaling!r}; valid choices are {SCALINGS}")
    y_all, u_all = np.vstack(ys), np.vstack(us)
    output_offset, input_offset = y_all.mean(axis=0), u_all.mean(axis=0)
    output_active, output_scale = _active_channels(y_all - output_offset, y_all)
    input_active, input_scale = _active_channels(u_all - input_offset, u_all)
    output_scale, input_scale = _weighted(output_scale, scaling), _weighted(input_scale, scaling)
    ys = tuple((y - output_offset)[:, output_active] / output_scale for y in ys)
    us = tuple((u - input_offset)[:, input_active] / input_scale for u in us)
    return _Prepared(ys, us, output_offset, input_offset, output_scale, input_scale, output_active, input_active)


def _weighted(spread: np.ndarray, scaling: str) -> np.ndarray:
    """(n_active,) divisors of the active channels from their standard deviations ``spread``."""
    if scaling == "channel" or spread.size == 0:
        return spread
    typical = float(np.sqrt(np.mean(spread ** 2)))
    if scaling == "block":
        return np.full_like(spread, typical)
    return np.maximum(spread, VARIANCE_FLOOR * typical)


def _active_channels(centred: np.ndarray, raw: np.ndarray):
    """Non-constant channels (peak-to-peak above 1e-12 of the magnitude) and their std."""
    spread = np.ptp(raw, axis=0) if raw.shape[0] else np.zeros(raw.shape[1])
    magnitude = np.max(np.abs(raw), axis=0, initial=0.0)
    active = spread > _CONSTANT_RTOL * np.maximum(magnitude, 1.0)
    return active, centred[:, active].std(axis=0)


def _check_options(order, method, horizon, max_order, feedthrough, stable, estimate_x0) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid choices are {METHODS}")
    if not (order in ORDER_RULES or _is_int(order) and order >= 0):
        raise ValueError(f"order must be one of {ORDER_RULES} or an int >= 0 (0: static, no states), "
                         f"got {order!r}")
    if not (horizon == "auto" or _is_int(horizon) and horizon >= 2):
        raise ValueError(f"horizon must be 'auto' or an int >= 2, got {horizon!r}")
    if not (max_order is None or _is_int(max_order) and max_order >= 1):
        raise ValueError(f"max_order must be None or an int >= 1, got {max_order!r}")
    for name, value in (("feedthrough", feedthrough), ("stable", stable), ("estimate_x0", estimate_x0)):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name} must be True or False, got {value!r}")


def _check_ridge(ridge) -> None:
    if isinstance(ridge, (bool, np.bool_)) or not isinstance(ridge, (int, float, np.integer, np.floating)) \
            or not np.isfinite(ridge) or ridge < 0:
        raise ValueError(f"ridge must be a finite number >= 0, got {ridge!r}")


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _as_clips(y, u):
    """Validate y and u into two tuples of float64 arrays (one (T_k, p) and (T_k, m) per clip)."""
    many = isinstance(y, (list, tuple))
    ys = list(y) if many else [y]
    if not ys:
        raise ValueError("y is an empty list; at least one clip is needed")
    if u is None:
        us = [None] * len(ys)
    elif isinstance(u, (list, tuple)) != many:
        raise ValueError("y and u must both be lists of clips or both be single arrays")
    else:
        us = list(u) if many else [u]
    if len(us) != len(ys):
        raise ValueError(f"y has {len(ys)} clips but u has {len(us)}")
    ys = [_clip_array("y", y_k, k if many else None) for k, y_k in enumerate(ys)]
    us = [np.zeros((y_k.shape[0], 0)) if u_k is None else _clip_array("u", u_k, k if many else None, allow_empty=True)
          for k, (y_k, u_k) in enumerate(zip(ys, us))]
    for k, (y_k, u_k) in enumerate(zip(ys, us)):
        where = f" in clip {k}" if many else ""
        if u_k.shape[0] != y_k.shape[0]:
            raise ValueError(f"y has {y_k.shape[0]} frames but u has {u_k.shape[0]}{where}")
        if y_k.shape[1] != ys[0].shape[1] or u_k.shape[1] != us[0].shape[1]:
            raise ValueError(f"clip {k} has {y_k.shape[1]} outputs and {u_k.shape[1]} inputs; clip 0 has "
                             f"{ys[0].shape[1]} and {us[0].shape[1]}")
    return ys, us


def _clip_array(name, value, clip, allow_empty=False) -> np.ndarray:
    where = f" (clip {clip})" if clip is not None else ""
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise ValueError(f"{name}{where} has dtype {array.dtype}, expected a real number type")
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2:
        raise ValueError(f"{name}{where} has shape {array.shape}, expected (n_frames, n_channels)")
    if array.shape[0] == 0 or (array.shape[1] == 0 and not allow_empty):
        raise ValueError(f"{name}{where} is empty: shape {array.shape}")
    array = np.array(array, dtype=np.float64)
    bad = ~np.isfinite(array)
    if bad.any():
        frame, channel = np.argwhere(bad)[0]
        raise ValueError(f"{name}{where} is {array[frame, channel]} at frame {frame}, channel {channel}")
    check_magnitude(array, f"{name}{where}")
    return array
