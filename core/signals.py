"""Input signals u for identifying a clip's LDS: the paper's median/average motions and pose distance,
a DBA barycenter, the sine baseline and the zero (Motion Texture) input.

Every generator returns the input for one target clip of a group as an
(n_frames_target, n_inputs) float64 array. Motion-valued inputs (median, average, dba) are in
the units the pose is identified in (:mod:`core.experiment`): rotation channels in degrees,
frame by frame on the target's own Euler branch (or, in the ``rotation_vector``
representation, per-bone rotation vectors [deg] relative to the group's mean orientation);
location channels in scene units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import minimize_scalar

from . import dtw, kinematics, rotations
from .choices import ALIGNMENTS, INPUT_KINDS, NORMALIZATIONS, REPRESENTATIONS  # noqa: F401
from .choices import GROUP_INPUTS as GROUP_KINDS  # noqa: F401  (defined once in core.choices)
from .motion import Motion, check_group

FEATURES = ("rotation_vector", "standard", "degrees")
DBA_ITERATIONS = 10  # DBA refinements of the "dba" reference unless a caller asks for others
PRINCIPAL_VARIANCE = 0.9  # the "principal" input keeps the fewest components explaining this share ...
PRINCIPAL_MAX = 8  # ... and at most this many
# "open" alignment: a clip may begin and end this share of the reference's frames inside it, at each end.
# Clips of one action are cut at different points (a walk at any phase); the held-out generation error of
# the shared groups is flat from 0.2 to 1.0 and worse at 0.1 (README, the open-end sweep).
OPEN_END_FRACTION = 0.25
# A reference is periodic (a walk, a jog) when its autocorrelation peaks above this after first going negative:
# the shared walks and jog reach 0.68 and 0.74 at one cycle, the one-way grab and squat stay near 0 (-0.02).
PERIODIC_CORRELATION = 0.5
PERIODIC_COMPONENTS = 3  # principal components of the reference whose autocorrelation is summed

# Options each kind understands; make_input drops the other known ones (band means nothing to a sine).
_GROUP_OPTIONS = ("band", "normalize", "exclude_root", "channels", "exclude_target", "features", "representation")
_OPTIONS = {
    "median": _GROUP_OPTIONS,
    "average": _GROUP_OPTIONS,
    "dba": _GROUP_OPTIONS + ("iterations",),
    "pose_distance": ("normalize",),
    "sine": ("normalize",),
    "zero": (),
}
_ALL_OPTIONS = frozenset(option for options in _OPTIONS.values() for option in options)


def _check_choice(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; choose from {choices}")


def _check_target(group: Sequence[Motion], target) -> int:
    if isinstance(target, (bool, np.bool_)) or not isinstance(target, (int, np.integer)):
        raise ValueError(f"target must be an integer index into the group, got {target!r}")
    if not 0 <= target < len(group):
        raise ValueError(f"target index {target} is out of range for a group of {len(group)} clip(s) "
                         f"({', '.join(repr(c.name) for c in group)})")
    return int(target)


def _input_units(clip: Motion) -> np.ndarray:
    """(n_frames, n_channels): rotations unwrapped over time and in degrees, locations unchanged."""
    values = clip.unwrapped().values.copy()
    rotations = clip.rotation_mask
    values[:, rotations] = np.rad2deg(values[:, rotations])
    return values


def _radians(values: np.ndarray, rotations_mask: np.ndarray) -> np.ndarray:
    """Input units with the rotation columns in radians."""
    out = values.copy()
    out[:, rotations_mask] = np.deg2rad(out[:, rotations_mask])
    return out


def _degrees(values: np.ndarray, rotations_mask: np.ndarray) -> np.ndarray:
    """Values with the rotation columns from radians to degrees (input units)."""
    out = values.copy()
    out[:, rotations_mask] = np.rad2deg(out[:, rotations_mask])
    return out


def _to_branch(values: np.ndarray, reference: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """``values`` with each rotation channel shifted by whole turns so its mean is within 180 deg
    of ``reference``'s mean: the same angle on another 2*pi branch would otherwise count as a
    360 deg difference in DTW costs, averages and the LDS input."""
    turns = np.round((reference[:, rotations].mean(axis=0) - values[:, rotations].mean(axis=0)) / 360.0)
    shifted = values.copy()
    shifted[:, rotations] += 360.0 * turns
    return shifted


def _normalized(u: np.ndarray, normalize: str) -> np.ndarray:
    """Per-channel scaling over the target's frames; constant channels never divide by ~0."""
    if normalize == "none" or u.shape[1] == 0:
        return u
    if normalize == "max":
        peak = np.abs(u).max(axis=0)
        return u / np.where(peak > 0.0, peak, 1.0)
    centred = u - u.mean(axis=0)
    spread = centred.std(axis=0)
    # a constant channel's std is rounding noise: it becomes all zeros, not noise / noise
    constant = spread <= 1e-12 * np.maximum(np.abs(u).max(axis=0), 1.0)
    return np.where(constant, 0.0, centred / np.where(constant, 1.0, spread))


