"""Keyframe reduction: few linear keys whose interpolation stays within a tolerance of every frame.

Results are sampled on every frame; most of their curves are smooth or constant, so a handful of
linear keys draws them within a fraction of a degree. The keys are chosen by the Ramer-Douglas-Peucker
rule (split a segment at its worst frame until every frame is within the tolerance), run on all
curves at once one level at a time. Values are compared as Blender stores them, in float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_LEVELS = 64  # splits per segment before its remaining frames are all kept (never reached on mocap)


@dataclass(frozen=True)
class Reduction:
    """Which frames of each curve keep a key, and how far the linear keys are from the values.

    ``keep`` and ``deviation`` are (n_frames, n_curves); ``keep`` is True on the first and last
    frame of every curve; ``deviation`` is |linear interpolation of the kept keys - value| in
    the curves' own units, at most the curve's tolerance.
    """

    keep: np.ndarray
    deviation: np.ndarray

    @property
    def n_kept(self) -> int:
        return int(self.keep.sum())

    @property
    def n_keys(self) -> int:
        """Keys without reduction: one per frame and curve."""
        return int(self.keep.size)

    def kept_frames(self, curve: int) -> np.ndarray:
        """(n_kept,) int indices of the frames of ``curve`` that keep a key, ascending."""
        return np.flatnonzero(self.keep[:, curve])


def reduce_keys(values, tolerances) -> Reduction:
    """The frames whose keys draw each curve within its tolerance by linear interpolation.

    Parameters
    ----------
    values : (n_frames, n_curves) array_like
        One column per curve, one row per frame; finite.
    tolerances : (n_curves,) array_like or float
        Largest allowed |interpolated - value| per curve, in the curve's units; >= 0. With 0 only
        keys that the interpolation of their neighbours repeats exactly (constant and straight runs)
        are dropped.

    Returns
    -------
    Reduction

    Raises
    ------
    ValueError
        ``values`` not 2-D, empty or not finite; a tolerance negative, not finite or of the wrong length.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[0] == 0:
        raise ValueError(f"keyframe values have shape {values.shape}, expected (n_frames >= 1, n_curves)")
    if not np.isfinite(values).all():
        frame, curve = np.argwhere(~np.isfinite(values))[0]
        raise ValueError(f"keyframe values: curve {curve} is {values[frame, curve]} at frame index {frame}")
    n_frames, n_curves = values.shape
    tolerances = np.broadcast_to(np.asarray(tolerances, dtype=np.float64), (n_curves,)) \
        if np.ndim(tolerances) == 0 else np.asarray(tolerances, dtype=np.float64)
    if tolerances.shape != (n_curves,) or not (np.isfinite(tolerances).all() and (tolerances >= 0).all()):
        raise ValueError(f"keyframe tolerances must be {n_curves} finite numbers >= 0, got {tolerances!r}")
    stored = values.astype(np.float32).astype(np.float64)  # what a key holds, and what every key would draw
    curves = stored.T.copy()  # curve-major: each curve's frames are contiguous
    keep = np.zeros((n_curves, n_frames), dtype=bool)
    keep[:, 0] = keep[:, -1] = True
    # the interpolation's own rounding is no deviation: a straight run keeps its ends only, whatever the tolerance
    limits = tolerances + 16 * np.finfo(np.float64).eps * np.abs(curves).max(axis=1)
    active = np.arange(n_curves)  # curves with a segment beyond its tolerance at the last level
    for _ in range(MAX_LEVELS):
        part = keep[active]
        deviation = np.abs(_interpolated(curves[active], part) - curves[active])
        strays = _split_worst(part, deviation, limits[active])
        keep[active] = part
        active = active[strays]
        if active.size == 0:
            break
    else:  # the few curves still apart: every frame keeps its key
        keep[active] = True
    deviation = np.abs(_interpolated(curves, keep) - curves)
    return Reduction(keep.T.copy(), deviation.T.copy())


def interpolate(values, keep) -> np.ndarray:
    """(n_frames, n_curves) the linear interpolation of ``values`` (float32 keys) through the ``keep`` frames.

    ``keep`` (n_frames, n_curves) bool, True on the first and last frame of every curve.
    """
    stored = np.asarray(values, dtype=np.float64).astype(np.float32).astype(np.float64)
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != stored.shape or not (keep[0].all() and keep[-1].all()):
        raise ValueError(f"keep must be a {stored.shape} mask with the first and last frame of every curve kept")
    return _interpolated(stored.T, keep.T).T


