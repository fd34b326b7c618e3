"""Generation: drive an identified model with a new input and return the generated clip.

The inputs (issue 7, part 4): (a) another clip's input (timing or style transfer); (b) a group
reference warped to any length; (c) a sine or pose-distance cycle of a chosen period, number of
cycles and amplitude; (d) the model's own input scaled in amplitude or resampled in time; (e) a
periodic own input extended by whole cycles. Each builder returns a :class:`DrivingInput`;
:func:`generate` simulates the model from an initial state estimated on the input's warm-start
frames and returns a :class:`core.motion.Motion`.

Arrays are in identification units as in :mod:`core.experiment` (rotations in degrees, locations
in scene units). A model's own units are those of its representation: Euler angles, or per-bone
rotation vectors relative to the chart reference it was identified with; inputs and priors are in
the model's units, the start poses in Euler units (:func:`generate` converts them). A model with a
prior describes the deviation from a group reference warped onto its clip; every mode carries the
prior onto the generated timeline the way it carries the clip (the looping modes, sine,
pose_distance and extend, continue the clip and its prior past its end by :func:`seamless_loop`).
A model of no states in some or every block (the prior plus the performer offset) drives every mode
its input kind allows. A generated clip keeps the source clip's channels, skeleton and
frame rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from . import blas_threads, envelope, feet, guard, locomotion, rotations, signals
from .choices import ALIGNMENTS
from .experiment import MIN_GENERATION_CLIPS, _from_identification_units, _identification_units
from .lds import LDS
from .motion import LOCATION, ROTATION, Channel, Motion, check_group

SHAPES = ("sine", "pose_distance")  # one-channel inputs of a chosen period (mode c)
MODES = ("transfer", "reference") + SHAPES + ("scale", "time", "extend")
PERIODICITY_THRESHOLD = 0.6  # normalised autocorrelation at the fitted period above which an input is periodic
MIN_CYCLES_SEEN = 2.0  # a period is measured only when the input shows at least two cycles
DOUBLE_PERIOD_MARGIN = 0.1  # autocorrelation a doubled period must gain to replace the fitted one
MIN_GENERATED_FRAMES = 2
LOOP_SEARCH = 0.15  # a loop's cycle is refined within +-15 % of the measured one
LOOP_MATCH_FRAMES = 3  # the fewest of the clip's last frames a loop's cycle must continue (pose and velocity)
LOOP_MATCH_SHARE = 0.25  # ... and the share of a cycle they cover: a few frames alone may match a wrong cycle
UNIT_QUATERNION_TOLERANCE = 1e-6  # |norm - 1| a chart reference quaternion may have
# what a model's output is relative to (the experiment's "auto" resolved)
MODEL_PRIORS = ("none",) + signals.GROUP_KINDS


@dataclass(frozen=True, eq=False)
class SourceModel:
    """A model to generate from, with what it was identified on.

    Attributes
    ----------
    clip : str
        The clip the model belongs to (its reconstruction or held-out generation).
    kind : str
        Input kind, one of :data:`core.signals.INPUT_KINDS`.
    evaluation : str
        ``"reconstruction"`` (fitted to the clip) or ``"generation"`` (fitted to the other clips).
    model : LDS
        Block-diagonal system of the whole pose vector, identification units.
    channels : tuple of Channel, (n_outputs,)
        The output channel of each model output row.
    input_names : tuple of str, (n_inputs,)
        The channel each input column copies, or the kind for a one-channel input.
    normalize : str
        The input's normalisation (:data:`core.signals.NORMALIZATIONS`).
    warm_frames : int
        Frames [frames] of a driving input that the initial state is estimated from.
    blocks : dict of str to list of str
        Body-part block -> its channel names.
    order_rule : str or int
        The order setting the model was identified with.
    prior : str
        The prior reference of the model's evaluation (:data:`MODEL_PRIORS`,
        :meth:`core.experiment.Settings.prior_for`): the model describes the clip's deviation from it.
    unwrap : bool
        The clips' Euler angles were made continuous before identification.
    representation : str
        Rotations of the model's outputs, multi-channel inputs and prior, one of
        :data:`core.signals.REPRESENTATIONS`.
    chart_reference : (n_bones, 4) float array or None
        ``"rotation_vector"``: the unit quaternion (w, x, y, z) each bone's rotation vectors are
        relative to, one per bone with three Euler channels in channel order; None for ``"euler"``.
    references_exclude_clip : bool
        Reconstruction models: the clip's references (inputs, prior) came from the other clips.
    offset_shrink : (n_outputs,) float array or None
        Generation models with a performer offset: the prior also moves by this factor times the
        mean of the start poses less the prior over the warm frames; None without an offset.
    alignment : str
        How the model's references (inputs, prior) were DTW-aligned to a clip, one of
        :data:`core.choices.ALIGNMENTS` (:meth:`core.experiment.Settings.alignment_for`).
    frames : dict of str to (int, int), or None
        The (first, last) frames of each clip the model was identified on (a frame range, a
        trimmed reference pose); a clip of that name that covers them is cut to them before it is
        used. None: clips are used whole.
    """

    clip: str
    kind: str
    evaluation: str
    model: LDS
    channels: tuple
    input_names: tuple
    normalize: str = "none"
    warm_frames: int = 10
    blocks: dict | None = None
    order_rule: object = "auto"
    prior: str = "none"
    unwrap: bool = True
    representation: str = "euler"
    chart_reference: np.ndarray | None = None
    references_exclude_clip: bool = False
    offset_shrink: np.ndarray | None = None
    alignment: str = "closed"
    frames: dict | None = None

    def __post_init__(self) -> None:
        for what, value, choices in (("representation", self.representation, signals.REPRESENTATIONS),
                                     ("prior", self.prior, MODEL_PRIORS), ("alignment", self.alignment, ALIGNMENTS)):
            if value not in choices:
                raise ValueError(f"model of clip '{self.clip}': unknown {what} {value!r}; expected one of {choices}")
        if self.offset_shrink is not None:
            object.__setattr__(self, "offset_shrink", self._checked_shrink())
        if self.representation == "euler":
            if self.chart_reference is not None:
                raise ValueError(f"model of clip '{self.clip}': an euler model has no chart reference")
            return
        object.__setattr__(self, "chart_reference", self._checked_reference())

    def _checked_shrink(self) -> np.ndarray:
        """The offset shrink as a read-only (n_outputs,) array of factors in [0, 1], or ValueError."""
        shrink = np.array(self.offset_shrink, dtype=np.float64)
        if shrink.shape != (len(self.channels),) or not np.all((shrink >= 0.0) & (shrink <= 1.0)):
            raise ValueError(f"model of clip '{self.clip}': the performer offset shrink must be {len(self.channels)} "
                             f"factors in [0, 1], one per output channel")
        shrink.setflags(write=False)
        return shrink

    def _checked_reference(self) -> np.ndarray:
        """The chart reference as a read-only (n_bones, 4) array of unit quaternions, or ValueError."""
        bones = rotated_bones(self.channels)
        shape = None if self.chart_reference is None else np.shape(self.chart_reference)
        if shape != (len(bones), 4):
            raise ValueError(f"model of clip '{self.clip}': the rotation_vector chart reference has shape {shape}, "
                             f"expected ({len(bones)}, 4): one quaternion per bone with three rotation channels")
        reference = np.array(self.chart_reference, dtype=np.float64)
        norms = np.linalg.norm(reference, axis=1)
        bad = np.flatnonzero(~(np.abs(norms - 1.0) <= UNIT_QUATERNION_TOLERANCE))
        if bad.size:
            raise ValueError(f"model of clip '{self.clip}': the chart reference of bone '{bones[bad[0]]}' is not a "
                             f"unit quaternion (norm {norms[bad[0]]:.9g}, tolerance {UNIT_QUATERNION_TOLERANCE:g})")
        reference.setflags(write=False)
        return reference

    @property
    def one_channel(self) -> bool:
        return self.kind not in signals.GROUP_KINDS

    def chart_for(self, clip: Motion) -> rotations.RotationVectorChart | None:
        """The rotation-vector chart of the model on ``clip`` (its Euler orders); None for an euler model."""
        if self.representation == "euler":
            return None
        layout = rotations.EulerLayout.of(clip)
        layout.require_full(clip)
        if layout.bones != rotated_bones(self.channels):
            raise ValueError(f"clip '{clip.name}' rotates other bones than the model of clip '{self.clip}'")
        return rotations.RotationVectorChart(layout, self.chart_reference)

    def check_clip(self, clip: Motion) -> None:
        """ValueError naming the first model channel the clip lacks (or the first in another order)."""
        indices = clip.channel_indices(self.channels)
        if clip.n_channels != len(self.channels) or not np.array_equal(indices, np.arange(clip.n_channels)):
            extra = [c for c in clip.channels if c not in set(self.channels)]
            what = f"has channel {extra[0]} the model lacks" if extra else "has its channels in another order"
            raise ValueError(f"clip '{clip.name}' {what} (model of clip '{self.clip}')")


def rotated_bones(channels: Sequence[Channel]) -> tuple:
    """Bones with all three rotation_euler channels, in channel order (as :class:`core.rotations.EulerLayout`)."""
    axes: dict = {}
    for channel in channels:
        if channel.property == ROTATION:
            axes.setdefault(channel.bone, set()).add(channel.index)
    return tuple(bone for bone, found in axes.items() if len(found) == 3)


def source_model(result, clip: str, kind: str, evaluation: str = "reconstruction") -> SourceModel:
    """The :class:`SourceModel` of one cell of a :class:`core.experiment.ExperimentResult`."""
    item = result.get(clip, kind, evaluation)
    s = result.settings
    return SourceModel(clip=clip, kind=kind, evaluation=evaluation, model=item.model,
                       channels=item.reconstruction.channels, input_names=tuple(item.input_names),
                       normalize=s.normalize, warm_frames=s.warm_frames, blocks=dict(result.blocks),
                       order_rule=s.order, prior=s.prior_for(evaluation), unwrap=s.unwrap,
                       representation=s.representation, chart_reference=item.chart_reference,
                       references_exclude_clip=s.references_exclude_clip, offset_shrink=item.offset_shrink,
                       alignment=s.alignment_for(evaluation), frames=_identified_frames(result))


def _identified_frames(result) -> dict:
    """{clip: (first, last)} the frames each clip of ``result`` was identified on (its reconstructions')."""
    frames = {}
    for (clip, _), item in (*result.results.items(), *result.generated.items()):
        motion = item.reconstruction
        frames[clip] = (int(motion.frame_start), int(motion.frame_start + motion.n_frames - 1))
    return frames


@dataclass(frozen=True, eq=False)
class DrivingInput:
    """An input to drive a model with.

    Attributes
    ----------
    values : (n_frames, n_inputs) float array
        The input, in the model's input units (after its normalisation).
    start : (n_start, n_outputs) float array
        Poses (Euler identification units: rotations [deg]) whose first ``warm_frames`` frames,
        with the input's first frames, give the initial state. When they have ``n_frames``
        frames they lie on the generated timeline, and the generated Euler angles of a
        rotation_vector model are taken nearest them frame by frame.
    label : str
        Short description, used in names (e.g. ``"extend 3 cycles"``).
    prior : (n_frames, n_outputs) float array or None
        The model's prior reference on the generated timeline, in the model's units (zeros for a
        model without a prior); None only for models without a prior.
    """

    values: np.ndarray
    start: np.ndarray
    label: str
    prior: np.ndarray | None = None


@dataclass(frozen=True)
class Periodicity:
    """The period of an input measured by autocorrelation.

    ``period`` [frames] (NaN when not measurable), ``score`` the normalised autocorrelation at it
    (-1..1), ``periodic`` whether ``score >= PERIODICITY_THRESHOLD``.
    """

    period: float
    score: float
    periodic: bool


# ---------------------------------------------------------------------------------------------
# Measuring and resampling


def autocorrelation(u: np.ndarray, lag: int) -> float:
    """Normalised autocorrelation of the mean-removed (n_frames, n_inputs) ``u`` at ``lag`` [frames].

    ``sum_t <c[t], c[t+lag]> / sqrt(sum_t |c[t]|^2 * sum_t |c[t+lag]|^2)`` over the overlap, with
    ``c = u - mean(u)``; 1 for a signal that repeats exactly after ``lag`` frames.
    """
    centred = u - u.mean(axis=0)
    head, tail = centred[:-lag], centred[lag:]
    energy = np.sqrt((head * head).sum() * (tail * tail).sum())
    return float((head * tail).sum() / energy) if energy > 0 else 0.0


def measure_period(u: np.ndarray) -> Periodicity:
    """The period of an (n_frames, n_inputs) input: a sine fit, refined by autocorrelation.

    Notes
    -----
    Each channel's least-squares line is removed first (a walk's root travels). The first
    principal component of the mean-removed input is fitted with
    :func:`core.signals.fit_sine`; the integer lag within +-20 % of that period (or of twice it, for
    signals whose dominant component is a half cycle) with the highest :func:`autocorrelation` is
    refined by a parabola through its neighbours. Inputs showing fewer than ``MIN_CYCLES_SEEN``
    cycles, and constant ones, are not periodic.
    """
    n_frames = u.shape[0]
    u = _detrended(u)
    centred = u - u.mean(axis=0)
    if u.shape[1] == 0 or np.abs(centred).max(initial=0.0) <= 1e-12 * max(np.abs(u).max(initial=0.0), 1.0):
        return Periodicity(float("nan"), 0.0, False)
    component = np.linalg.svd(centred, full_matrices=False)[0][:, 0]
    guess = signals.fit_sine(component).period
    candidates = [_best_lag(u, base, n_frames) for base in (guess, 2.0 * guess)]
    candidates = [found for found in candidates if found is not None]
    if not candidates:
        return Periodicity(float("nan"), 0.0, False)
    # the doubled period wins only by a clear margin: a periodic signal also repeats after two periods
    best, scores = candidates[0]
    if len(candidates) == 2 and (candidates[0][1][candidates[0][0]] + DOUBLE_PERIOD_MARGIN
                                 < candidates[1][1][candidates[1][0]]):
        best, scores = candidates[1]
    period = float(best)
    if best - 1 in scores and best + 1 in scores:
        left, middle, right = scores[best - 1], scores[best], scores[best + 1]
        curvature = left - 2.0 * middle + right
        if curvature < 0:
            period += 0.5 * (left - right) / curvature
    return Periodicity(period, scores[best], scores[best] >= PERIODICITY_THRESHOLD)


def _slopes(u: np.ndarray) -> np.ndarray:
    """(n_inputs,) least-squares slope of each column [units / frame]."""
    times = np.arange(u.shape[0], dtype=np.float64)
    times -= times.mean()
    return times @ (u - u.mean(axis=0)) / max(times @ times, 1e-300)


def _detrended(u: np.ndarray) -> np.ndarray:
    times = np.arange(u.shape[0], dtype=np.float64)
    return u - np.outer(times - times.mean(), _slopes(u))


def _best_lag(u: np.ndarray, base: float, n_frames: int):
    """(lag, {lag: autocorrelation}) of the best integer lag within +-20 % of ``base``, or None."""
    lags = [lag for lag in range(int(np.floor(0.8 * base)), int(np.ceil(1.2 * base)) + 1)
            if 2 <= lag <= n_frames / MIN_CYCLES_SEEN]
    if not lags:
        return None
    scores = {lag: autocorrelation(u, lag) for lag in lags}
    return max(scores, key=scores.get), scores


def sample(values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(len(times), n_columns) ``values`` (n_frames, n_columns) linearly interpolated at fractional
    frame ``times`` [frames], clamped to the first and last frame."""
    times = np.clip(np.asarray(times, dtype=np.float64), 0.0, values.shape[0] - 1)
    below = np.floor(times).astype(np.intp)
    above = np.minimum(below + 1, values.shape[0] - 1)
    fraction = (times - below)[:, None]
    return values[below] * (1.0 - fraction) + values[above] * fraction


def resample(values: np.ndarray, n_frames: int) -> np.ndarray:
    """(n_frames, n_columns) ``values`` stretched linearly onto ``n_frames`` frames (ends kept)."""
    if values.shape[0] == 1:
        return np.repeat(values, n_frames, axis=0)
    return sample(values, np.linspace(0.0, values.shape[0] - 1, n_frames))


# ---------------------------------------------------------------------------------------------
# The clips a source model is driven on


def _cut(source: SourceModel, group: Sequence[Motion]) -> tuple[Motion, ...]:
    """The group's clips cut to the frames the model was identified on (:attr:`SourceModel.frames`)."""
    group = check_group(group)
    if not source.frames:
        return group
    cut = []
    for clip in group:
        first, last = source.frames.get(clip.name, (clip.frame_start, clip.frame_start + clip.n_frames - 1))
        covers = clip.frame_start <= first <= last <= clip.frame_start + clip.n_frames - 1
        # a clip that does not cover the frames is another clip of that name (another group): used whole
        cut.append(clip.frames(first, last) if covers else clip)
    return tuple(cut)


def source_clip(source: SourceModel, group: Sequence[Motion]) -> Motion:
    """The model's own clip of ``group``, cut to the frames it was identified on (what it is judged beside)."""
    return _cut(source, group)[_index(group, source.clip)]


def _prepared(source: SourceModel, group: Sequence[Motion]) -> tuple[Motion, ...]:
    """The group as the model saw it (cut to its frames, Euler angles made continuous), its channels checked."""
    group = _cut(source, group)
    for clip in group:
        source.check_clip(clip)
    return tuple(clip.unwrapped() if source.unwrap else clip for clip in group)


def _index(group: Sequence[Motion], name: str) -> int:
    names = [clip.name for clip in group]
    if name not in names:
        raise ValueError(f"no clip '{name}' in the group (clips: {', '.join(names)})")
    return names.index(name)


def _input_columns(source: SourceModel, clip: Motion) -> np.ndarray:
    """Columns of the pose a multi-channel model's input copies, in input order."""
    lookup = {str(channel): k for k, channel in enumerate(clip.channels)}
    missing = [name for name in source.input_names if name not in lookup]
    if missing:
        raise ValueError(f"clip '{clip.name}' has no channel {missing[0]} (an input of the model of "
                         f"clip '{source.clip}')")
    return np.array([lookup[name] for name in source.input_names], dtype=np.intp)


def _check_group_size(group: Sequence[Motion], what: str) -> None:
    if len(group) < MIN_GENERATION_CLIPS:
        raise ValueError(f"group has {len(group)} clip(s); {what} needs at least {MIN_GENERATION_CLIPS}")


def _alignment(source: SourceModel, prepared: Sequence[Motion], band: int | None) -> signals.GroupAlignment:
    """The DTW work of the clips the model's references came from, in the model's chart.

    A generation model's references came from the clips without its own (the experiment's training
    fold), a reconstruction model's from the whole group. Euler models take the clips' own mean
    orientation for the DTW features, as the experiment does.
    """
    if source.evaluation == "generation":
        own = _index(prepared, source.clip)
        prepared = [clip for k, clip in enumerate(prepared) if k != own]
    return signals.GroupAlignment(prepared, band=band, orientation=source.chart_reference)


def _warped_reference(source: SourceModel, prepared: Sequence[Motion], name: str, kind: str,
                      band: int | None) -> np.ndarray:
    """(n_frames, n_channels) the group's ``kind`` reference warped onto clip ``name`` in the model's units.

    As the experiment warped the references the model saw: a generation model's own clip is outside
    its references' clips (:meth:`core.signals.GroupAlignment.warped_onto`); another clip of its fold
    takes the references of the rest of the fold (all of it when only two remain); a reconstruction
    model's clip takes the whole group's (the other clips' with ``references_exclude_clip``).
    """
    alignment, target = _alignment(source, prepared, band), _index(prepared, name)
    options = dict(representation=source.representation, alignment=source.alignment)
    if source.evaluation == "reconstruction":
        return alignment.warped(kind, target, exclude_target=source.references_exclude_clip, **options)
    own = _index(prepared, source.clip)
    if target == own:
        return alignment.warped_onto(kind, prepared[target], **options)
    return alignment.warped(kind, target - (target > own), exclude_target=len(alignment.group) >= 3, **options)


def clip_input(source: SourceModel, group: Sequence[Motion], name: str, *, band: int | None = None) -> np.ndarray:
    """(n_frames, n_inputs) the input of ``source.kind`` for clip ``name``, made as the experiment makes it.

    Median/average/DBA references are warped onto the clip as :func:`_warped_reference` says, in the
    model's representation; the model's normalisation is applied.
    """
    group = _prepared(source, group)
    target = _index(group, name)
    if source.kind not in signals.GROUP_KINDS:
        return signals.make_input(source.kind, group, target, normalize=source.normalize)
    warped = _warped_reference(source, group, name, source.kind, band)
    return signals._normalized(warped[:, _input_columns(source, group[target])], source.normalize)


def clip_prior(source: SourceModel, group: Sequence[Motion], name: str, *, band: int | None = None) -> np.ndarray:
    """(n_frames, n_outputs) the model's prior reference warped onto clip ``name`` as the experiment warps it.

    In the model's units; zeros for a model without a prior. References as in :func:`clip_input`.
    """
    group = _prepared(source, group)
    if source.prior == "none":
        return np.zeros((group[_index(group, name)].n_frames, len(source.channels)))
    return _warped_reference(source, group, name, source.prior, band)


def _start(source: SourceModel, group: Sequence[Motion], name: str) -> np.ndarray:
    """(n_frames, n_outputs) clip ``name`` in Euler identification units, as the model saw it."""
    clip = _prepared(source, group)[_index(group, name)]
    return _identification_units(clip)


def model_units(source: SourceModel, clip: Motion, euler_units: np.ndarray) -> np.ndarray:
    """(n_frames, n_outputs) poses in Euler identification units [deg] in the model's units.

    Unchanged for an euler model; rotation vectors [deg] in the model's chart otherwise.
    ``clip`` gives the channels and the bones' Euler orders.
    """
    chart = source.chart_for(clip)
    if chart is None:
        return np.asarray(euler_units, dtype=np.float64)
    return _identification_units(_as_clip(clip, euler_units), chart)


def _as_clip(clip: Motion, euler_units: np.ndarray) -> Motion:
    """``clip`` with (n_frames', n_channels) Euler identification units [deg] as its values [rad]."""
    return clip.with_values(_from_identification_units(clip, np.asarray(euler_units, dtype=np.float64)))


def _location_columns(source: SourceModel) -> np.ndarray:
    """(n_outputs,) bool: the model's location outputs (the root's travel)."""
    return np.array([channel.property == LOCATION for channel in source.channels], dtype=bool)


def _require_input(source: SourceModel) -> None:
    if source.model.n_inputs == 0:
        raise ValueError(f"the model of clip '{source.clip}' ({source.kind}) has no input to drive")


# ---------------------------------------------------------------------------------------------
# Builders of the driving inputs (a)-(e)


def transfer(source: SourceModel, group: Sequence[Motion], target: str, *, band: int | None = None) -> DrivingInput:
    """(a) The input of another clip ``target``: the model's style on the target's timing.

    The initial state is estimated on the target's first frames, so the phase is the target's too.
    """
    _require_input(source)
    _check_group_size(group, "a transfer")
    if target == source.clip:
        raise ValueError(f"transfer: clip '{target}' is the model's own clip; choose another")
    u = clip_input(source, group, target, band=band)
    return DrivingInput(u, _start(source, group, target), f"transfer {target}",
                        clip_prior(source, group, target, band=band))


def reference(source: SourceModel, group: Sequence[Motion], kind: str, n_frames: int, *,
              band: int | None = None) -> DrivingInput:
    """(b) The group's median/average/DBA reference, linearly stretched onto ``n_frames`` frames.

    A multi-channel (median/average/dba) model reads the reference's pose channels; a one-channel
    model (pose distance, sine, zero) reads its own kind of input made from the stretched reference
    as it is made from a clip. The references come from the clips the model's did
    (:func:`_alignment`); a prior reference is stretched the same way: the references all lie on
    the medoid's timeline.
    """
    _require_input(source)
    _check_group_size(group, "a group reference")
    if kind not in signals.GROUP_KINDS:
        raise ValueError(f"reference: unknown reference {kind!r}; choose from {signals.GROUP_KINDS}")
    _check_frames(n_frames, source, "reference")
    prepared = _prepared(source, group)
    alignment = _alignment(source, prepared, band)
    pose = resample(alignment.reference(kind), int(n_frames))
    medoid = alignment.group[alignment.medoid]
    if source.one_channel:
        u = _one_channel_input(source, _as_clip(medoid, pose), "reference")
    else:
        u = signals._normalized(model_units(source, medoid, pose)[:, _input_columns(source, medoid)],
                                source.normalize)
    prior = (np.zeros_like(pose) if source.prior == "none"
             else model_units(source, medoid, resample(alignment.reference(source.prior), int(n_frames))))
    return DrivingInput(u, pose, f"{kind} {int(n_frames)} frames", prior)


def _one_channel_input(source: SourceModel, clip: Motion, mode: str) -> np.ndarray:
    """(n_frames, n_inputs) the model's one-channel input kind made from ``clip`` alone, or ValueError."""
    if source.kind not in signals.INPUT_KINDS:
        raise ValueError(f"{mode}: the {source.kind} input of the model of clip '{source.clip}' is made per "
                         "body-part block of a clip of the group; use transfer, scale, time or extend")
    return signals.make_input(source.kind, [clip], 0, normalize=source.normalize)


def periodic_shape(source: SourceModel, group: Sequence[Motion], shape: str, *, period: float | None = None,
                   cycles: float, amplitude: float = 1.0) -> DrivingInput:
    """(c) A one-channel input of ``cycles`` cycles of ``period`` [frames], scaled by ``amplitude``.

    ``period`` None (default): the source clip's own cycle (:func:`loop_period`; the whole clip when
    it shows none). The generated frames follow the clip at ``own cycle / period`` times its speed,
    continued past its end by :func:`seamless_loop`: the start poses and the prior, and for
    ``"pose_distance"`` the clip's own pose distance; ``"sine"`` is ``sin(2 pi t / period)``. The
    model's normalisation is applied before ``amplitude`` (1: as identified).
    """
    _require_input(source)
    if shape not in SHAPES:
        raise ValueError(f"unknown input shape {shape!r}; choose from {SHAPES}")
    if not source.one_channel:
        raise ValueError(f"{shape}: the model of clip '{source.clip}' reads {source.model.n_inputs} pose channels "
                         f"({source.kind}), a {shape} input has one; use reference, transfer, scale, time or extend")
    clip, start, prior = _source_clip(source, group)
    own_cycle = loop_period(clip, start, mode=shape, required=False)
    period = float(own_cycle) if period is None else period
    for name, value in (("period", period), ("cycles", cycles), ("amplitude", amplitude)):
        if not np.isfinite(value) or (value <= 0 and name != "amplitude"):
            raise ValueError(f"{shape}: {name} must be {'finite' if name == 'amplitude' else 'positive'}, got {value}")
    n_frames = int(round(period * cycles))
    _check_frames(n_frames, source, shape)
    frames = np.arange(n_frames, dtype=np.float64)
    label = f"{shape} period {period:g} x {cycles:g}" + ("" if amplitude == 1 else f" amplitude {amplitude:g}")
    if shape == "sine":
        shape_input = np.sin(2.0 * np.pi * frames / period)[:, None]
    else:
        shape_input = signals.pose_distance([clip], 0)
    looped = _looped_input(source, clip, shape_input, start, prior, own_cycle, frames * own_cycle / period, label)
    u = looped.values if shape == "pose_distance" else shape_input
    return DrivingInput(amplitude * signals._normalized(u, source.normalize), looped.start, label, looped.prior)


def scaled(source: SourceModel, group: Sequence[Motion], factor: float, *, own_input=None) -> DrivingInput:
    """(d) The own input scaled about its mean by ``factor`` (> 1 exaggerates, < 1 softens).

    ``own_input`` (n_frames, n_inputs): the input the model was driven by, when at hand
    (:attr:`core.experiment.InputResult.input`); otherwise it is rebuilt with :func:`clip_input`.
    """
    u = _own(source, group, own_input)
    if not np.isfinite(factor):
        raise ValueError(f"scale: the factor must be finite, got {factor}")
    mean = u.mean(axis=0)
    return DrivingInput(mean + factor * (u - mean), _start(source, group, source.clip), f"scale {factor:g}",
                        clip_prior(source, group, source.clip))


def retimed(source: SourceModel, group: Sequence[Motion], factor: float, *, own_input=None) -> DrivingInput:
    """(d) The own input resampled in time: ``factor`` times as many frames (2: twice as slow), same fps.

    Linear interpolation at frame ``t / factor`` of the original; the start poses and the prior are
    the clip's resampled the same way.
    """
    u = _own(source, group, own_input)
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"time: the factor must be positive, got {factor}")
    n_frames = int(round(u.shape[0] * factor))
    _check_frames(n_frames, source, f"time {factor:g}")
    times = np.arange(n_frames) / factor
    start = sample(_start(source, group, source.clip), times)
    prior = sample(clip_prior(source, group, source.clip), times)
    return DrivingInput(sample(u, times), start, f"time {factor:g}", prior)


def extended(source: SourceModel, group: Sequence[Motion], cycles: int, *, own_input=None) -> DrivingInput:
    """(e) The own input continued by ``cycles`` whole cycles past the clip's end, without a seam.

    The clip's cycle ``P`` [frames] is measured on its rotations (:func:`loop_period`); the input,
    the start poses and the prior all continue by :func:`seamless_loop` with it, so the model's
    state runs on across the cycles from the clip's last frame: no jump in pose or velocity, the
    rotations repeat (no drift) and the root goes on by its last cycle's ground travel. A sine
    input goes on as the sine fitted to it (:func:`core.signals.fit_sine`).

    Raises
    ------
    ValueError
        The clip shows no repeated cycle (then time or scale lengthen it).
    """
    u = _own(source, group, own_input)
    if isinstance(cycles, bool) or not float(cycles).is_integer() or cycles < 1:
        raise ValueError(f"extend: the number of cycles must be a positive whole number, got {cycles!r}")
    clip, start, prior = _source_clip(source, group)
    period = loop_period(clip, start, mode="extend")
    times = np.arange(u.shape[0] + int(cycles) * period, dtype=np.float64)
    looped = _looped_input(source, clip, u, start, prior, period, times, f"extend {int(cycles)} cycles")
    if source.kind != "sine":
        return looped
    # a sine input goes on as its own sine: looped at the clip's cycle it would change shape at every seam
    fit = signals.fit_sine(u[:, 0])
    values = fit.amplitude * np.sin(2.0 * np.pi * fit.frequency * times + fit.phase) + fit.offset
    return DrivingInput(values[:, None], looped.start, looped.label, looped.prior)


def source_period(source: SourceModel, group: Sequence[Motion]) -> int:
    """The source clip's cycle [frames] the looping modes use (:func:`loop_period`); ValueError if it has none."""
    clip, start, _ = _source_clip(source, group)
    return loop_period(clip, start, mode="the clip's cycle")


def loop_period(clip: Motion, start: np.ndarray, *, mode: str, required: bool = True) -> int:
    """The clip's cycle [frames] for :func:`seamless_loop`: the one that continues its end best.

    ``start`` (n_frames, n_channels) the clip in Euler identification units. The cycle measured on
    the rotations (:func:`core.signals.cycle_frames`, each channel's trend removed) is refined
    within +-:data:`LOOP_SEARCH` to the whole number of frames whose last quarter cycle
    (:data:`LOOP_MATCH_SHARE`, at least :data:`LOOP_MATCH_FRAMES` frames) best matches the frames
    one cycle earlier (pose and velocity). Not periodic: ValueError
    naming ``mode`` when ``required``, else the whole clip (less the match frames) is the cycle.
    """
    rotations_only = start[:, clip.rotation_mask]
    n_frames = start.shape[0]
    longest = n_frames - LOOP_MATCH_FRAMES
    measured = signals.cycle_frames(_detrended(rotations_only)) if rotations_only.shape[1] else None
    if measured is None or measured > longest:
        if required:
            raise ValueError(f"{mode}: clip '{clip.name}' shows no repeated cycle in its {n_frames} frames, so "
                             "it cannot be continued cycle by cycle; use time or scale to lengthen it")
        return max(longest, 2)
    window = max(LOOP_MATCH_FRAMES, int(round(LOOP_MATCH_SHARE * measured)))
    candidates = np.arange(max(2, int(np.floor((1 - LOOP_SEARCH) * measured))),
                           min(n_frames - window, int(np.ceil((1 + LOOP_SEARCH) * measured))) + 1)
    if candidates.size == 0:
        return measured
    ends = rotations_only[n_frames - window:]
    costs = [((ends - rotations_only[n_frames - window - p:n_frames - p]) ** 2).sum() for p in candidates]
    return int(candidates[int(np.argmin(costs))])


def seamless_loop(values: np.ndarray, period: int, times: np.ndarray, travel: np.ndarray,
                  vertical: np.ndarray) -> np.ndarray:
    """(len(times), n_columns) ``values`` (n_frames, n_columns) at fractional frames ``times``, its
    last ``period`` frames repeated past its end.

    Parameters
    ----------
    values : (n_frames, n_columns) float array
    period : int [frames]
    times : (n_times,) float array [frames], >= 0
    travel : (n_columns,) bool array
        Columns that travel (the root's locations): they move on each cycle by their last cycle's
        change less its ``vertical`` part.
    vertical : (n_columns,) float array
        The up component of a unit change of each column (:func:`core.locomotion.root_vertical`).

    Notes
    -----
    With ``n`` frames, ``e = values[n-1] - values[n-1-P] - g`` (``g`` the ground travel per cycle) is
    how far the clip's end misses its own cycle. Copy ``k >= 1`` of the last cycle is
    ``values[n-P+s] + k g + e (1 - (s+1)/P)``, ``s = 0..P-1``: each copy ends where the clip ends
    (plus its travel) and starts where the clip's next frame would, so pose and velocity have no
    seam, and the rotations repeat with period ``P`` instead of drifting by ``e`` per cycle.
    """
    n_frames = values.shape[0]
    times = np.asarray(times, dtype=np.float64)
    copies = np.where(times > n_frames - 1, np.ceil((times - (n_frames - 1)) / period), 0.0)
    clip_times = times - copies * period
    change = values[n_frames - 1] - values[n_frames - 1 - period]
    ground = np.where(travel, change, 0.0)
    ground = ground - (ground @ vertical) * vertical
    ramp = np.where(copies > 0, 1.0 - (clip_times - (n_frames - period) + 1.0) / period, 0.0)
    return sample(values, clip_times) + np.outer(copies, ground) + np.outer(ramp, change - ground)


def _source_clip(source: SourceModel, group: Sequence[Motion]) -> tuple[Motion, np.ndarray, np.ndarray]:
    """(the source clip as the model saw it, its poses in Euler identification units, its prior)."""
    clip = _prepared(source, group)[_index(group, source.clip)]
    return clip, _identification_units(clip), clip_prior(source, group, source.clip)


def _vertical(clip: Motion) -> np.ndarray:
    """(n_channels,) :func:`core.locomotion.root_vertical` of the clip; zeros for a rig without legs."""
    try:
        return locomotion.root_vertical(clip, locomotion.legs_of(clip.skeleton, clip.name))
    except ValueError:  # no legs to tell up by: every root location travels
        return np.zeros(clip.n_channels)


def _looped_input(source: SourceModel, clip: Motion, u: np.ndarray, start: np.ndarray, prior: np.ndarray,
                  period: int, times: np.ndarray, label: str) -> DrivingInput:
    """The input, start poses and prior of the clip at ``times`` through :func:`seamless_loop`."""
    vertical = _vertical(clip) if clip.skeleton is not None else np.zeros(clip.n_channels)
    locations = _location_columns(source)
    if source.one_channel:
        input_travel, input_vertical = np.zeros(u.shape[1], dtype=bool), np.zeros(u.shape[1])
    else:
        columns = _input_columns(source, clip)
        input_travel, input_vertical = locations[columns], vertical[columns]
    return DrivingInput(seamless_loop(u, period, times, input_travel, input_vertical),
                        seamless_loop(start, period, times, locations, vertical), label,
                        seamless_loop(prior, period, times, locations, vertical))


def _own(source: SourceModel, group, own_input) -> np.ndarray:
    _require_input(source)
    if own_input is None:
        return clip_input(source, group, source.clip)
    u = np.asarray(own_input, dtype=np.float64)
    n_frames = _cut(source, group)[_index(group, source.clip)].n_frames
    if u.shape != (n_frames, source.model.n_inputs):
        raise ValueError(f"the own input of clip '{source.clip}' has shape {u.shape}, expected "
                         f"({n_frames}, {source.model.n_inputs}): one row per frame of the clip")
    return u


def _check_frames(n_frames, source: SourceModel, what: str) -> None:
    if n_frames <= max(source.warm_frames, MIN_GENERATED_FRAMES - 1):
        raise ValueError(f"{what}: the generated input would have {n_frames} frame(s); it needs more than the "
                         f"{source.warm_frames} warm frames")


# ---------------------------------------------------------------------------------------------
# Simulation


@blas_threads.limited()  # as in the experiment, so a round trip repeats it bit for bit
def generate(source: SourceModel, driving: DrivingInput, group: Sequence[Motion], *,
             use_model_x0: bool = False, allow_outside_envelope: bool = False,
             keep_feet_planted: bool = True) -> Motion:
    """The clip the model generates from ``driving``.

    Parameters
    ----------
    source : SourceModel
    driving : DrivingInput
    group : sequence of Motion
        Clips with the model's channels; the source clip's skeleton, channels and fps are kept.
    use_model_x0 : bool
        Start from the model's own x0 instead of the state estimated on the first
        ``warm_frames`` frames of ``driving.start`` (less the prior) with the first frames of
        ``driving.values``.
    keep_feet_planted : bool
        Hold each ankle still where the generated clip plants it on the source clip's ground, the
        legs bent to reach it (:func:`core.feet.keep_feet_planted`); rigs without two legs are
        left as generated.
    allow_outside_envelope : bool
        Return a clip outside the envelope of the group's clips (:func:`core.envelope.guard`),
        flagged in its metadata, instead of refusing it.

    Returns
    -------
    Motion
        (n_frames, n_channels), rotations [rad], named ``"<clip> <label>"``, from the clip's first frame.

    Notes
    -----
    The start poses are converted into the model's units (:func:`model_units`); a performer offset
    (``offset_shrink`` times their mean deviation from the prior over the warm frames) joins the
    prior; the simulated
    output plus the prior is converted back to Euler angles
    (:func:`core.experiment._from_identification_units` with the model's chart): frame by frame
    nearest the start poses when they cover the generated frames, else continuous over frames.

    Raises
    ------
    ValueError
        NaN or infinite input, too few frames, warm frames not fewer than the frames, a prior model
        driven without a prior of the input's length; a generated clip outside the guard rails of
        :func:`core.guard.check_generated` (not finite, or far beyond the source clips: an unstable
        model; always refused), or outside the group's envelope, naming the mode, the first frame
        and the bone (unless ``allow_outside_envelope``).
    """
    u = _checked_values(source, driving)
    prior = _checked_prior(source, driving, u.shape[0])
    template = _cut(source, group)[_index(group, source.clip)]
    start_clip = _as_clip(template, driving.start)
    start = model_units(source, template, driving.start)
    model = source.model
    u_model = u if model.n_inputs else None
    warm = source.warm_frames
    if source.offset_shrink is not None:  # the performer's posture, from the warm frames as in the experiment
        prior = prior + source.offset_shrink * (start[:warm] - prior[:warm]).mean(axis=0)
    x0 = model.x0 if use_model_x0 else warm_state(model, start[:warm] - prior[:warm],
                                                   None if u_model is None else u[:warm])
    y = model.simulate(u_model, x0, n_frames=u.shape[0]) + prior
    values = _from_identification_units(start_clip, y, source.chart_for(template))
    guard.check_generated(values, template.channels, group, driving.label)  # not finite or absurd: never kept
    generated = Motion(name=f"{template.name} {driving.label}", values=values,
                       channels=template.channels, fps=template.fps, skeleton=template.skeleton,
                       frame_start=template.frame_start,
                       metadata={"generated_from": source.clip, "input": source.kind, "mode": driving.label})
    if keep_feet_planted:
        generated = _planted(generated, template)
    # what the model learnt from: the group (its references and prior come from it), not its one clip
    return envelope.guard(generated, envelope.Envelope.of(_cut(source, group)), driving.label,
                          allow=allow_outside_envelope)


def _planted(generated: Motion, source: Motion) -> Motion:
    """``generated`` with its feet kept planted on ``source``'s ground (unchanged for a rig without legs)."""
    try:
        legs = locomotion.legs_of(source.skeleton, source.name) if source.skeleton is not None else None
    except ValueError:  # no legs to plant
        return generated
    if legs is None:
        return generated
    return feet.keep_feet_planted(generated, legs, locomotion.ground_heights(source, legs))


def _checked_values(source: SourceModel, driving: DrivingInput) -> np.ndarray:
    """(n_frames, n_inputs) the driving input, finite and longer than the warm frames, or ValueError."""
    u = np.asarray(driving.values, dtype=np.float64)
    bad = np.argwhere(~np.isfinite(u))
    if bad.size:
        raise ValueError(f"the generated input for clip '{source.clip}' ({driving.label}) is {u[tuple(bad[0])]} "
                         f"at frame {bad[0][0]}")
    if u.shape[0] < MIN_GENERATED_FRAMES or source.warm_frames >= u.shape[0]:
        raise ValueError(f"the generated input for clip '{source.clip}' ({driving.label}) has {u.shape[0]} "
                         f"frame(s); warm frames ({source.warm_frames}) must be fewer")
    if source.warm_frames >= driving.start.shape[0]:
        raise ValueError(f"the clip that starts '{source.clip}' ({driving.label}) has {driving.start.shape[0]} "
                         f"frame(s); warm frames ({source.warm_frames}) must be fewer")
    return u


def _checked_prior(source: SourceModel, driving: DrivingInput, n_frames: int) -> np.ndarray:
    """(n_frames, n_outputs) the prior on the generated timeline (zeros without one), or ValueError."""
    if driving.prior is None:
        if source.prior != "none":
            raise ValueError(f"the model of clip '{source.clip}' is relative to the {source.prior} prior; the "
                             f"driving input ({driving.label}) brings no prior on its timeline")
        return np.zeros((n_frames, len(source.channels)))
    prior = np.asarray(driving.prior, dtype=np.float64)
    if prior.shape != (n_frames, len(source.channels)):
        raise ValueError(f"the prior for clip '{source.clip}' ({driving.label}) has shape {prior.shape}, expected "
                         f"({n_frames}, {len(source.channels)}): one row per generated frame")
    if not np.isfinite(prior).all():
        raise ValueError(f"the prior for clip '{source.clip}' ({driving.label}) is not finite")
    return prior


def warm_state(model: LDS, y, u) -> np.ndarray:
    """(n_states,) initial state of a block-diagonal model, estimated block by block.

    ``y`` (n_warm, n_outputs) and ``u`` (n_warm, n_inputs) or None. Per block as in
    :func:`core.validation.warm_start`: one least-squares problem for all blocks would let the
    blocks with the largest gains set the cut-off of the others' singular values.
    """
    x0 = np.empty(model.n_states)
    for states, outputs, inputs in _block_layout(model):
        if states.stop == states.start:  # a block of no states (its deviation from a prior is zero) has no x0
            continue
        block = LDS(model.A[states, states], model.B[states][:, inputs], model.C[outputs][:, states],
                    model.D[outputs][:, inputs], model.x0[states], model.output_offset[outputs],
                    model.input_offset[inputs], model.dt)
        x0[states] = block.estimate_initial_state(y[:, outputs], None if u is None or not inputs.size
                                                  else u[:, inputs])
    return x0


def _block_layout(model: LDS) -> list[tuple[slice, np.ndarray, np.ndarray]]:
    """[(state slice, output columns, input columns)] per block from :func:`core.lds.combine_blocks`'s
    diagnostics; one block of everything for a model without them."""
    diagnostics = model.diagnostics
    if not all(key in diagnostics for key in ("blocks", "output_indices", "input_indices")):
        return [(slice(0, model.n_states), np.arange(model.n_outputs), np.arange(model.n_inputs))]
    layout, start = [], 0
    for block, outputs, inputs in zip(diagnostics["blocks"], diagnostics["output_indices"],
                                      diagnostics["input_indices"]):
        order = max(int(block["order"]), 0)  # a no-model block (validation.NULL_ORDER) has no states
        layout.append((slice(start, start + order), np.asarray(outputs, dtype=np.intp),
                       np.asarray(inputs, dtype=np.intp)))
        start += order
    if start != model.n_states:  # diagnostics of other blocks (a model file from elsewhere): estimate it jointly
        return [(slice(0, model.n_states), np.arange(model.n_outputs), np.arange(model.n_inputs))]
    return layout


# ---------------------------------------------------------------------------------------------
# Modes as text (batch flags): extend:3, time:2, scale:1.5, transfer:CLIP, reference:average:400,
# sine:cycles=5 (the clip's own period), sine:period=40,cycles=5,amplitude=1, pose_distance:cycles=5


def parse_mode(text: str) -> tuple[str, list[str]]:
    """``"MODE:ARGS"`` -> (mode, [arguments]); ValueError naming the valid modes."""
    mode, _, rest = str(text).partition(":")
    if mode not in MODES:
        raise ValueError(f"unknown generation mode {mode!r} in {text!r}; choose from {', '.join(MODES)}")
    arguments = rest.split(":") if rest else []
    expected = {"transfer": 1, "reference": 2, "sine": 1, "pose_distance": 1, "scale": 1, "time": 1, "extend": 1}
    if len(arguments) != expected[mode] or not all(arguments):
        raise ValueError(f"generation mode {text!r}: {mode} takes {expected[mode]} argument(s), e.g. "
                         f"{_EXAMPLES[mode]}")
    return mode, arguments


_EXAMPLES = {"transfer": "transfer:CLIP", "reference": "reference:average:400",
             "sine": "sine:period=40,cycles=5,amplitude=1", "pose_distance": "pose_distance:period=40,cycles=5",
             "scale": "scale:1.5", "time": "time:2", "extend": "extend:3"}


@blas_threads.limited()
def build_input(text: str, source: SourceModel, group: Sequence[Motion], *, own_input=None,
                band: int | None = None) -> DrivingInput:
    """The :class:`DrivingInput` a mode text (:func:`parse_mode`) describes."""
    mode, arguments = parse_mode(text)
    if mode == "transfer":
        return transfer(source, group, arguments[0], band=band)
    if mode == "reference":
        return reference(source, group, arguments[0], _number(text, arguments[1], int), band=band)
    if mode in SHAPES:
        return periodic_shape(source, group, mode, **_shape_options(text, arguments[0]))
    builder = {"scale": scaled, "time": retimed, "extend": extended}[mode]
    value = _number(text, arguments[0], int if mode == "extend" else float)
    return builder(source, group, value, own_input=own_input)


def _number(text: str, value: str, kind):
    try:
        return kind(value)
    except ValueError:
        raise ValueError(f"generation mode {text!r}: {value!r} is not {'a whole' if kind is int else 'a'} "
                         "number") from None


def _shape_options(text: str, argument: str) -> dict:
    options = {"amplitude": 1.0}
    for item in argument.split(","):
        name, _, value = item.partition("=")
        if name not in ("period", "cycles", "amplitude") or not value:
            raise ValueError(f"generation mode {text!r}: expected [period=P,]cycles=N[,amplitude=A], got {item!r}")
        options[name] = _number(text, value, float)
    missing = [name for name in ("cycles",) if name not in options]  # no period: the clip's own cycle
    if missing:
        raise ValueError(f"generation mode {text!r}: missing {missing[0]}=")
    return options