def _columns(clip: Motion, channels, exclude_root: bool) -> np.ndarray:
    """Column indices of the input: ``channels`` (all if None), without root channels if asked."""
    if channels is None:
        columns = np.arange(clip.n_channels)
    else:
        columns = np.asarray(channels)
        if columns.dtype == bool:
            if columns.shape != (clip.n_channels,):
                raise ValueError(f"clip '{clip.name}': channel mask has shape {columns.shape}, "
                                 f"expected ({clip.n_channels},)")
            columns = np.flatnonzero(columns)
        elif columns.ndim != 1 or (columns.size and columns.dtype.kind not in "iu"):
            raise ValueError(f"clip '{clip.name}': channels must be a 1-D array of column indices")
        columns = columns.astype(np.intp)
        bad = columns[(columns < 0) | (columns >= clip.n_channels)]
        if bad.size:
            raise ValueError(f"clip '{clip.name}': channel index {bad[0]} out of range for "
                             f"{clip.n_channels} channels")
        if np.unique(columns).size != columns.size:
            raise ValueError(f"clip '{clip.name}': channel indices repeat")
    if exclude_root:
        columns = columns[~clip.root_mask[columns]]
    return columns


def group_orientation(group: Sequence[Motion], layout: "rotations.EulerLayout") -> np.ndarray:
    """(n_bones, 4) per-bone mean orientation over every frame of every clip (:func:`core.rotations.mean_orientation`).

    The reference of the group's rotation vectors: near all of the group's poses, so the log
    map stays far from its singularity at pi.
    """
    pooled = np.concatenate([layout.quaternions(clip.values) for clip in group])
    return rotations.mean_orientation(pooled)