def _interpolated(curves: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(n_curves, n_frames) each curve drawn linearly between its kept frames."""
    n_frames = curves.shape[1]
    frames = np.arange(n_frames)
    previous = np.maximum.accumulate(np.where(keep, frames, 0), axis=1)
    following = np.minimum.accumulate(np.where(keep, frames, n_frames - 1)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(curves.shape[0])[:, None]
    start, end = curves[rows, previous], curves[rows, following]
    span = np.maximum(following - previous, 1)
    return start + (end - start) * ((frames - previous) / span)


def _split_worst(keep: np.ndarray, deviation: np.ndarray, tolerances: np.ndarray) -> np.ndarray:
    """Keep the worst frame of every segment that strays beyond its curve's tolerance (in place).

    Returns (n_curves,) bool: which curves had such a segment. Segments run from one kept frame
    to the next; in the flattened curve-major mask every kept frame opens one, so
    ``np.maximum.reduceat`` gives each segment's largest deviation.
    """
    n_curves, n_frames = keep.shape
    flat_keep, flat_deviation = keep.ravel(), deviation.ravel()
    starts = np.flatnonzero(flat_keep)
    segment = np.cumsum(flat_keep) - 1
    worst = np.maximum.reduceat(flat_deviation, starts)[segment]
    limit = np.repeat(tolerances, n_frames)
    candidates = np.flatnonzero((flat_deviation == worst) & (worst > limit))
    strays = np.zeros(n_curves, dtype=bool)
    if candidates.size == 0:
        return strays
    first = np.ones(candidates.size, dtype=bool)  # candidates ascend, so a segment's first is where it changes
    first[1:] = segment[candidates[1:]] != segment[candidates[:-1]]
    flat_keep[candidates[first]] = True  # ravel() of the C-contiguous mask is a view: this writes into keep
    strays[candidates[first] // n_frames] = True
    return strays


# ---------------------------------------------------------------------------------------------
# A pose's curves: rotations within an angle, locations within a length


@dataclass(frozen=True)
class KeyReport:
    """What reducing the keys of one or more results kept, and what it cost in rotation and location.

    ``rotation_rms_change_deg`` is the per-frame RMS over rotation curves of the change, averaged over
    frames: the same measure as the per-frame rotation RMSE of the results, so it says how much the
    reduction can move a result's error.
    """

    tolerance_deg: float
    n_kept: int  # keys written
    n_keys: int  # keys without reduction (one per frame and curve)
    n_frames: int  # frames over which rotation_rms_change_deg is averaged
    rotation_rms_change_deg: float
    largest_rotation_change_deg: float
    largest_location_change: float  # [scene units]

    @property
    def kept_share(self) -> float:
        return self.n_kept / self.n_keys if self.n_keys else 1.0

    def describe(self) -> str:
        """One phrase for a report line."""
        return (f"keys reduced to {100 * self.kept_share:.0f} % within {self.tolerance_deg:g}° (rotation RMSE "
                f"change {self.rotation_rms_change_deg:.3f}°, largest {self.largest_rotation_change_deg:.3f}° "
                f"per channel, location {self.largest_location_change:.3g})")

    def as_dict(self) -> dict:
        return {"tolerance_deg": round(float(self.tolerance_deg), 6),  # a panel's float32 0.1, not 0.100000001
                "kept_keys": self.n_kept, "keys_without_reduction": self.n_keys, "kept_share": float(self.kept_share),
                "rotation_rms_change_deg": float(self.rotation_rms_change_deg),
                "largest_rotation_change_deg": float(self.largest_rotation_change_deg),
                "largest_location_change": float(self.largest_location_change)}

    @classmethod
    def from_dict(cls, entry: dict, n_frames: int) -> "KeyReport":
        return cls(float(entry["tolerance_deg"]), int(entry["kept_keys"]), int(entry["keys_without_reduction"]),
                   int(n_frames), float(entry["rotation_rms_change_deg"]),
                   float(entry["largest_rotation_change_deg"]), float(entry["largest_location_change"]))


def reduce_pose(values, angle_per_unit, *, tolerance_deg: float, location_tolerance: float):
    """(Reduction, KeyReport) of a pose's curves: rotations within ``tolerance_deg``, locations within a length.

    Parameters
    ----------
    values : (n_frames, n_curves) array_like
        Rotation curves (Euler angles [rad], quaternion or axis-angle components) and location
        curves [scene units].
    angle_per_unit : (n_curves,) array_like
        For a rotation curve, the rotation angle [rad] one unit of it stands for (1 for Euler
        angles and axis-angle components, 2 for quaternion components, whose change of d turns
        the bone by about 2d); 0 marks a location curve.
    tolerance_deg : float [deg]
        Largest rotation change per curve; > 0.
    location_tolerance : float [scene units]
        Largest location change per curve; > 0.

    Raises
    ------
    ValueError
        A tolerance not positive and finite, or ``angle_per_unit`` negative or of the wrong length.
    """
    values = np.asarray(values, dtype=np.float64)
    scale = np.asarray(angle_per_unit, dtype=np.float64)
    for name, tolerance in (("tolerance_deg", tolerance_deg), ("location_tolerance", location_tolerance)):
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"keyframe reduction: {name} must be a positive number, got {tolerance!r}")
    if values.ndim != 2 or scale.shape != (values.shape[1],) or not (scale >= 0).all():
        raise ValueError(f"keyframe reduction: angle_per_unit must hold {values.shape[-1]} numbers >= 0, "
                         f"got shape {scale.shape}")
    rotation = scale > 0
    tolerances = np.where(rotation, np.radians(tolerance_deg) / np.where(rotation, scale, 1.0), location_tolerance)
    reduction = reduce_keys(values, tolerances)
    angles = np.degrees(reduction.deviation[:, rotation] * scale[rotation])
    n_frames = values.shape[0]
    per_frame = np.sqrt((angles ** 2).mean(axis=1)) if angles.size else np.zeros(n_frames)
    report = KeyReport(float(tolerance_deg), reduction.n_kept, reduction.n_keys, n_frames,
                       float(per_frame.mean()), float(angles.max(initial=0.0)),
                       float(reduction.deviation[:, ~rotation].max(initial=0.0)))
    return reduction, report


def combined(reports) -> KeyReport | None:
    """One KeyReport of several results (keys summed, changes at their largest, the RMS change
    averaged over all their frames); None for none."""
    reports = list(reports)
    if not reports:
        return None
    n_frames = sum(r.n_frames for r in reports)
    return KeyReport(max(r.tolerance_deg for r in reports), sum(r.n_kept for r in reports),
                     sum(r.n_keys for r in reports), n_frames,
                     sum(r.rotation_rms_change_deg * r.n_frames for r in reports) / max(n_frames, 1),
                     max(r.largest_rotation_change_deg for r in reports),
                     max(r.largest_location_change for r in reports))
