"""The paper's pipeline for one group: inputs -> per-block identification -> reconstruction -> metrics.

This is the unit that Blender operators and headless scripts call. It is written as a
generator of small steps (:meth:`Experiment.steps`) so that a modal Blender operator can
run one step per timer tick, report progress and stop cleanly on Esc; :func:`run` simply
drains it.
"""

from __future__ import annotations

import functools
import textwrap
import time
from dataclasses import dataclass, field, make_dataclass
from typing import Callable, Iterator, Sequence

import numpy as np

from . import baselines, blas_threads, limits, metrics, options, reference_pose, rotations, signals, sysid, validation
from . import blocks as body_parts
from .choices import (  # noqa: F401
    ALIGNED_INPUTS,
    ALIGNMENTS,
    BLOCK_INPUTS,
    GROUP_INPUTS,
    METHODS,
    PAPER_INPUTS,
    PERFORMER_OFFSETS,
    PRIORS,
    RIDGES,
)
from .lds import LDS, combine_blocks
from .motion import Motion, check_group
from .options import (  # noqa: F401
    DEFAULT_WARM_FRAMES,
    EVALUATIONS,
    GENERATION_ALIGNMENT,
    GENERATION_PRIOR,
    GROUP_MODEL_MIN_TRAINING,
    MIN_GENERATION_CLIPS,
    MODELS,
    ORDER_RULES,
    PRESETS,
)

# The order validation of a held-out clip leaves each training clip out in turn. With this many clips
# left in a fold it is nested (_nested_folds): the fold builds its references, prior and inputs from
# its own training clips, each referenced by the others only, as the held-out clip's fold is, and its
# fits serve two held-out clips. With two left, each would be in its own reference (the paper's
# inclusion), unlike the fold it stands for, so smaller groups validate on the held-out clip's fold
# (the clip left out still shapes its references); measured on the CMU walks, nesting there made every
# input worse (4.37 -> 4.44-4.75 deg).
NESTED_MIN_TRAINING = 3
_SYSID_ORDER = {"in-sample": "auto", "hankel": "gap"}  # rules the identification applies itself
RIDGE_CANDIDATES = (0.0, 0.1, 1.0, 10.0)  # lambdas ridge "auto" validates (relative to unit-variance data)
OFFSET_DECAYS = (0.25, 0.5, 1.0, 2.0, 4.0, np.inf)  # time constants [s] "warm_decay" tries
OFFSET_GROUPINGS = ("warm_global", "warm", "warm_channel")  # what "warm_auto" chooses from (held-out on training)
OFFSET_POOLING = (0.25, 1.0, 4.0)  # pooling weights "warm_pooled" chooses from (held-out on training)
if MODELS != ("auto",) + validation.MODELS:
    raise ImportError(f"core.options.MODELS {MODELS} and core.validation.MODELS {validation.MODELS} differ")


class ExperimentCancelled(Exception):
    """Raised by :func:`run` when ``should_cancel()`` returned True; nothing is returned."""


class _SettingsRules:
    """What :class:`Settings` adds to its fields (made from :data:`core.options.OPTIONS`)."""

    def __post_init__(self) -> None:
        for option in options.OPTIONS:
            try:
                value = option.check(getattr(self, option.name))
            except ValueError as error:
                raise ValueError(f"settings: {error}") from None
            object.__setattr__(self, option.name, value)
        if self.ridge == "auto" and self.order != "auto":
            raise ValueError(f"settings: ridge 'auto' is chosen with the order; it needs order 'auto', "
                             f"got {self.order!r}")

    def candidate_orders(self, evaluation: str) -> tuple[int, ...]:
        """Orders the automatic rule tries, up to ``max_order``.

        Generation also tries the static model (:data:`core.validation.STATIC_ORDER`, no states),
        so that dynamics are kept only where they generate held-out clips better; reconstruction
        is the paper's protocol and always fits an LDS with states.
        """
        bound = self.max_order or max(validation.ORDER_CANDIDATES)
        floor = validation.STATIC_ORDER if evaluation == "generation" else 1
        orders = tuple(n for n in validation.ORDER_CANDIDATES if floor <= n <= bound) or (1,)
        if self.null_candidate and evaluation == "generation" and self.prior_for(evaluation) != "none":
            return (validation.NULL_ORDER,) + orders
        return orders

    def prior_for(self, evaluation: str) -> str:
        """The prior reference ("none" or a group input kind) of one evaluation."""
        if self.prior != "auto":
            return self.prior
        return GENERATION_PRIOR if evaluation == "generation" else "none"

    def alignment_for(self, evaluation: str) -> str:
        """How the references are DTW-aligned in one evaluation (one of :data:`core.choices.ALIGNMENTS`)."""
        if self.alignment != "auto":
            return self.alignment
        return GENERATION_ALIGNMENT if evaluation == "generation" else "closed"

    def model_for(self, evaluation: str, n_clips: int) -> str:
        """The model kind ("per-clip" or "group") one evaluation of a group of ``n_clips`` uses."""
        if self.model != "auto":
            return self.model
        if evaluation == "generation" and n_clips - 1 >= GROUP_MODEL_MIN_TRAINING:
            return "group"
        return "per-clip"

    def as_dict(self) -> dict:
        """Plain-data form for reports (JSON-safe): every option of :data:`core.options.OPTIONS`."""
        return {option.name: option.to_json(getattr(self, option.name)) for option in options.OPTIONS}

    def ridges(self) -> tuple[float, ...]:
        """The ridge penalties the order validation tries (one unless ``ridge`` is "auto")."""
        if self.ridge == "auto":
            return RIDGE_CANDIDATES
        return (0.0 if self.ridge == "none" else float(self.ridge),)


Settings = make_dataclass(
    "Settings", [(option.name, object, field(default=option.default)) for option in options.OPTIONS],
    bases=(_SettingsRules,), frozen=True)
Settings.__module__ = __name__  # so a pickled Settings (Dask sends them to workers) is found here
Settings.__doc__ = (
    """Options of one experiment, one field per :data:`core.options.OPTIONS` entry; ``None`` means "not set".

    Invalid values raise ValueError naming the option and its valid choices. Inputs ``"phase"`` and
    ``"principal"`` are :meth:`core.signals.GroupAlignment.aligned_input_onto`; ``order="auto"`` is
    :func:`core.validation.choose_order`; ``band="auto"`` is :func:`core.limits.auto_band`; the performer
    offsets are :meth:`Experiment._offset_shrink`.

""" + textwrap.indent(options.settings_doc(), "    "))


