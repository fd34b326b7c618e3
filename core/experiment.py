"""The paper's pipeline for one group: inputs -> per-block identification -> reconstruction -> metrics.

This is the unit that Blender operators and headless scripts call. It is written as a
generator of small steps (:meth:`Experiment.steps`) so that a modal Blender operator can
run one step per timer tick, report progress and stop cleanly on Esc; :func:`run` simply
drains it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterator, Mapping, Sequence

import numpy as np

from . import blocks as body_parts
from . import metrics, signals, sysid
from .choices import GROUP_INPUTS, METHODS, PAPER_INPUTS
from .lds import LDS, combine_blocks
from .motion import Motion, check_group


class ExperimentCancelled(Exception):
    """Raised by :func:`run` when ``should_cancel()`` returned True; nothing is returned."""


@dataclass(frozen=True)
class Settings:
    """Options of one experiment; ``None`` means "not set" and is never a number.

    Attributes
    ----------
    inputs : tuple of str
        Input kinds from :data:`core.signals.INPUT_KINDS`.
    blocks : "auto", "none" or mapping
        Body-part partition: automatic from bone names, one block for the whole body,
        or ``{block name: bone names}``.
    order : "auto" or int
        Model order per block.
    horizon : "auto" or int
        Block-Hankel horizon [frames].
    normalize : str
        Input normalisation, one of :data:`core.signals.NORMALIZATIONS`.
    exclude_root : bool
        Drop the root bone's channels from multi-channel inputs (the paper's future work).
        The output always keeps every channel, so errors stay comparable.
    band : int or None
        Sakoe-Chiba radius [frames] of every DTW; None for unconstrained.
    leave_one_out : bool
        Extract median/average/DBA inputs from the *other* clips of the group only (at
        least 3 clips). The paper includes the clip itself, so the medoid's median input
        is the clip and reconstructs it trivially; leaving it out measures generalisation.
    max_order : int or None
        Upper bound of the automatic order per block; None for the identification default.
    """

    inputs: tuple[str, ...] = PAPER_INPUTS
    blocks: object = "auto"
    order: object = "auto"
    method: str = "moesp"
    feedthrough: bool = True
    stable: bool = True
    normalize: str = "none"
    exclude_root: bool = False
    horizon: object = "auto"
    band: int | None = None
    leave_one_out: bool = False
    max_order: int | None = None

    def __post_init__(self) -> None:
        inputs = (self.inputs,) if isinstance(self.inputs, str) else tuple(self.inputs)
        object.__setattr__(self, "inputs", inputs)
        if not inputs:
            raise ValueError("settings: no input kinds chosen")
        for kind in inputs:
            if kind not in signals.INPUT_KINDS:
                raise ValueError(f"settings: unknown input kind {kind!r}; choose from {signals.INPUT_KINDS}")
        if len(set(inputs)) != len(inputs):
            raise ValueError(f"settings: input kinds repeated in {inputs}")
        if self.method not in METHODS:
            raise ValueError(f"settings: unknown method {self.method!r}; choose from {METHODS}")
        if self.normalize not in signals.NORMALIZATIONS:
            raise ValueError(f"settings: unknown normalisation {self.normalize!r}; "
                             f"choose from {signals.NORMALIZATIONS}")
        for name in ("order", "horizon"):
            value = getattr(self, name)
            if value != "auto" and not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"settings: {name} must be 'auto' or a positive integer, got {value!r}")
        if self.max_order is not None and not (isinstance(self.max_order, (int, np.integer)) and self.max_order >= 1):
            raise ValueError(f"settings: max_order must be None or a positive integer, got {self.max_order!r}")
        if not (self.blocks in ("auto", "none") or isinstance(self.blocks, Mapping)):
            raise ValueError(f"settings: blocks must be 'auto', 'none' or a mapping, got {self.blocks!r}")

    def as_dict(self) -> dict:
        """Plain-data form for reports (JSON-safe)."""
        blocks = self.blocks if isinstance(self.blocks, str) else {k: list(v) for k, v in self.blocks.items()}
        return {"inputs": list(self.inputs), "blocks": blocks, "order": self.order, "method": self.method,
                "feedthrough": self.feedthrough, "stable": self.stable, "normalize": self.normalize,
                "exclude_root": self.exclude_root, "horizon": self.horizon, "band": self.band,
                "leave_one_out": self.leave_one_out, "max_order": self.max_order}


@dataclass(frozen=True, eq=False)
class InputResult:
    """One clip reconstructed with one input kind.

    Attributes
    ----------
    reconstruction : Motion
        Simulated output, same channels, frames and units as the clip (radians).
    input : (n_frames, n_inputs) float array
        The input signal fed to the model (all blocks' inputs side by side); rotations of
        multi-channel inputs in degrees.
    input_names : tuple of str, (n_inputs,)
        The channel each input column copies (e.g. ``"hip.rotation_euler[2]"``), or the kind
        for one-channel inputs.
    per_frame_rotation_rmse_deg : (n_frames,) float array [deg]
    rotation_rmse_deg : float [deg]
        Mean over frames of the per-frame rotation RMSE.
    per_frame_root_position_error : (n_frames,) float array [scene units]
    root_position_error : float [scene units]
    block_orders : dict of str to int
        Model order chosen for each block.
    stable : bool
        Every block's A has all eigenvalues inside the unit circle.
    seconds : float [s]
        Wall time of input extraction, identification and simulation.
    model : LDS
        The blocks recombined into one block-diagonal system of the whole pose vector.
    """

    clip: str
    kind: str
    reconstruction: Motion
    input: np.ndarray
    input_names: tuple
    per_frame_rotation_rmse_deg: np.ndarray
    rotation_rmse_deg: float
    per_frame_root_position_error: np.ndarray
    root_position_error: float
    block_orders: dict
    stable: bool
    seconds: float
    model: LDS

    @property
    def order(self) -> int:
        """Total number of states of the recombined model."""
        return int(sum(self.block_orders.values()))


@dataclass(eq=False)
class ExperimentResult:
    """Every clip x input kind of one group, in group order then input order."""

    settings: Settings
    clips: tuple[str, ...]
    medoid: str | None
    blocks: dict
    results: dict = field(default_factory=dict)

    def get(self, clip: str, kind: str) -> InputResult:
        return self.results[(clip, kind)]

    def mean_rmse_table(self) -> list[tuple[str, dict]]:
        """[(clip, {kind: mean rotation RMSE [deg]})] in group order."""
        return [(clip, {kind: self.results[(clip, kind)].rotation_rmse_deg for kind in self.settings.inputs})
                for clip in self.clips]

    def format_table(self) -> str:
        """The mean-RMSE table as fixed-width text, with a mean row."""
        kinds = self.settings.inputs
        width = max(12, *(len(c) for c in self.clips))
        lines = ["clip".ljust(width) + "".join(f"{k:>15}" for k in kinds)]
        for clip, row in self.mean_rmse_table():
            lines.append(clip.ljust(width) + "".join(f"{row[k]:>14.3f}°" for k in kinds))
        means = [np.mean([self.results[(c, k)].rotation_rmse_deg for c in self.clips]) for k in kinds]
        lines.append("mean".ljust(width) + "".join(f"{m:>14.3f}°" for m in means))
        return "\n".join(lines)


class Experiment:
    """The pipeline for one group, runnable step by step.

    Parameters
    ----------
    group : sequence of Motion
        Clips of one action with identical channels (their frame counts may differ).
    settings : Settings
    """

    def __init__(self, group: Sequence[Motion], settings: Settings | None = None) -> None:
        self.settings = settings or Settings()
        needs_group = any(kind in GROUP_INPUTS for kind in self.settings.inputs)
        group = tuple(group)
        minimum = 3 if self.settings.leave_one_out else 2
        if needs_group and len(group) < minimum:
            raise ValueError(f"group has {len(group)} clip(s); median/average/dba inputs need at least {minimum}"
                             f"{' with leave-one-out' if self.settings.leave_one_out else ''} "
                             "(pose_distance, sine and zero work on one clip)")
        self.group = tuple(clip.unwrapped() for clip in check_group(group))
        self.block_columns = self._block_columns()
        self._alignment = None
        self.result = ExperimentResult(self.settings, tuple(c.name for c in self.group), None,
                                       {name: [str(self.group[0].channels[i]) for i in cols]
                                        for name, cols in self.block_columns.items()})

    @property
    def n_steps(self) -> int:
        return len(self.group) * len(self.settings.inputs)

    def steps(self) -> Iterator[tuple[int, str]]:
        """Run the experiment one (clip, input) pair at a time; yields (steps done, description)."""
        done = 0
        if any(kind in GROUP_INPUTS for kind in self.settings.inputs):
            yield done, "aligning the group with DTW"
            self.result.medoid = self.group[self._get_alignment().medoid].name
        for target, clip in enumerate(self.group):
            for kind in self.settings.inputs:
                self.result.results[(clip.name, kind)] = self._reconstruct(target, kind)
                done += 1
                yield done, f"{clip.name}: {kind}"

    def _get_alignment(self):
        if self._alignment is None:
            self._alignment = signals.GroupAlignment(self.group, band=self.settings.band)
        return self._alignment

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

    def _reconstruct(self, target: int, kind: str) -> InputResult:
        started = time.perf_counter()
        clip = self.group[target]
        y = _identification_units(clip)
        estimate = np.empty_like(y)
        systems, block_orders, inputs, input_names, output_indices, input_indices = [], {}, [], [], [], []
        n_inputs = 0
        for name, columns in self.block_columns.items():
            u = self._block_input(target, kind, columns)
            if kind in GROUP_INPUTS:
                block_inputs = n_inputs + np.arange(u.shape[1])
                n_inputs += u.shape[1]
                inputs.append(u)
                input_names.extend(self._input_channel_names(clip, columns, u.shape[1]))
            elif u.shape[1]:
                # one-channel inputs are the same for every block: all blocks read one column
                if not inputs:
                    inputs.append(u)
                    input_names.append(kind)
                    n_inputs = u.shape[1]
                block_inputs = np.arange(u.shape[1])
            else:
                block_inputs = np.arange(0)
            model = self._identify_block(clip, name, y[:, columns], u)
            estimate[:, columns] = model.simulate(u)
            systems.append(model)
            block_orders[name] = model.n_states
            output_indices.append(columns)
            input_indices.append(block_inputs)
        full_input = np.concatenate(inputs, axis=1) if inputs else np.zeros((clip.n_frames, 0))
        combined = combine_blocks(systems, output_indices, input_indices, clip.n_channels, n_inputs)
        # per block: the eigenvalues of a block-diagonal A are the blocks', but recomputing them on
        # the whole matrix can move ill-conditioned ones by more than the stability margin
        stable = all(system.is_stable for system in systems)
        return self._score(clip, kind, estimate, full_input, tuple(input_names), block_orders, combined, stable,
                           started)

    def _input_channel_names(self, clip: Motion, columns: np.ndarray, n_inputs: int) -> list[str]:
        """Names of a block's multi-channel input columns: its channels, less the root when excluded."""
        if self.settings.exclude_root:
            columns = columns[~clip.root_mask[columns]]
        if len(columns) != n_inputs:  # an internal contract with signals: fail loudly, never mislabel
            raise ValueError(f"clip '{clip.name}': input has {n_inputs} columns for {len(columns)} channels")
        return [str(clip.channels[c]) for c in columns]

    def _block_input(self, target: int, kind: str, columns: np.ndarray) -> np.ndarray:
        options = dict(normalize=self.settings.normalize, exclude_root=self.settings.exclude_root)
        if kind in GROUP_INPUTS:
            return self._get_alignment().input_for(kind, target, channels=columns,
                                                   exclude_target=self.settings.leave_one_out, **options)
        return signals.make_input(kind, self.group, target, **options)

    def _identify_block(self, clip: Motion, block: str, y: np.ndarray, u: np.ndarray) -> LDS:
        s = self.settings
        try:
            return sysid.identify(y, u if u.shape[1] else None, order=s.order, method=s.method,
                                  feedthrough=s.feedthrough, stable=s.stable, estimate_x0=True,
                                  horizon=s.horizon, max_order=s.max_order)
        except ValueError as error:
            raise ValueError(f"clip '{clip.name}', block '{block}': {error}") from None

    def _score(self, clip, kind, estimate, full_input, input_names, block_orders, combined, stable,
               started) -> InputResult:
        reconstruction = clip.with_values(_from_identification_units(clip, estimate))
        per_frame_rmse = metrics.rotation_rmse_per_frame(clip, reconstruction)
        per_frame_root = metrics.root_position_error(clip, reconstruction)
        return InputResult(
            clip=clip.name, kind=kind, reconstruction=reconstruction, input=full_input, input_names=input_names,
            per_frame_rotation_rmse_deg=per_frame_rmse, rotation_rmse_deg=float(per_frame_rmse.mean()),
            per_frame_root_position_error=per_frame_root, root_position_error=float(per_frame_root.mean()),
            block_orders=block_orders, stable=stable,
            seconds=time.perf_counter() - started, model=combined)


def _identification_units(clip: Motion) -> np.ndarray:
    """(n_frames, n_channels) values with rotations in degrees, as the paper identifies them.

    Degrees and centimetre-like locations keep both kinds of channel on comparable
    scales, which the weighted SVD of subspace identification is sensitive to.
    """
    values = clip.values.copy()
    rotations = clip.rotation_mask
    values[:, rotations] = np.rad2deg(values[:, rotations])
    return values


def _from_identification_units(clip: Motion, values: np.ndarray) -> np.ndarray:
    values = values.copy()
    rotations = clip.rotation_mask
    values[:, rotations] = np.deg2rad(values[:, rotations])
    return values


def run(group: Sequence[Motion], inputs: Sequence[str] = PAPER_INPUTS, *, blocks="auto", order="auto",
        method: str = "moesp", feedthrough: bool = True, stable: bool = True, normalize: str = "none",
        exclude_root: bool = False, horizon="auto", band: int | None = None, leave_one_out: bool = False,
        max_order: int | None = None, progress: Callable[[int, int, str], None] | None = None,
        should_cancel: Callable[[], bool] | None = None) -> ExperimentResult:
    """Reconstruct every clip of ``group`` with every input kind.

    Parameters
    ----------
    group : sequence of Motion
        Clips of one action by several performers, identical channels.
    inputs : sequence of str
        Input kinds (default: the paper's four).
    blocks, order, method, feedthrough, stable, normalize, exclude_root, horizon, band, leave_one_out, max_order
        As in :class:`Settings`.
    progress : callable(done, total, message), optional
        Called after every step.
    should_cancel : callable() -> bool, optional
        Polled between steps; True raises :class:`ExperimentCancelled`.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ValueError
        Bad group or settings; the message names the clip, block and channel.
    """
    settings = Settings(inputs=tuple(inputs), blocks=blocks, order=order, method=method,
                        feedthrough=feedthrough, stable=stable, normalize=normalize,
                        exclude_root=exclude_root, horizon=horizon, band=band, leave_one_out=leave_one_out,
                        max_order=max_order)
    experiment = Experiment(group, settings)
    for done, message in experiment.steps():
        if progress is not None:
            progress(done, experiment.n_steps, message)
        if should_cancel is not None and should_cancel():
            raise ExperimentCancelled(f"cancelled after {done} of {experiment.n_steps} steps")
    return experiment.result