class GroupAlignment:
    """The DTW work for one group, done once and reused for every target, block and input kind.

    Parameters
    ----------
    group : sequence of Motion
        At least two clips with the same channels (:func:`core.motion.check_group`).
    band : int, optional
        Sakoe-Chiba radius [frames] for every DTW (dtaidistance ``window`` semantics).
    features : {"rotation_vector", "standard", "degrees"}
        What DTW compares, averages and barycenters, per frame, over the full pose vector.
        ``"rotation_vector"`` (default): each bone with three Euler channels as its rotation
        vector [deg] relative to the group's mean orientation of that bone
        (:func:`group_orientation`), so equivalent Euler triples (the other branch, whole turns,
        gimbal-lock jumps) are the same feature; then standardised as in ``"standard"``.
        The other two compare Euler values: rotations unwrapped, in degrees and brought onto the
        first clip's 2*pi branch. ``"degrees"``: rotations [deg] and locations [scene units] as
        they are, so their weighting depends on the scene scale. ``"standard"``: every channel
        standardised with the mean and standard deviation pooled over all frames of all clips
        (constant channels contribute 0), so degrees and scene units weigh alike.
    orientation : (n_bones, 4) array_like, optional
        Reference orientation of the rotation vectors (features and ``rotation_vector``
        results), one quaternion per bone of ``EulerLayout.of(group[0])``; default
        :func:`group_orientation` of this group. Give the same one to alignments of subsets of
        a group so their rotation vectors share one chart.

    Notes
    -----
    Medoid (paper 3.2.1): the clip with the least summed DTW distance to the others,
    from one :func:`core.dtw.distance_matrix`. Average (3.2.2): every clip warped onto the
    medoid's timeline and averaged frame by frame (:func:`core.dtw.average_on_medoid`).
    DBA: :func:`core.dtw.barycenter`, started from the medoid. Each reference is then warped
    onto the target by DTW against the target's own features; warped references are cached
    per (kind, target), so per-block inputs only select and scale columns. References are
    computed in feature space; an Euler input takes, frame by frame, the Euler triple of the
    reference's rotation nearest the target's own frame (:func:`core.rotations.euler_nearest`),
    so it lies on the target's branch whatever branch the other clips were on. When the
    target is the medoid, its median input is the target itself (the paper's definition);
    ``exclude_target=True`` instead uses the medoid/average/barycenter of the other clips
    (leave-one-out; needs three clips).
    """

    def __init__(self, group: Sequence[Motion], *, band: int | None = None,
                 features: str = "rotation_vector", orientation=None) -> None:
        self.group = check_group(group)
        if len(self.group) < 2:
            raise ValueError(f"the median, average and dba inputs need a group of at least 2 clips; "
                             f"got only clip '{self.group[0].name}'")
        _check_choice("DTW features", features, FEATURES)
        self.band = band
        self.features = features
        self._rotations = self.group[0].rotation_mask
        self.layout = rotations.EulerLayout.of(self.group[0])
        self.orientation = (group_orientation(self.group, self.layout) if orientation is None
                            else self._checked_orientation(orientation))
        self._first = _input_units(self.group[0])  # every clip's rotations go onto the first clip's 2*pi branch
        self._features = [self._feature_values(clip) for clip in self.group]
        self._offset, self._scale = self._feature_map(self._features)
        for values in self._features:  # standardised in place: no second copy of the group
            values -= self._offset
            values /= self._scale
        self._distances: np.ndarray | None = None
        self._cache: dict = {}

    def _checked_orientation(self, orientation) -> np.ndarray:
        orientation = np.asarray(orientation, dtype=np.float64)
        if orientation.shape != (self.layout.n_bones, 4):
            raise ValueError(f"orientation has shape {orientation.shape}, expected ({self.layout.n_bones}, 4): "
                             f"one quaternion per bone of clip '{self.group[0].name}' with three rotation channels")
        return orientation

    def _feature_values(self, clip: Motion) -> np.ndarray:
        """(n_frames, n_channels) ``clip`` in feature units on the first clip's branch, before standardising."""
        return self._feature_units(_to_branch(_input_units(clip), self._first, self._rotations))

    def _feature_units(self, euler_degrees: np.ndarray) -> np.ndarray:
        """Input units with, for rotation-vector features, every full Euler triple as a rotation vector [deg]."""
        return self._rotation_vectors_of(euler_degrees) if self.features == "rotation_vector" else euler_degrees

    def _euler_units(self, values: np.ndarray, clip: Motion) -> np.ndarray:
        """Feature units back to Euler input units [deg], frame by frame nearest ``clip``'s own values."""
        own = _input_units(clip)
        if self.features == "rotation_vector":
            radians = rotations.from_rotation_vector_values(_radians(values, self._rotations), self.layout,
                                                            self.orientation, branch=_radians(own, self._rotations))
            values = _degrees(radians, self._rotations)
        return _to_branch(values, own, self._rotations)

    def _rotation_vector_units(self, values: np.ndarray, clip: Motion) -> np.ndarray:
        """Feature units as rotation-vector input units [deg] relative to :attr:`orientation`."""
        if self.features == "rotation_vector":
            return values
        return self._rotation_vectors_of(self._euler_units(values, clip))

    def _rotation_vectors_of(self, euler_degrees: np.ndarray) -> np.ndarray:
        """Euler input units [deg] with every full triple as its rotation vector [deg] relative to
        :attr:`orientation`."""
        return _degrees(rotations.to_rotation_vector_values(_radians(euler_degrees, self._rotations), self.layout,
                                                            self.orientation), self._rotations)

    def _feature_map(self, values: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Per-channel offset and scale of the clips' pooled frames: features = (values - offset) / scale.

        Two passes over the clips (mean, then spread about it), so the pool is never concatenated.
        """
        n_channels = values[0].shape[1]
        if self.features == "degrees":
            return np.zeros(n_channels), np.ones(n_channels)
        n_frames = sum(len(v) for v in values)
        mean = sum(v.sum(axis=0) for v in values) / n_frames
        spread = np.sqrt(sum(np.square(v - mean).sum(axis=0) for v in values) / n_frames)
        largest = np.max([np.abs(v).max(axis=0) for v in values], axis=0)
        constant = spread <= 1e-12 * np.maximum(largest, 1.0)
        return mean, np.where(constant, 1.0, spread)

    @property
    def distances(self) -> np.ndarray:
        """(n_clips, n_clips) DTW distances between the clips' features, computed once."""
        if self._distances is None:
            self._distances = dtw.distance_matrix(self._features, band=self.band)
        return self._distances

    @property
    def medoid(self) -> int:
        """Index of the group's DTW medoid (the paper's median motion)."""
        return self.medoid_for(None)

    def medoid_for(self, target: int | None, exclude_target: bool = False) -> int:
        """Medoid index in the group, of all clips or (``exclude_target``) of all but ``target``."""
        members = self._members(target, exclude_target)
        sub = self.distances[np.ix_(members, members)]
        return members[int(np.argmin(sub.sum(axis=1)))]

    def _members(self, target: int | None, exclude_target: bool) -> list[int]:
        members = list(range(len(self.group)))
        if exclude_target and target is not None:
            if len(self.group) < 3:
                raise ValueError(f"exclude_target needs at least 3 clips; the group has {len(self.group)}")
            members.remove(target)
        return members

    def reference(self, kind: str, target: int | None = None, *, exclude_target: bool = False,
                  iterations: int = DBA_ITERATIONS) -> np.ndarray:
        """(n_medoid_frames, n_channels) median/average/DBA motion on the medoid's timeline.

        In Euler input units (rotations [deg] frame by frame on the medoid's branch, locations
        [scene units]). ``target`` matters only with ``exclude_target``.
        """
        values = self._reference_features(kind, target, exclude_target, iterations) * self._scale + self._offset
        return self._euler_units(values, self.group[self.medoid_for(target, exclude_target)])

    def _reference_features(self, kind: str, target, exclude_target: bool, iterations: int) -> np.ndarray:
        _check_choice("group input kind", kind, GROUP_KINDS)
        members = self._members(target, exclude_target)
        key = ("reference", kind, tuple(members), iterations if kind == "dba" else None)
        if key not in self._cache:
            sequences = [self._features[i] for i in members]
            medoid = members.index(self.medoid_for(target, exclude_target))
            if kind == "median":
                result = sequences[medoid]
            elif kind == "average":
                result = dtw.average_on_medoid(sequences, medoid_index=medoid, band=self.band)
            else:
                result = dtw.barycenter(sequences, iterations=iterations, band=self.band).average
            self._cache[key] = np.asarray(result, dtype=np.float64)
        return self._cache[key]

    def path_to(self, target: int, kind: str = "median", *, exclude_target: bool = False,
                iterations: int = DBA_ITERATIONS) -> np.ndarray:
        """(K, 2) DTW path from the ``kind`` reference's frames (column 0) to the target's (column 1)."""
        target = _check_target(self.group, target)
        reference = self._reference_features(kind, target, exclude_target, iterations)
        return dtw.dtw(reference, self._features[target], band=self.band)[1]

    def warped(self, kind: str, target: int, *, exclude_target: bool = False, iterations: int = DBA_ITERATIONS,
               representation: str = "euler", alignment: str = "closed") -> np.ndarray:
        """(n_target_frames, n_channels) the ``kind`` reference warped onto the target, all channels; cached.

        ``representation`` "euler": rotations [deg] frame by frame on the target's own Euler branch;
        "rotation_vector": each full Euler triple's columns hold the bone's rotation vector [deg]
        relative to :attr:`orientation`. Locations [scene units] either way. ``alignment``: how the
        reference is aligned to the target, one of :data:`ALIGNMENTS` (:meth:`warp_options`).
        """
        target = _check_target(self.group, target)
        _check_choice("representation", representation, REPRESENTATIONS)
        key = ("warped", kind, target, exclude_target, iterations if kind == "dba" else None, representation,
               alignment)
        if key not in self._cache:
            reference = self._reference_features(kind, target, exclude_target, iterations)
            self._cache[key] = self._warp(reference, self._features[target], self.group[target], representation,
                                          alignment)
        return self._cache[key]

    def warped_member(self, source: int, target: int, *, representation: str = "euler",
                      alignment: str = "closed") -> np.ndarray:
        """(n_target_frames, n_channels) member ``source`` itself warped onto member ``target``, as :meth:`warped`.

        A group of one clip's median, average and DBA are that clip: this is the reference of ``target``
        from the other member of a two-clip group, which :meth:`warped` cannot exclude ``target`` from.
        """
        source, target = _check_target(self.group, source), _check_target(self.group, target)
        _check_choice("representation", representation, REPRESENTATIONS)
        return self._warp(self._features[source], self._features[target], self.group[target], representation,
                          alignment)

    def forget(self, target: int) -> None:
        """Drop the cached references warped onto clip ``target`` (long groups: a caller done with a
        clip frees its (n_frames, n_channels) arrays; asking again recomputes them)."""
        for key in [key for key in self._cache if key[0] == "warped" and key[2] == target]:
            del self._cache[key]

    def warp_options(self, alignment: str, reference_frames: int) -> dict:
        """The :func:`core.dtw.warp` options of an ``alignment`` (:data:`ALIGNMENTS`) of a reference of that
        many frames.

        ``"closed"``: the classic DTW, ends to ends (the paper's). ``"centred"``: each sequence less its
        own mean, so the performer's posture offset (which generation models apart, from the warm
        frames) does not bend the timing. ``"open"``: centred, and the clip may also begin and end up
        to :data:`OPEN_END_FRACTION` of the reference's frames inside it; :meth:`_warp` also extends a
        periodic reference by its own cycle (:func:`cycle_frames`), so a clip that begins earlier in
        the cycle than the reference finds its phase too.
        """
        _check_choice("alignment", alignment, ALIGNMENTS)
        skip = int(round(OPEN_END_FRACTION * (reference_frames - 1))) if alignment == "open" else 0
        return {"band": self.band, "skip": skip, "centred": alignment != "closed"}

    def _warp(self, reference: np.ndarray, features: np.ndarray, clip: Motion, representation: str,
              alignment: str) -> np.ndarray:
        """(n_clip_frames, n_channels) reference features DTW-warped onto ``clip``'s ``features``, in
        ``representation`` units on ``clip``'s own branch (see :meth:`warped`)."""
        options = self.warp_options(alignment, len(reference))
        if alignment == "open":
            reference, options["skip"] = _cyclic_extension(reference, options["skip"])
        on_clip = dtw.warp(reference, features, **options)
        values = np.asarray(on_clip, dtype=np.float64) * self._scale + self._offset
        convert = self._euler_units if representation == "euler" else self._rotation_vector_units
        return convert(values, clip)

    def features_of(self, clip: Motion) -> np.ndarray:
        """(n_frames, n_channels) DTW features of a clip outside the group, in this group's feature map.

        The orientation and the per-channel standardisation stay the group's own, so nothing of
        ``clip`` enters the references or their units (generation's held-out performer).
        """
        key = ("outside features", clip.name, clip.n_frames)
        if key not in self._cache:
            check_group([self.group[0], clip])
            self._cache[key] = (self._feature_values(clip) - self._offset) / self._scale
        return self._cache[key]

    def distances_to(self, clip: Motion) -> np.ndarray:
        """(n_clips,) DTW distances from a clip outside the group (:meth:`features_of`) to each member."""
        features = self.features_of(clip)
        return np.array([dtw.dtw_distance(features, member, band=self.band) for member in self._features])

    def warped_onto(self, kind: str, clip: Motion, *, iterations: int = DBA_ITERATIONS,
                    representation: str = "euler", alignment: str = "closed") -> np.ndarray:
        """(n_clip_frames, n_channels) the whole group's ``kind`` reference warped onto a clip outside it.

        The reference (medoid, average or DBA of every member) is aligned by DTW to ``clip``'s
        features (:meth:`features_of`) and written in ``representation`` as :meth:`warped` does,
        on ``clip``'s own Euler branch, aligned as ``alignment`` says. Cached per clip name and frame count.
        """
        _check_choice("representation", representation, REPRESENTATIONS)
        key = ("warped onto", kind, clip.name, clip.n_frames, iterations if kind == "dba" else None, representation,
               alignment)
        if key not in self._cache:
            reference = self._reference_features(kind, None, False, iterations)
            self._cache[key] = self._warp(reference, self.features_of(clip), clip, representation, alignment)
        return self._cache[key]

    def input_onto(self, kind: str, clip: Motion, *, normalize: str = "none", exclude_root: bool = False,
                   channels=None, iterations: int = DBA_ITERATIONS, representation: str = "euler",
                   alignment: str = "closed") -> np.ndarray:
        """(n_clip_frames, n_inputs) the ``kind`` input of a clip outside the group (options as :meth:`input_for`)."""
        _check_choice("group input kind", kind, GROUP_KINDS)
        _check_choice("normalization", normalize, NORMALIZATIONS)
        columns = _columns(clip, channels, exclude_root)
        warped = self.warped_onto(kind, clip, iterations=iterations, representation=representation,
                                  alignment=alignment)
        return _normalized(warped[:, columns], normalize)

    def input_for(self, kind: str, target: int, *, normalize: str = "none", exclude_root: bool = False,
                  channels=None, exclude_target: bool = False, iterations: int = DBA_ITERATIONS,
                  representation: str = "euler", alignment: str = "closed") -> np.ndarray:
        """(n_target_frames, n_inputs) input of any kind of :data:`INPUT_KINDS` for ``target``.

        ``channels`` (column indices, e.g. a body-part block's) and ``exclude_root`` select the
        columns of the median/average/dba inputs; the one- and zero-channel kinds ignore them,
        and ``representation`` and ``alignment`` (see :meth:`warped`).
        """
        _check_choice("input kind", kind, INPUT_KINDS)
        _check_choice("normalization", normalize, NORMALIZATIONS)
        target = _check_target(self.group, target)
        if kind not in GROUP_KINDS:
            return make_input(kind, self.group, target, normalize=normalize)
        columns = _columns(self.group[target], channels, exclude_root)
        warped = self.warped(kind, target, exclude_target=exclude_target, iterations=iterations,
                             representation=representation, alignment=alignment)
        return _normalized(warped[:, columns], normalize)

    def aligned_input(self, kind: str, target: int, *, exclude_target: bool = False,
                      normalize: str = "none", alignment: str = "closed") -> np.ndarray:
        """(n_target_frames, n_inputs) a ``phase`` or ``principal`` input of a member (see :meth:`aligned_input_onto`).

        With ``exclude_target`` the reference is the other members' (leave-one-out); the principal
        components are always the whole group's, so every member's input has the same columns.
        """
        _check_choice("normalization", normalize, NORMALIZATIONS)
        target = _check_target(self.group, target)
        key = ("aligned", kind, target, exclude_target, alignment)
        if key not in self._cache:  # once per member, not per block
            self._cache[key] = self._aligned(kind, tuple(self._members(target, exclude_target)), self._features[target],
                                             alignment)
        return _normalized(self._cache[key], normalize)

    def aligned_input_onto(self, kind: str, clip: Motion, *, normalize: str = "none",
                           alignment: str = "closed") -> np.ndarray:
        """(n_clip_frames, n_inputs) a ``phase`` or ``principal`` input of a clip outside the group.

        ``"phase"``: three channels, the clip's progress tau in [0, 1] along the group's average
        (the mean reference frame its DTW path matches to each frame, over the reference's length)
        and ``sin``, ``cos`` of ``2 pi cycles tau``, ``cycles`` the number of cycles of a sine fitted
        to the reference's first principal component (non-root rotations; :func:`fit_sine`).
        ``"principal"``: the group's average warped onto the clip, projected onto the top ``k``
        principal components of the members' poses warped onto the medoid's timeline (DTW feature
        units), ``k`` the fewest explaining :data:`PRINCIPAL_VARIANCE` of their variance, at most
        :data:`PRINCIPAL_MAX`. Only the clip's DTW timing enters; reference, cycles, components and
        ``k`` are the group's. ``alignment`` as in :meth:`warped`.
        """
        _check_choice("normalization", normalize, NORMALIZATIONS)
        key = ("aligned onto", kind, clip.name, clip.n_frames, alignment)
        if key not in self._cache:
            self._cache[key] = self._aligned(kind, tuple(range(len(self.group))), self.features_of(clip), alignment)
        return _normalized(self._cache[key], normalize)

    def _aligned(self, kind: str, members: tuple, features: np.ndarray, alignment: str) -> np.ndarray:
        """(n_frames, n_inputs) the unnormalised ``kind`` input of ``features`` from the references of ``members``."""
        _check_choice("aligned input kind", kind, ("phase", "principal"))
        target, exclude = self._left_out(members)
        reference = self._reference_features("average", target, exclude, DBA_ITERATIONS)
        options = self.warp_options(alignment, len(reference))
        path = dtw.warp_path(reference, features, **options)
        if kind == "phase":
            sums = np.bincount(path[:, 1], weights=path[:, 0], minlength=features.shape[0])
            tau = sums / np.bincount(path[:, 1], minlength=features.shape[0]) / max(reference.shape[0] - 1, 1)
            angle = 2.0 * np.pi * self._cycles(members, reference) * tau
            u = np.column_stack([tau, np.sin(angle), np.cos(angle)])
        else:
            mean, components = self._components(tuple(range(len(self.group))))  # one k for every member
            u = (dtw.warp(reference, features, **options) - mean) @ components
        return u

    def _left_out(self, members: tuple) -> tuple[int | None, bool]:
        """(the member left out of ``members`` or None, whether one is)."""
        target = next((k for k in range(len(self.group)) if k not in members), None)
        return target, target is not None

    def _cycles(self, members: tuple, reference: np.ndarray) -> float:
        """Cycles over the reference of a sine fitted to its first principal component (non-root rotations)."""
        key = ("cycles", members)
        if key not in self._cache:
            keep = self._rotations & ~self.group[0].root_mask
            centred = reference[:, keep] - reference[:, keep].mean(axis=0)
            left, singular, _ = np.linalg.svd(centred, full_matrices=False)
            self._cache[key] = fit_sine(left[:, 0] * singular[0]).cycles
        return self._cache[key]

    def _components(self, members: tuple) -> tuple[np.ndarray, np.ndarray]:
        """(mean (n_channels,), components (n_channels, k)) of the members' features warped onto their medoid."""
        key = ("components", members)
        if key not in self._cache:
            medoid = self._features[self.medoid_for(*self._left_out(members))]
            pooled = np.concatenate([dtw.warp(self._features[k], medoid, band=self.band) for k in members])
            mean = pooled.mean(axis=0)
            _, singular, right = np.linalg.svd(pooled - mean, full_matrices=False)
            explained = np.cumsum(singular ** 2) / max(float(np.sum(singular ** 2)), 1e-300)
            k = min(int(np.searchsorted(explained, PRINCIPAL_VARIANCE)) + 1, PRINCIPAL_MAX, right.shape[0])
            self._cache[key] = mean, right[:k].T
        return self._cache[key]

    def median(self, target: int, *, normalize: str = "none", exclude_root: bool = False, channels=None,
               exclude_target: bool = False) -> np.ndarray:
        """The median-motion input: :meth:`input_for` with kind "median"."""
        return self.input_for("median", target, normalize=normalize, exclude_root=exclude_root,
                              channels=channels, exclude_target=exclude_target)

    def average(self, target: int, *, normalize: str = "none", exclude_root: bool = False, channels=None,
                exclude_target: bool = False) -> np.ndarray:
        """The average-motion input: :meth:`input_for` with kind "average"."""
        return self.input_for("average", target, normalize=normalize, exclude_root=exclude_root,
                              channels=channels, exclude_target=exclude_target)

    def dba(self, target: int, *, iterations: int = DBA_ITERATIONS, normalize: str = "none", exclude_root: bool = False,
            channels=None, exclude_target: bool = False) -> np.ndarray:
        """The DBA-barycenter input: :meth:`input_for` with kind "dba"."""
        return self.input_for("dba", target, normalize=normalize, exclude_root=exclude_root,
                              channels=channels, exclude_target=exclude_target, iterations=iterations)


def median(group: Sequence[Motion], target: int, *, band: int | None = None, normalize: str = "none",
           exclude_root: bool = False, channels=None, exclude_target: bool = False,
           features: str = "rotation_vector", representation: str = "euler") -> np.ndarray:
    """Median-motion input (paper 3.2.1): the group's DTW medoid warped onto the target.

    Parameters
    ----------
    group : sequence of Motion
        At least two clips of one action with the same channels.
    target : int
        Index of the clip to identify.
    band : int, optional
        Sakoe-Chiba radius [frames] for the DTW.
    normalize : {"none", "max", "standard"}
        "none" (the paper), per-channel scaling to max |u| = 1, or per-channel zero mean and
        unit standard deviation (constant channels become 0).
    exclude_root : bool
        Drop the root bone's channels from the input (the paper's future work).
    channels : array_like of int or bool, optional
        Column subset of the input (e.g. a body-part block); DTW still uses the full pose.
    exclude_target : bool
        Leave-one-out: the medoid of the other clips. Default False is the paper's definition,
        under which the medoid's own input is the medoid itself.
    features : {"rotation_vector", "standard", "degrees"}
        DTW features, see :class:`GroupAlignment`.
    representation : {"euler", "rotation_vector"}
        Rotations of the result, see :meth:`GroupAlignment.warped`.

    Returns
    -------
    (n_frames_target, n_inputs) float64 array
        Rotations [deg] (frame by frame on the target's Euler branch, or rotation vectors),
        locations [scene units].
        Call :class:`GroupAlignment` directly to share the DTW work between calls.
    """
    return GroupAlignment(group, band=band, features=features).input_for(
        "median", target, normalize=normalize, exclude_root=exclude_root, channels=channels,
        exclude_target=exclude_target, representation=representation)


def average(group: Sequence[Motion], target: int, *, band: int | None = None, normalize: str = "none",
            exclude_root: bool = False, channels=None, exclude_target: bool = False,
            features: str = "rotation_vector", representation: str = "euler") -> np.ndarray:
    """Average-motion input (paper 3.2.2): every clip warped onto the medoid's timeline, averaged
    frame by frame, then warped onto the target. Parameters and result as :func:`median`."""
    return GroupAlignment(group, band=band, features=features).input_for(
        "average", target, normalize=normalize, exclude_root=exclude_root, channels=channels,
        exclude_target=exclude_target, representation=representation)


def dba(group: Sequence[Motion], target: int, *, iterations: int = DBA_ITERATIONS, band: int | None = None,
        normalize: str = "none", exclude_root: bool = False, channels=None, exclude_target: bool = False,
        features: str = "rotation_vector", representation: str = "euler") -> np.ndarray:
    """DBA-barycenter input (Petitjean 2011, started from the medoid, ``iterations`` rounds),
    warped onto the target. Parameters and result as :func:`median`."""
    return GroupAlignment(group, band=band, features=features).input_for(
        "dba", target, normalize=normalize, exclude_root=exclude_root, channels=channels,
        exclude_target=exclude_target, iterations=iterations, representation=representation)


def pose_distance(group: Sequence[Motion], target: int, *, normalize: str = "none") -> np.ndarray:
    """Pose-distance input (paper 3.2.3): the target's own :func:`core.kinematics.pose_distance`.

    Returns
    -------
    (n_frames_target, 1) float64 array
        In [0, 1] with maximum 1 ("none" and "max"), or standardised ("standard").

    Raises
    ------
    ValueError
        If the target clip has no skeleton.
    """
    _check_choice("normalization", normalize, NORMALIZATIONS)
    group = check_group(group)
    clip = group[_check_target(group, target)]
    return _normalized(kinematics.pose_distance(clip)[:, None], normalize)


def block_pose_distance(clip: Motion, channels, *, normalize: str = "none") -> np.ndarray:
    """Pose distance (paper 3.2.3) of one body-part block, in the block's own frame.

    Parameters
    ----------
    clip : Motion
        A clip with a skeleton.
    channels : (n_block_channels,) int array
        The block's channel columns; its bones are the bones of these channels.
    normalize : {"none", "max", "standard"}

    Returns
    -------
    (n_frames, 1) float64 array
        Per frame the norm, over the heads of the block's bones and of their children, of their
        difference from the first frame's; positions relative to the head of the block's base (the
        parent of its topmost bone, or the root) and in its rotating frame, so only the block's own
        rotations move it (the torso's block, based on the root, is the paper's whole-body
        measure). Max 1, all zeros for a still block.
    """
    _check_choice("normalization", normalize, NORMALIZATIONS)
    if clip.skeleton is None:
        raise ValueError(f"clip '{clip.name}' has no skeleton; the block pose distance needs one")
    skeleton = clip.skeleton
    names = list(skeleton.bone_names)
    bones = np.array(sorted({names.index(clip.channels[c].bone) for c in np.asarray(channels, dtype=np.intp)}))
    moved = np.flatnonzero(np.isin(skeleton.parents, bones) | np.isin(np.arange(len(names)), bones))
    base = _block_base(skeleton.parents, bones)
    heads, frames = kinematics.bone_transforms(clip)
    offsets = heads[:, moved] - heads[:, base:base + 1]
    local = np.einsum("tji,tbj->tbi", frames[:, base], offsets)  # into the base bone's frame: R^T (p - p_base)
    distance = np.linalg.norm((local - local[0]).reshape(clip.n_frames, -1), axis=1)
    peak = distance.max(initial=0.0)
    if peak <= 1e-9 * max(np.abs(local).max(initial=0.0), 1.0):
        return np.zeros((clip.n_frames, 1))
    return _normalized((distance / peak)[:, None], normalize)


def _block_base(parents: np.ndarray, bones: np.ndarray) -> int:
    """The bone a block hangs from: the parent of its topmost bone (the root for a block holding it)."""
    depth = np.zeros(parents.size, dtype=np.intp)
    for bone, parent in enumerate(parents):  # parents come before children in a Skeleton
        depth[bone] = 0 if parent < 0 else depth[parent] + 1
    top = int(bones[np.argmin(depth[bones])])
    return top if parents[top] < 0 else int(parents[top])


@dataclass(frozen=True)
class SineFit:
    """A sine fitted to a 1-D signal: ``amplitude * sin(2 pi frequency t + phase) + offset``, t [frames]."""

    frequency: float  # [cycles / frame]
    phase: float  # [rad]
    amplitude: float
    offset: float
    n_frames: int

    @property
    def period(self) -> float:
        """[frames]"""
        return 1.0 / self.frequency

    @property
    def cycles(self) -> float:
        """Number of cycles over the clip."""
        return self.frequency * self.n_frames


def _sine_least_squares(signal: np.ndarray, frequency: float) -> tuple[np.ndarray, float]:
    """Coefficients (a, b, c) of a sin + b cos + c at ``frequency`` and the residual sum of squares."""
    angle = 2.0 * np.pi * frequency * np.arange(signal.size)
    design = np.column_stack([np.sin(angle), np.cos(angle), np.ones(signal.size)])
    coefficients = np.linalg.lstsq(design, signal, rcond=None)[0]
    residual = signal - design @ coefficients
    return coefficients, float(residual @ residual)


def cycle_frames(values) -> int | None:
    """The period [frames] of a periodic motion, or None for a one-way one.

    Parameters
    ----------
    values : (n_frames, n_channels) array_like
        E.g. a reference's DTW features.

    Returns
    -------
    int or None
        The lag of the peak of the first lobe above :data:`PERIODIC_CORRELATION`, after it first goes
        negative, of the summed autocorrelation of the top :data:`PERIODIC_COMPONENTS` principal
        components (each lag's products averaged over its overlap; one cycle, where the lobe of two
        cycles may be higher); None when there is no such lobe.
    """
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    if n < 8:
        return None
    left, singular, _ = np.linalg.svd(values - values.mean(axis=0), full_matrices=False)
    components = left[:, :PERIODIC_COMPONENTS] * singular[:PERIODIC_COMPONENTS]
    spectrum = np.fft.rfft(components, n=2 * n, axis=0)  # zero-padded: linear, not circular, correlation
    lags = n // 2
    correlation = np.fft.irfft(np.abs(spectrum) ** 2, n=2 * n, axis=0)[:lags].sum(axis=1)
    correlation /= np.arange(n, n - lags, -1)
    if correlation[0] <= 0:
        return None
    correlation /= correlation[0]
    negative = np.flatnonzero(correlation < 0)
    if negative.size == 0:
        return None
    above = correlation[negative[0]:] > PERIODIC_CORRELATION
    if not above.any():
        return None
    start = negative[0] + int(np.argmax(above))  # the first lobe above the threshold: one cycle, not two
    below = np.flatnonzero(correlation[start:] <= PERIODIC_CORRELATION)
    stop = start + (int(below[0]) if below.size else lags - start)
    return int(start + np.argmax(correlation[start:stop]))


def _cyclic_extension(reference: np.ndarray, skip: int) -> tuple[np.ndarray, int]:
    """(reference with ``pad`` frames one cycle on at each end, skip + pad): a periodic reference lengthened by
    its own cycle (:func:`cycle_frames`; ``pad = min(skip, period)``), unchanged when it is not periodic."""
    period = cycle_frames(reference)
    if period is None or skip == 0:
        return reference, skip
    pad = min(skip, period)
    n = len(reference)
    extended = np.concatenate([reference[period - pad:period], reference, reference[n - period:n - period + pad]])
    return extended, skip + pad


def fit_sine(signal, *, min_cycles: float = 0.5, min_period: float = 4.0) -> SineFit:
    """Fit a sine's frequency, phase, amplitude and offset to a 1-D signal.

    Parameters
    ----------
    signal : (n_frames,) array_like
    min_cycles : float
        Fewest cycles over the clip considered (0.5: half a cycle fits a one-way movement).
    min_period : float [frames]
        Shortest period considered.

    Returns
    -------
    SineFit

    Notes
    -----
    The dominant frequency is the peak of the zero-padded (8x) periodogram of the mean-removed
    signal within [min_cycles / n, 1 / min_period] cycles per frame; it is refined by a bounded
    scalar search, within one FFT bin, minimising the least-squares residual of
    ``a sin(2 pi f t) + b cos(2 pi f t) + c``; phase = atan2(b, a). A non-periodic signal gets
    the half-to-one-cycle sine that follows its overall course. A constant or very short
    (< 8 frames) signal gets one cycle over the clip, phase 0.
    """
    signal = np.asarray(signal, dtype=np.float64).ravel()
    n = signal.size
    centred = signal - signal.mean() if n else signal
    low, high = min_cycles / max(n, 1), 1.0 / min_period
    if n < 8 or low >= high or np.abs(centred).max() <= 1e-12 * max(np.abs(signal).max(), 1.0):
        return SineFit(1.0 / max(n, 1), 0.0, 1.0, 0.0, n)
    padded = 8 * n
    frequencies = np.fft.rfftfreq(padded)
    power = np.abs(np.fft.rfft(centred, padded)) ** 2
    allowed = (frequencies >= low) & (frequencies <= high)
    peak = frequencies[allowed][np.argmax(power[allowed])]
    search = minimize_scalar(lambda f: _sine_least_squares(signal, f)[1], method="bounded",
                             bounds=(max(low, peak - 1.0 / n), min(high, peak + 1.0 / n)),
                             options={"xatol": 1e-7})
    frequency = float(search.x)
    (a, b, c), _ = _sine_least_squares(signal, frequency)
    return SineFit(frequency, float(np.arctan2(b, a)), float(np.hypot(a, b)), float(c), n)


def _principal_component(clip: Motion) -> np.ndarray:
    """(n_frames,) first principal component of the clip's non-root rotations [deg], centred.

    The root's channels are left out (a walk's travel and heading are no oscillation) unless
    they are all there is. Channels are not standardised: near-still channels (fingers, a few
    degrees of jitter) must not weigh like the legs.
    """
    values = _input_units(clip)
    keep = clip.rotation_mask & ~clip.root_mask
    values = values[:, keep] if keep.any() else values
    centred = values - values.mean(axis=0)
    if np.abs(centred).max() <= 1e-12 * max(np.abs(values).max(), 1.0):
        return np.zeros(clip.n_frames)
    left, singular, _ = np.linalg.svd(centred, full_matrices=False)
    return left[:, 0] * singular[0]


def sine(group: Sequence[Motion], target: int, *, normalize: str = "none") -> np.ndarray:
    """Sine input (the paper's baseline, 3.2.4), period and number of cycles fitted to the target.

    Returns
    -------
    (n_frames_target, 1) float64 array
        ``sin(2 pi f t + phase)``, amplitude 1 (the paper normalises to max 1), t [frames].

    Notes
    -----
    :func:`fit_sine` applied to the first principal component of the target's unwrapped
    non-root rotation channels in degrees: its dominant period (FFT, refined by least squares)
    and phase. No skeleton is needed.
    """
    _check_choice("normalization", normalize, NORMALIZATIONS)
    group = check_group(group)
    clip = group[_check_target(group, target)]
    fit = fit_sine(_principal_component(clip))
    u = np.sin(2.0 * np.pi * fit.frequency * np.arange(clip.n_frames) + fit.phase)
    return _normalized(u[:, None], normalize)


def zero(group: Sequence[Motion], target: int) -> np.ndarray:
    """No input (Motion Texture, Li et al. 2002: B = D = 0): an (n_frames_target, 0) array."""
    group = check_group(group)
    return np.zeros((group[_check_target(group, target)].n_frames, 0))


def make_input(kind: str, group: Sequence[Motion], target: int, **options) -> np.ndarray:
    """The input of ``kind`` (one of :data:`INPUT_KINDS`) for ``group[target]``.

    Options known to some kind but not to this one are dropped (``band`` means nothing to
    a sine), so one set of options can be passed for every kind; unknown names raise.
    """
    _check_choice("input kind", kind, INPUT_KINDS)
    unknown = sorted(set(options) - _ALL_OPTIONS)
    if unknown:
        raise ValueError(f"unknown input option(s) {unknown}; known: {sorted(_ALL_OPTIONS)}")
    relevant = {name: value for name, value in options.items() if name in _OPTIONS[kind]}
    generator = {"median": median, "average": average, "dba": dba, "pose_distance": pose_distance,
                 "sine": sine, "zero": zero}[kind]
    return generator(group, target, **relevant)