@dataclass(frozen=True, eq=False)
class InputResult:
    """One clip reconstructed or generated with one input kind.

    Attributes
    ----------
    evaluation : str
        ``"reconstruction"`` (the clip's own model: in-sample) or ``"generation"`` (held out).
    reconstruction : Motion
        Simulated output, same channels, frames and units as the clip (radians).
    input : (n_frames, n_inputs) float array
        The input signal fed to the model (all blocks' inputs side by side); rotations of
        multi-channel inputs in degrees (Euler angles or rotation vectors, as identified).
    input_names : tuple of str, (n_inputs,)
        The channel each input column copies (e.g. ``"hip.rotation_euler[2]"``), or the kind
        for one-channel inputs.
    per_frame_rotation_rmse_deg : (n_frames,) float array [deg]
    rotation_rmse_deg : float [deg]
        Mean over the scored frames of the per-frame rotation RMSE: all frames in
        reconstruction, the frames after ``warm_frames`` in generation.
    per_frame_geodesic_rmse_deg : (n_frames,) float array [deg]
        Per frame the RMS over bones of the geodesic angle between original and simulated
        rotations (:func:`core.metrics.geodesic_rmse_per_frame`): branch-independent.
    geodesic_rmse_deg : float [deg]
        Mean over the scored frames of the per-frame geodesic RMSE.
    per_frame_root_position_error : (n_frames,) float array [scene units]
    root_position_error : float [scene units]
        Mean over the scored frames.
    block_orders : dict of str to int
        Model order chosen for each block.
    stable : bool
        Every block's A has all eigenvalues inside the unit circle.
    seconds : float [s]
        Wall time of input extraction, order selection, identification and simulation.
    model : LDS
        The blocks recombined into one block-diagonal system of the whole pose vector.
    order_validation : dict of str to dict
        Per block, :meth:`core.validation.OrderChoice.as_dict` when the order was validated.
    warm_frames : int
        Frames the generation's x0 came from (0 in reconstruction).
    trained_on : tuple of str
        The clips whose data identified the model.
    chart_reference : (n_bones, 4) float array or None
        The rotation-vector chart's reference orientation of this cell's fold (None for euler).
    offset_shrink : (n_channels,) float array or None
        Generation with a performer offset: the factor of the warm offset added to the prior
        (:meth:`Experiment._offset_shrink`); None otherwise.
    """

    clip: str
    kind: str
    reconstruction: Motion
    input: np.ndarray
    input_names: tuple
    per_frame_rotation_rmse_deg: np.ndarray
    rotation_rmse_deg: float
    per_frame_geodesic_rmse_deg: np.ndarray
    geodesic_rmse_deg: float
    per_frame_root_position_error: np.ndarray
    root_position_error: float
    block_orders: dict
    stable: bool
    seconds: float
    model: LDS
    evaluation: str = "reconstruction"
    order_validation: dict = field(default_factory=dict)
    warm_frames: int = 0
    trained_on: tuple = ()
    chart_reference: np.ndarray | None = None
    offset_shrink: np.ndarray | None = None

    @property
    def order(self) -> int:
        """Total number of states of the recombined model."""
        return int(sum(self.block_orders.values()))

    @property
    def modelled(self) -> bool:
        """False when the order validation chose no model for every block (:data:`core.validation.NULL_ORDER`):
        the result is then the prior and the performer offset alone, which an order of 0 would misstate."""
        chosen = [choice.get("order") for choice in self.order_validation.values()]
        return not (chosen and len(chosen) == len(self.block_orders)
                    and all(order == validation.NULL_ORDER for order in chosen))


@dataclass(frozen=True, eq=False)
class BaselineResult:
    """A no-model prediction of a held-out clip (:mod:`core.baselines`), scored like generation."""

    clip: str
    name: str
    prediction: Motion
    per_frame_rotation_rmse_deg: np.ndarray
    rotation_rmse_deg: float
    per_frame_geodesic_rmse_deg: np.ndarray
    geodesic_rmse_deg: float


@dataclass(eq=False)
class ExperimentResult:
    """Every clip x input kind x evaluation of one group, in group order then input order.

    ``results`` holds the reconstructions, ``generated`` the generations, each keyed by
    (clip, kind); ``baselines`` maps a clip to its {baseline name: BaselineResult}.
    """

    settings: Settings
    clips: tuple[str, ...]
    medoid: str | None
    blocks: dict
    results: dict = field(default_factory=dict)
    generated: dict = field(default_factory=dict)
    baselines: dict = field(default_factory=dict)

    def get(self, clip: str, kind: str, evaluation: str = "reconstruction") -> InputResult:
        return self._table(evaluation)[(clip, kind)]

    def _table(self, evaluation: str) -> dict:
        if evaluation not in self.settings.evaluate:
            raise ValueError(f"evaluation {evaluation!r} was not run; this experiment ran {self.settings.evaluate}")
        return self.results if evaluation == "reconstruction" else self.generated

    def mean_rotation_rmse(self, evaluation: str = "reconstruction") -> dict:
        """{kind: mean over clips of the rotation RMSE [deg]} of one evaluation."""
        table = self._table(evaluation)
        return {kind: float(np.mean([table[(c, kind)].rotation_rmse_deg for c in self.clips]))
                for kind in self.settings.inputs}

    def mean_baselines(self) -> dict:
        """{baseline: mean over clips of its rotation RMSE [deg]} (generation only)."""
        return {name: float(np.mean([self.baselines[c][name].rotation_rmse_deg for c in self.clips]))
                for name in baselines.BASELINES} if self.baselines else {}

    def mean_rmse_table(self, evaluation: str = "reconstruction") -> list[tuple[str, dict]]:
        """[(clip, {kind: mean rotation RMSE [deg]})] in group order."""
        table = self._table(evaluation)
        return [(clip, {kind: table[(clip, kind)].rotation_rmse_deg for kind in self.settings.inputs})
                for clip in self.clips]

    def format_table(self, evaluation: str | None = None) -> str:
        """The mean-RMSE table of one evaluation (default: the first run) as fixed-width text.

        Generation tables carry the no-model baselines as extra columns, marked ``[baseline]``.
        """
        evaluation = evaluation or self.settings.evaluate[0]
        kinds = self.settings.inputs
        extra = list(baselines.BASELINES) if evaluation == "generation" else []
        width = max(12, *(len(c) for c in self.clips))
        lines = [f"{evaluation} ({'held-out performer' if extra else 'in-sample'}): mean rotation RMSE [deg]",
                 "clip".ljust(width) + "".join(f"{k:>15}" for k in kinds) + "".join(f"{b:>17}" for b in extra)]
        rows = self.mean_rmse_table(evaluation)
        for clip, row in rows:
            base = self.baselines.get(clip, {})
            lines.append(clip.ljust(width) + "".join(f"{row[k]:>14.3f}°" for k in kinds)
                         + "".join(f"{base[b].rotation_rmse_deg:>16.3f}°" for b in extra))
        means, base_means = self.mean_rotation_rmse(evaluation), self.mean_baselines()
        lines.append("mean".ljust(width) + "".join(f"{means[k]:>14.3f}°" for k in kinds)
                     + "".join(f"{base_means[b]:>16.3f}°" for b in extra))
        if extra:
            lines.append(f"(baselines use no model: {', '.join(extra)}; errors exclude the "
                         f"{self.settings.warm_frames} warm-start frames)")
        return "\n".join(lines)


class Experiment:
    """The pipeline for one group, runnable step by step.

    Parameters
    ----------
    group : sequence of Motion
        Clips of one action with identical channels (their frame counts may differ).
    settings : Settings

    Notes
    -----
    Inputs per evaluation. Reconstruction: the paper's inputs (references from the whole
    group, or from the other clips with ``references_exclude_clip``). Generation of clip t:
    the held-out clip's input comes from the references of the other clips warped onto it;
    the training clips' inputs come from the other clips' own group, each from the references
    of the rest of that group (so training inputs, like the held-out one, never contain the
    clip they drive), with the paper's inclusion when only two training clips remain.
    """

    def __init__(self, group: Sequence[Motion], settings: Settings | None = None) -> None:
        self.settings = settings or Settings()
        group = tuple(group)
        self._check_group_size(group)
        if self.settings.reference_pose == "trim":
            group = reference_pose.trimmed(check_group(group))
        self.group = tuple(clip.unwrapped() if self.settings.unwrap else clip for clip in check_group(group))
        sysid.check_frames([c.n_frames for c in self.group], self.group[0].n_channels, 0, self.settings.order,
                           self.settings.horizon, names=[c.name for c in self.group])  # each block checks its own
        self._check_warm_frames()
        self.block_columns = self._block_columns()
        self._chart = self._rotation_chart(self.group)
        self._units = [_identification_units(clip, self._chart) for clip in self.group]
        self._folds: dict = {}
        self._shrinks: dict = {}
        self._decays: dict = {}
        self._offset_sums: dict = {}
        self._alignment = None
        self._training_alignments: dict = {}
        self._orders: dict = {}
        self._fold_fits: dict = {}  # _orders' key -> {(training clips, ridge): {order: LDS}} (_kept_fold_model)
        self._group_models: dict = {}
        self._own_inputs: dict = {}  # inputs made from their clip alone, the same in every fold (_input)
        self._nested_fits: dict = {}  # (kind, block, excluded clips, ridge) -> {order: LDS} (_nested_folds)
        self._nested_scored: dict = {}  # (kind, block, excluded clips) -> {clip: (y, u)} (_nested_folds)
        self.result = ExperimentResult(self.settings, tuple(c.name for c in self.group), None,
                                       {name: [str(self.group[0].channels[i]) for i in cols]
                                        for name, cols in self.block_columns.items()})

    def _check_group_size(self, group) -> None:
        s = self.settings
        if "generation" in s.evaluate and len(group) < MIN_GENERATION_CLIPS:
            raise ValueError(f"group has {len(group)} clip(s); generation (leave one performer out) needs at "
                             f"least {MIN_GENERATION_CLIPS}")
        minimum = 3 if s.references_exclude_clip else 2
        priors = {s.prior_for(evaluation) for evaluation in s.evaluate}
        if (priors != {"none"} or any(kind in ALIGNED_INPUTS for kind in s.inputs)) and len(group) < minimum:
            raise ValueError(f"group has {len(group)} clip(s); median/average/dba inputs need at least {minimum}"
                             f"{' with references excluding the clip' if s.references_exclude_clip else ''} "
                             "(pose_distance, sine and zero work on one clip)")

    def _check_warm_frames(self) -> None:
        if "generation" not in self.settings.evaluate:
            return
        for clip in self.group:
            if self.settings.warm_frames >= clip.n_frames:
                raise ValueError(f"clip '{clip.name}' has {clip.n_frames} frames; warm frames "
                                 f"({self.settings.warm_frames}) must be fewer")

    @property
    def n_steps(self) -> int:
        return len(self.group) * len(self.settings.inputs) * len(self.settings.evaluate)

    def steps(self) -> Iterator[tuple[int, str]]:
        """Run the experiment one (evaluation, clip, input) at a time; yields (steps done, description)."""
        done = 0
        if self._needs_alignment():
            yield done, "aligning the group with DTW"
            if any(kind in GROUP_INPUTS for kind in self.settings.inputs):
                self.result.medoid = self.group[self._get_alignment().medoid].name
        for evaluation in self.settings.evaluate:
            table = self.result.results if evaluation == "reconstruction" else self.result.generated
            for target, clip in enumerate(self.group):
                if evaluation == "generation":
                    with blas_threads.limited():
                        self.result.baselines[clip.name] = self._baselines(target)
                for kind in self.settings.inputs:
                    with blas_threads.limited():  # per step: never across a yield, where the caller runs
                        table[(clip.name, kind)] = self._evaluate(evaluation, target, kind)
                    done += 1
                    yield done, f"{evaluation}: {clip.name}: {kind}"
                self._release(evaluation, target)

    def _release(self, evaluation: str, target: int) -> None:
        """Free what only clip ``target``'s cells of ``evaluation`` read: its fold (the training
        clips' alignment and units) in generation, the references warped onto it in reconstruction.
        Every cell keeps its own input; a long group then holds one fold at a time, not all."""
        if evaluation == "generation":
            # nested folds {h, j} keep only their fits and scored clips (made at the first of h, j) for the other
            done = [key for key in self._training_alignments if key == target or
                    (isinstance(key, frozenset) and target in key)]
            for key in done:
                self._training_alignments.pop(key, None)
                self._folds.pop(key, None)
            self._nested_fits = {key: fits for key, fits in self._nested_fits.items() if max(key[2]) != target}
            self._fold_fits = {key: fits for key, fits in self._fold_fits.items() if key[1] != target}
            self._nested_scored = {key: data for key, data in self._nested_scored.items() if max(key[2]) != target}
        elif self._alignment is not None:
            self._alignment.forget(target)

    def _needs_alignment(self) -> bool:
        s = self.settings
        return (any(kind in ALIGNED_INPUTS for kind in s.inputs) or "generation" in s.evaluate
                or s.prior_for("reconstruction") != "none")

    def _get_alignment(self) -> signals.GroupAlignment:
        if self._alignment is None:
            self._alignment = signals.GroupAlignment(self.group, band=self._band(), orientation=self._orientation)
        return self._alignment

    def _band(self) -> int | None:
        """The DTW band of every alignment: ``settings.band`` with "auto" resolved for the longest clip."""
        return limits.resolve_band(self.settings.band, max(clip.n_frames for clip in self.group))

    def _training_clips(self, target) -> list[int]:
        """The clips of generation fold ``target``: every clip but ``target`` (an int), or but every clip of
        ``target`` (a frozenset: a nested fold of the order validation, :meth:`_nested_folds`)."""
        excluded = target if isinstance(target, frozenset) else (target,)
        return [k for k in range(len(self.group)) if k not in excluded]

    def _training_alignment(self, target) -> signals.GroupAlignment:
        """The DTW work of the group without clip ``target`` (generation's training clips)."""
        if target not in self._training_alignments:
            others = [self.group[k] for k in self._training_clips(target)]
            # its own orientation and feature map: nothing of the held-out clip but its timing
            self._training_alignments[target] = signals.GroupAlignment(others, band=self._band())
        return self._training_alignments[target]

    def _rotation_chart(self, clips) -> rotations.RotationVectorChart | None:
        """The rotation-vector chart of ``clips``' mean orientation (None in the Euler representation).

        One chart per evaluation fold, so y, the inputs and the prior share one reference; in
        generation it is the training clips' (:meth:`_fold`), so the held-out clip never moves it.
        """
        if self.settings.representation == "euler":
            return None
        layout = rotations.EulerLayout.of(self.group[0])
        layout.require_full(self.group[0])
        return rotations.RotationVectorChart(layout, signals.group_orientation(clips, layout))

    def _fold(self, scope: str, target: int):
        """(chart, identification units of every clip) of an input scope: generation's held-out and
        training scopes use the chart of the clips without ``target``; reconstruction the group's."""
        if scope == "paper" or self._chart is None:
            return self._chart, self._units
        if target not in self._folds:
            chart = rotations.RotationVectorChart(self._chart.layout, self._training_alignment(target).orientation)
            self._folds[target] = chart, [_identification_units(clip, chart) for clip in self.group]
        return self._folds[target]

    @property
    def _orientation(self) -> np.ndarray | None:
        return None if self._chart is None else self._chart.reference

    def _block_columns(self) -> dict[str, np.ndarray]:
        clip = self.group[0]
        if self.settings.blocks == "none":
            return {"Body": np.arange(clip.n_channels)}
        if self.settings.blocks == "auto":
            skeleton = clip.skeleton
            if skeleton is not None:
                partition = body_parts.assign_blocks_for(skeleton)
            else:
                names = tuple(dict.fromkeys(c.bone for c in clip.channels))
                partition = body_parts.assign_blocks(names, np.array([-1] + [0] * (len(names) - 1)))
        else:
            partition = self.settings.blocks
        columns = body_parts.block_channels(clip, partition)
        covered = np.concatenate(list(columns.values())) if columns else np.array([], dtype=np.intp)
        if np.unique(covered).size != clip.n_channels or covered.size != clip.n_channels:
            missing = sorted(set(range(clip.n_channels)) - set(covered.tolist()))
            what = f"channel {clip.channels[missing[0]]} is in no block" if missing else "a channel is in two blocks"
            raise ValueError(f"clip '{clip.name}': {what}; every channel must be in exactly one block")
        return columns

    # -- inputs -------------------------------------------------------------------------------

    def _input(self, kind: str, scope: str, target: int, clip: int, columns: np.ndarray) -> np.ndarray:
        """(n_frames, n_inputs) input of ``clip`` for the block ``columns``.

        ``scope``: "paper" (reconstruction inputs), "held-out" (generation: the other clips'
        references on the held-out ``clip``) or "training" (generation of ``target``: inputs
        of the training clip ``clip`` from the group without ``target``).
        """
        options = dict(normalize=self.settings.normalize, exclude_root=self.settings.exclude_root)
        if kind == "block_pose_distance":
            return self._own_input((kind, clip, columns.tobytes()), lambda: signals.block_pose_distance(
                self.group[clip], columns, normalize=self.settings.normalize))
        ends = self._alignment_of(scope)
        if kind in ALIGNED_INPUTS and kind not in GROUP_INPUTS:
            if scope == "held-out":
                return self._training_alignment(target).aligned_input_onto(kind, self.group[clip],
                                                                           normalize=options["normalize"],
                                                                           alignment=ends)
            alignment, index, exclude = self._references(scope, target, clip)
            return alignment.aligned_input(kind, index, exclude_target=exclude, normalize=options["normalize"],
                                           alignment=ends)
        if kind not in GROUP_INPUTS:  # the clip's own signal (pose distance, sine, zero): any fold, any block
            return self._own_input((kind, clip), lambda: signals.make_input(kind, self.group, clip, **options))
        options.update(representation=self.settings.representation, alignment=ends)
        if scope == "held-out":
            return self._training_alignment(target).input_onto(kind, self.group[clip], channels=columns, **options)
        alignment, index, exclude = self._references(scope, target, clip)
        return alignment.input_for(kind, index, channels=columns, exclude_target=exclude, **options)

    def _own_input(self, key, make) -> np.ndarray:
        """An input that depends on its clip alone, made once (every fold and block asks again); read-only."""
        if key not in self._own_inputs:
            made = make()
            made.setflags(write=False)  # shared between callers: none may change it in place
            self._own_inputs[key] = made
        return self._own_inputs[key]

    def _prior(self, scope: str, target: int, clip: int) -> np.ndarray:
        """(n_frames, n_channels) what the models describe ``clip`` relative to: the prior reference
        warped onto it (zeros without one) plus, in generation, the performer offset; scopes as in
        :meth:`_input`, identification units."""
        reference = self._reference_prior(scope, target, clip)
        if self.settings.performer_offset == "none" or scope == "paper":
            return reference
        warm = self._deviation(scope, target, clip, reference)[:self.settings.warm_frames].mean(axis=0)
        return reference + self._offset_shrink(target) * warm * self._offset_decay(target, clip)[:, None]

    def _deviation(self, scope: str, target: int, clip: int, reference: np.ndarray) -> np.ndarray:
        """(n_frames, n_channels) ``clip`` minus ``reference`` in the scope's identification units."""
        return self._fold(scope, target)[1][clip] - reference

    def _offset_shrink(self, target: int) -> np.ndarray:
        """(n_channels,) the factor in [0, 1] of generation fold ``target``'s warm offsets.

        Per group of channels (:meth:`_offset_groups`: by default a block's rotations, and its
        locations), the least-squares fit on the training clips of how much of a clip's warm
        offset persists over its scored frames (a few warm frames also catch a phase of the motion,
        which does not persist). ``"warm_decay"`` also chooses the time constant by the fit;
        ``"warm_auto"`` chooses the grouping, and ``"warm_pooled"`` its pooling weight, by leaving
        each training clip out of the fit in turn. Every choice is scored on the rotation channels.
        """
        if target not in self._shrinks:
            kind = self.settings.performer_offset
            candidates = [(rule, decay) for rule in self._offset_rules(kind) for decay in self._decay_candidates()]
            held_out = kind in ("warm_auto", "warm_pooled")
            scores = [self._offset_score(target, rule, decay, held_out) for rule, decay in candidates]
            rule, decay = candidates[int(np.argmax(scores))]
            numerator, denominator = self._offset_statistics(target, decay)
            self._shrinks[target] = self._channel_factors(rule, numerator.sum(axis=0), denominator.sum(axis=0))
            self._decays[target] = decay
        return self._shrinks[target]

    def _offset_rules(self, kind: str) -> tuple:
        """The factor rules a performer-offset kind chooses from: groupings, or (pooled) pooling weights."""
        if kind == "warm_auto":
            return OFFSET_GROUPINGS
        if kind == "warm_pooled":
            return OFFSET_POOLING
        return ("warm_global" if kind == "warm_decay" else kind,)  # warm_decay: one factor per rotations/locations

    def _channel_factors(self, rule, numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
        """(n_channels,) factors in [0, 1] of one rule from the per-channel normal equations (n_channels,) each.

        A grouping (str) fits one factor per group. A pooling weight w (float) fits each channel on its
        own, pulled towards its block's factor as if the block added w times its channels' mean
        evidence: ``a_c = (num_c + k a_block) / (den_c + k)``, ``k = w mean_block(den)``.
        """
        if isinstance(rule, str):
            groups = self._offset_groups(rule)
            return _offset_factors(groups, numerator, denominator) @ groups
        blocks = self._offset_groups("warm")
        pooled = _offset_factors(blocks, numerator, denominator) @ blocks
        weight = rule * ((blocks @ denominator) / blocks.sum(axis=1)) @ blocks
        return np.clip((numerator + weight * pooled) / np.where(denominator + weight > 0, denominator + weight, 1.0),
                       0.0, 1.0)

    def _offset_statistics(self, target: int, decay: float) -> tuple[np.ndarray, np.ndarray]:
        """Per training clip of fold ``target`` and channel, (sum_t w p offset, sum_t w^2 offset^2): the normal
        equations of the persisting deviation p against the decaying warm offset; (n_training, n_channels) each.

        Each training clip is measured against a prior it is not part of (:meth:`_offset_reference`), as the
        held-out clip the factors are for is.
        """
        key = (target, decay)
        if key not in self._offset_sums:
            start, numerators, denominators = self.settings.warm_frames, [], []
            for k in self._training_clips(target):
                deviation = self._deviation("training", target, k, self._offset_reference(target, k))
                offset, persisting = deviation[:start].mean(axis=0), deviation[start:]
                weight = self._decay_weights(decay, k)[start:]
                numerators.append((weight @ persisting) * offset)
                denominators.append((weight @ weight) * offset ** 2)
            self._offset_sums[key] = np.array(numerators), np.array(denominators)
        return self._offset_sums[key]

    def _offset_reference(self, target: int, clip: int) -> np.ndarray:
        """(n_frames, n_channels) the prior of training clip ``clip`` of fold ``target`` from the other training
        clips only: the training prior, except that a fold of two training clips (whose training prior includes the
        clip, the paper's inclusion) takes the other clip itself, the one-clip reference of every prior kind."""
        alignment = self._training_alignment(target)
        if self.settings.prior_for("generation") == "none" or len(alignment.group) >= 3:
            return self._reference_prior("training", target, clip)
        index = self._training_clips(target).index(clip)
        return alignment.warped_member(1 - index, index, representation=self.settings.representation,
                                       alignment=self._alignment_of("training"))

    def _offset_score(self, target: int, rule, decay: float, held_out: bool) -> float:
        """How much the offset lowers the training clips' squared rotation deviation (in-sample, or each clip
        left out of the factors' fit when ``held_out``); larger is better."""
        numerator, denominator = self._offset_statistics(target, decay)
        total_numerator, total_denominator = numerator.sum(axis=0), denominator.sum(axis=0)
        rotations_mask = self.group[0].rotation_mask
        if not held_out:
            factors = self._channel_factors(rule, total_numerator, total_denominator)
            return _offset_gain(factors, total_numerator, total_denominator, rotations_mask)
        return sum(_offset_gain(self._channel_factors(rule, total_numerator - n, total_denominator - d), n, d,
                                rotations_mask) for n, d in zip(numerator, denominator))

    def _offset_groups(self, kind: str) -> np.ndarray:
        """(n_groups, n_channels) bool: the channels that share one performer-offset factor."""
        rotations_mask = self.group[0].rotation_mask
        if kind == "warm_channel":
            return np.eye(rotations_mask.size, dtype=bool)
        if kind == "warm":
            rows = []
            for columns in self.block_columns.values():
                block = np.zeros(rotations_mask.size, dtype=bool)
                block[columns] = True
                rows += [block & rotations_mask, block & ~rotations_mask]
            return np.array([row for row in rows if row.any()])
        return np.array([rotations_mask, ~rotations_mask])

    def _decay_candidates(self) -> tuple:
        return OFFSET_DECAYS if self.settings.performer_offset == "warm_decay" else (np.inf,)

    def _decay_weights(self, decay: float, clip: int) -> np.ndarray:
        """(n_frames,) how much of the warm offset is left at each frame of ``clip``: exp(-(t - W) / T) after W."""
        frames = np.arange(self.group[clip].n_frames) - self.settings.warm_frames
        if not np.isfinite(decay):
            return np.ones(frames.size)
        return np.exp(-np.maximum(frames, 0) / (decay * self.group[clip].fps))

    def _offset_decay(self, target: int, clip: int) -> np.ndarray:
        """(n_frames,) the decay weights of fold ``target`` (chosen with its factors) on ``clip``."""
        self._offset_shrink(target)
        return self._decay_weights(self._decays[target], clip)

    def _reference_prior(self, scope: str, target: int, clip: int) -> np.ndarray:
        """(n_frames, n_channels) the prior reference warped onto ``clip`` (zeros without one)."""
        prior = self.settings.prior_for("reconstruction" if scope == "paper" else "generation")
        if prior == "none":
            return np.zeros_like(self._units[clip])
        options = dict(representation=self.settings.representation, alignment=self._alignment_of(scope))
        if scope == "held-out":
            return self._training_alignment(target).warped_onto(prior, self.group[clip], **options)
        alignment, index, exclude = self._references(scope, target, clip)
        return alignment.warped(prior, index, exclude_target=exclude, **options)

    def _alignment_of(self, scope: str) -> str:
        """The reference alignment of an input scope: the paper's ("paper") is reconstruction's, the others
        generation's."""
        return self.settings.alignment_for("reconstruction" if scope == "paper" else "generation")

    def _references(self, scope: str, target: int, clip: int):
        """(alignment, clip's index in it, exclude the clip from its references) of the "paper" and
        "training" scopes (the held-out clip is outside its alignment: :meth:`_input`).

        Training clips are aligned within the group without ``target``, each from the references of
        the rest of that group (the paper's inclusion when only two remain).
        """
        if scope == "training":
            alignment = self._training_alignment(target)
            return alignment, self._training_clips(target).index(clip), len(alignment.group) >= 3
        return self._get_alignment(), clip, self.settings.references_exclude_clip

    def _input_channel_names(self, clip: Motion, columns: np.ndarray, n_inputs: int) -> list[str]:
        """Names of a block's multi-channel input columns: its channels, less the root when excluded."""
        if self.settings.exclude_root:
            columns = columns[~clip.root_mask[columns]]
        if len(columns) != n_inputs:  # an internal contract with signals: fail loudly, never mislabel
            raise ValueError(f"clip '{clip.name}': input has {n_inputs} columns for {len(columns)} channels")
        return [str(clip.channels[c]) for c in columns]

    # -- models -------------------------------------------------------------------------------

    def _evaluate(self, evaluation: str, target: int, kind: str) -> InputResult:
        """One clip x kind of one evaluation: every block's model simulated and recombined."""
        started = time.perf_counter()
        clip = self.group[target]
        generation = evaluation == "generation"
        chart, units = self._fold("held-out" if generation else "paper", target)
        prior = self._prior("held-out" if generation else "paper", target, target)
        y = units[target] - prior  # what the models describe: the deviation from the prior
        estimate = np.empty_like(y)
        systems, block_orders, validations, inputs, input_names = [], {}, {}, [], []
        output_indices, input_indices, n_inputs, trained_on = [], [], 0, ()
        for name, columns in self.block_columns.items():
            u = self._input(kind, "held-out" if generation else "paper", target, target, columns)
            model, x0, choice, trained_on = self._block_model(evaluation, target, kind, name, columns)
            u_model = u if u.shape[1] else None
            if generation:
                estimate[:, columns] = validation.warm_start(model, y[:, columns], u_model, self.settings.warm_frames)
            else:
                estimate[:, columns] = model.simulate(u_model, x0, n_frames=clip.n_frames)
            block_inputs, n_inputs = self._collect_input(clip, kind, name, columns, u, inputs, input_names, n_inputs)
            systems.append(model)
            block_orders[name] = model.n_states
            if choice is not None:
                validations[name] = choice.as_dict()
            output_indices.append(columns)
            input_indices.append(block_inputs)
        full_input = np.concatenate(inputs, axis=1) if inputs else np.zeros((clip.n_frames, 0))
        combined = combine_blocks(systems, output_indices, input_indices, clip.n_channels, n_inputs)
        # per block: the eigenvalues of a block-diagonal A are the blocks', but recomputing them on
        # the whole matrix can move ill-conditioned ones by more than the stability margin
        stable = all(system.is_stable for system in systems)
        start = self.settings.warm_frames if generation else 0
        reconstruction = clip.with_values(_from_identification_units(clip, estimate + prior, chart))
        per_frame_rmse = metrics.rotation_rmse_per_frame(clip, reconstruction)
        per_frame_geodesic = metrics.geodesic_rmse_per_frame(clip, reconstruction)
        per_frame_root = metrics.root_position_error(clip, reconstruction)
        return InputResult(
            clip=clip.name, kind=kind, reconstruction=reconstruction, input=full_input,
            input_names=tuple(input_names), per_frame_rotation_rmse_deg=per_frame_rmse,
            rotation_rmse_deg=float(per_frame_rmse[start:].mean()), per_frame_geodesic_rmse_deg=per_frame_geodesic,
            geodesic_rmse_deg=float(per_frame_geodesic[start:].mean()), per_frame_root_position_error=per_frame_root,
            root_position_error=float(per_frame_root[start:].mean()), block_orders=block_orders, stable=stable,
            seconds=time.perf_counter() - started, model=combined, evaluation=evaluation,
            order_validation=validations, warm_frames=start, trained_on=trained_on,
            chart_reference=None if chart is None else chart.reference,
            offset_shrink=self._offset_shrink(target) if generation and self.settings.performer_offset != "none"
            else None)

    def _collect_input(self, clip, kind, block, columns, u, inputs, input_names, n_inputs):
        """Append a block's input to the recombined input; (the block's input columns, new total)."""
        if kind in BLOCK_INPUTS:
            inputs.append(u)
            input_names.extend(self._input_channel_names(clip, columns, u.shape[1]) if kind in GROUP_INPUTS
                               else [f"{kind} {block}"])
            return n_inputs + np.arange(u.shape[1]), n_inputs + u.shape[1]
        if u.shape[1]:  # other inputs are the same for every block: all blocks read the same columns
            if not inputs:
                inputs.append(u)
                input_names.extend([kind] if u.shape[1] == 1 else [f"{kind}[{k}]" for k in range(u.shape[1])])
            return np.arange(u.shape[1]), u.shape[1]
        return np.arange(0), n_inputs

    def _block_model(self, evaluation: str, target: int, kind: str, block: str, columns: np.ndarray):
        """(model, x0 or None, OrderChoice or None, names of the training clips) for one block."""
        generation = evaluation == "generation"
        pool = [k for k in range(len(self.group)) if k != target] if generation else list(range(len(self.group)))
        scope = "training" if generation else "paper"
        choice = self._order_choice(evaluation, target if generation else None, kind, block, columns, pool, scope)
        order = choice.order if choice is not None else self.settings.order
        ridge = choice.ridge if choice is not None else self.settings.ridges()[0]
        if self.settings.model_for(evaluation, len(self.group)) == "group":
            key = (evaluation, target if generation else None, kind, block)
            if key not in self._group_models:
                self._group_models[key] = self._identify(pool, kind, block, columns, scope, target, order, ridge)
            model = self._group_models[key]
            x0 = None if generation else np.asarray(model.diagnostics["x0_per_clip"][pool.index(target)])
            return model, x0, choice, tuple(self.group[k].name for k in pool)
        source = self._nearest(target, pool) if generation else target
        model = self._kept_fold_model((evaluation, target if generation else None, kind, block), pool.index(source),
                                      order, ridge)
        if model is None:
            model = self._identify([source], kind, block, columns, scope, target, order, ridge)
        return model, None, choice, (self.group[source].name,)

    def _kept_fold_model(self, key, position: int, order, ridge) -> LDS | None:
        """The per-clip model of order ``order`` that the order validation ``key`` already identified on the
        clip at ``position`` of its pool (the same data and options as :meth:`_identify`), or None."""
        model = self._fold_fits.get(key, {}).get(((position,), float(ridge)), {}).get(order)
        return model if model is not None and model.diagnostics.get("as_fixed_order") else None

    def _nearest(self, target: int, pool: list[int]) -> int:
        """The clip of ``pool`` (every clip but ``target``) nearest ``target`` by DTW distance of the
        whole pose, in the training clips' feature map."""
        distances = self._training_alignment(target).distances_to(self.group[target])
        return pool[int(np.argmin(distances))]

    def _training_data(self, clips, kind, columns, scope, target):
        units = self._fold(scope, target)[1]
        ys = [(units[k] - self._prior(scope, target, k))[:, columns] for k in clips]
        us = [self._input(kind, scope, target, k, columns) for k in clips]
        return ys, [u if u.shape[1] else None for u in us]

    def _identify(self, clips, kind, block, columns, scope, target, order, ridge=0.0) -> LDS:
        s = self.settings
        ys, us = self._training_data(clips, kind, columns, scope, target)
        if order == validation.NULL_ORDER:  # the input's mean as every fitted model's, so blocks can share it
            return validation.null_model(ys[0].shape[1], 0 if us[0] is None else us[0].shape[1],
                                         None if us[0] is None else np.vstack(us).mean(axis=0))
        many = len(clips) > 1
        u_arg = (None if all(u is None for u in us) else us) if many else us[0]
        try:
            return sysid.identify(ys if many else ys[0], u_arg, order=_SYSID_ORDER.get(order, order),
                                  method=s.method, feedthrough=s.feedthrough, stable=s.stable, estimate_x0=True,
                                  horizon=s.horizon, max_order=s.max_order, scaling=s.scaling, ridge=ridge)
        except ValueError as error:
            names = ", ".join(f"'{self.group[k].name}'" for k in clips)
            raise ValueError(f"clip {names}, block '{block}': {error}") from None

    def _order_choice(self, evaluation, target, kind, block, columns, pool, scope):
        """The validated order of one block (cached per evaluation, held-out clip and kind), or None."""
        if self.settings.order != "auto":
            return None
        key = (evaluation, target, kind, block)
        if key not in self._orders:
            s = self.settings
            rotations = np.flatnonzero(self.group[0].rotation_mask[columns])
            options = dict(method=s.method, feedthrough=s.feedthrough, stable=s.stable, horizon=s.horizon,
                           scaling=s.scaling)
            model = s.model_for(evaluation, len(self.group))
            try:
                if evaluation == "generation" and model == "group" and len(pool) - 1 >= NESTED_MIN_TRAINING:
                    self._orders[key] = validation.choose_order_on_folds(
                        self._nested_folds(target, kind, block, columns, pool), rule="nested leave-one-clip-out",
                        warm_frames=s.warm_frames, rotation_columns=rotations,
                        candidates=s.candidate_orders(evaluation), identify_options=options, ridges=s.ridges())
                else:
                    ys, us = self._training_data(pool, kind, columns, scope, target)
                    self._orders[key] = validation.choose_order(
                        ys, us, model=model, warm_frames=s.warm_frames, rotation_columns=rotations,
                        candidates=s.candidate_orders(evaluation), identify_options=options, ridges=s.ridges(),
                        fits=self._fold_fits.setdefault(key, {}) if model == "per-clip" else None)
            except ValueError as error:
                names = ", ".join(f"'{self.group[k].name}'" for k in pool)
                raise ValueError(f"clip {names}, block '{block}', input '{kind}': order selection: {error}") from None
        return self._orders[key]

    def _nested_folds(self, target: int, kind: str, block: str, columns: np.ndarray, pool) -> list:
        """The folds that choose held-out clip ``target``'s orders: each training clip j is left out in
        turn and generated exactly as ``target`` is, from the clips without both (their own references,
        prior, chart, performer-offset factors and inputs; j gives only its timing and warm frames).

        The fold without {target, j} is the fold without {j, target}: at the first of the two held-out
        clips its models are identified and both its scored clips made, and the second reuses them
        (:meth:`_release` frees the fold's alignment after the first and the rest after the second), which
        halves the validation's identifications.
        """
        folds = []
        for j in pool:
            excluded = frozenset((target, j))
            fit = functools.partial(self._nested_fit, kind, block, columns, excluded)
            folds.append(validation.Fold(fit, [self._nested_scored_clips(kind, columns, block, excluded)[j]]))
        return folds

    def _nested_scored_clips(self, kind: str, columns: np.ndarray, block: str, excluded: frozenset) -> dict:
        """{clip: (y, u or None)} each clip of ``excluded`` generated from the nested fold without both."""
        key = (kind, block, excluded)
        if key not in self._nested_scored:
            units = self._fold("held-out", excluded)[1]
            scored = {}
            for j in sorted(excluded):
                u = self._input(kind, "held-out", excluded, j, columns)
                scored[j] = ((units[j] - self._prior("held-out", excluded, j))[:, columns], u if u.shape[1] else None)
            self._nested_scored[key] = scored
        return self._nested_scored[key]

    def _nested_fit(self, kind, block, columns, excluded: frozenset, orders, options) -> dict:
        """{order: LDS} of the nested fold without ``excluded``, identified once (:meth:`_nested_folds`)."""
        key = (kind, block, excluded, options.get("ridge", 0.0))
        if key not in self._nested_fits:
            ys, us = self._training_data(self._training_clips(excluded), kind, columns, "training", excluded)
            self._nested_fits[key] = validation.identify_fold(ys, us, orders, options)
        return self._nested_fits[key]

    def _baselines(self, target: int) -> dict:
        clip = self.group[target]
        start = self.settings.warm_frames
        out = {}
        for name in baselines.BASELINES:
            values = baselines.predict_onto(name, self._training_alignment(target), clip)
            prediction = clip.with_values(_from_identification_units(clip, values), name=f"{clip.name} {name}")
            per_frame = metrics.rotation_rmse_per_frame(clip, prediction)
            geodesic = metrics.geodesic_rmse_per_frame(clip, prediction)
            out[name] = BaselineResult(clip.name, name, prediction, per_frame, float(per_frame[start:].mean()),
                                       geodesic, float(geodesic[start:].mean()))
        return out


def _offset_factors(groups: np.ndarray, numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    """(n_groups,) least-squares offset factors in [0, 1] from per-channel normal equations (n_channels,)."""
    numerator, denominator = groups @ numerator, groups @ denominator
    return np.clip(numerator / np.where(denominator > 0, denominator, 1.0), 0.0, 1.0)


def _offset_gain(factors: np.ndarray, numerator: np.ndarray, denominator: np.ndarray, mask: np.ndarray) -> float:
    """Fall of the squared residual over the channels ``mask``: sum of 2 a num - a^2 den, a the channel's factor."""
    return float(np.sum((2 * factors * numerator - factors ** 2 * denominator)[mask]))


def _identification_units(clip: Motion, chart: rotations.RotationVectorChart | None = None) -> np.ndarray:
    """(n_frames, n_channels) values with rotations in degrees, as the paper identifies them.

    Degrees and centimetre-like locations keep both kinds of channel on comparable
    scales, which the weighted SVD of subspace identification is sensitive to. With a
    ``chart`` the rotation columns hold rotation vectors [deg] instead of Euler angles.
    """
    values = clip.values if chart is None else chart.to_rotation_vectors(clip.values)
    values = values.copy()
    mask = clip.rotation_mask
    values[:, mask] = np.rad2deg(values[:, mask])
    return values


def _from_identification_units(clip: Motion, values: np.ndarray,
                               chart: rotations.RotationVectorChart | None = None) -> np.ndarray:
    """Inverse of :func:`_identification_units`: Euler angles [rad], with a chart frame by frame nearest
    ``clip``'s own angles when the frame counts agree, else continuous over frames."""
    values = values.copy()
    mask = clip.rotation_mask
    values[:, mask] = np.deg2rad(values[:, mask])
    if chart is None:
        return values
    branch = clip.values if clip.n_frames == values.shape[0] else None
    return chart.to_euler(values, branch)


def run(group: Sequence[Motion], inputs: Sequence[str] = PAPER_INPUTS, *,
        progress: Callable[[int, int, str], None] | None = None,
        should_cancel: Callable[[], bool] | None = None, **settings) -> ExperimentResult:
    """Reconstruct and/or generate every clip of ``group`` with every input kind.

    Parameters
    ----------
    group : sequence of Motion
        Clips of one action by several performers, identical channels.
    inputs : sequence of str
        Input kinds (default: the paper's four).
    progress : callable(done, total, message), optional
        Called after every step.
    should_cancel : callable() -> bool, optional
        Polled between steps; True raises :class:`ExperimentCancelled`.
    **settings
        Any other field of :class:`Settings` (the options of :data:`core.options.OPTIONS`); an
        unknown name is a TypeError, as for ``Settings`` itself.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ValueError
        Bad group or settings; the message names the clip, block and channel, or the option.
    """
    return run_settings(group, Settings(inputs=inputs, **settings), progress=progress, should_cancel=should_cancel)


def run_settings(group: Sequence[Motion], settings: Settings, *,
                 progress: Callable[[int, int, str], None] | None = None,
                 should_cancel: Callable[[], bool] | None = None) -> ExperimentResult:
    """:func:`run` with a ready :class:`Settings`."""
    experiment = Experiment(group, settings)
    for done, message in experiment.steps():
        if progress is not None:
            progress(done, experiment.n_steps, message)
        if should_cancel is not None and should_cancel():
            raise ExperimentCancelled(f"cancelled after {done} of {experiment.n_steps} steps")
    return experiment.result


def preset_settings(name: str, **chosen) -> Settings:
    """:class:`Settings` of a named preset (:data:`PRESETS`): the preset's values are defaults, and what
    ``chosen`` sets explicitly wins (:func:`core.options.preset_values`)."""
    return Settings(**options.preset_values(name, chosen))
