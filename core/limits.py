"""Bounds the core works within: the largest value magnitude, frame rates and clip lengths, and the
default DTW band of long clips."""

from __future__ import annotations

import math

import numpy as np

from .options import AUTO_BAND_FRAMES  # [frames] defined with the band option it is the default of

# [data units] Squared distances, Gram matrices and norms of values up to this size stay far from
# float64 overflow (1.8e308) even summed over millions of cells; motion data is many orders smaller.
MAX_MAGNITUDE = 1e100


def check_magnitude(values: np.ndarray, label: str, *, where=None) -> None:
    """ValueError naming ``label`` and the entry when a finite value exceeds MAX_MAGNITUDE.

    Parameters
    ----------
    values : float array, usually (n_frames, n_channels)
    label : str
        What the array is, for the message (``"clip 'walk'"``, ``"x"``).
    where : callable(frame, channel) -> str, optional
        Describes a cell of a 2-D array; default ``"frame F, channel C"`` (2-D) or the index.
    """
    if values.size == 0 or np.max(np.abs(values)) <= MAX_MAGNITUDE:
        return
    index = tuple(int(i) for i in np.argwhere(np.abs(values) > MAX_MAGNITUDE)[0])
    if values.ndim == 2:
        cell = where(*index) if where is not None else f"frame {index[0]}, channel {index[1]}"
    else:
        cell = f"index {index}"
    raise ValueError(f"{label} is {values[index]:.3g} at {cell}, beyond the supported magnitude "
                     f"{MAX_MAGNITUDE:.0e}: rescale the data")


# DTW of long clips: unconstrained up to AUTO_BAND_FRAMES, then a Sakoe-Chiba radius growing like
# sqrt(n) (AUTO_BAND_FRACTION of the length at the threshold), so the cells n * band grow as n^1.5.
AUTO_BAND_FRACTION = 0.1


def auto_band(n_frames: int) -> int | None:
    """The default DTW band [frames] for clips of up to ``n_frames``: None (unconstrained) or a radius.

    ``ceil(AUTO_BAND_FRACTION * sqrt(AUTO_BAND_FRAMES * n_frames))`` above ``AUTO_BAND_FRAMES``:
    200 frames at 2000, 283 at 4000, 400 at 8000, 566 at 16000. The band (dtaidistance
    ``window`` semantics) also allows the clips' length difference, so only the drift
    beyond a uniform time scaling is bounded. Its accuracy cost is measured by
    ``bench/scaling.py``.
    """
    if n_frames <= AUTO_BAND_FRAMES:
        return None
    return math.ceil(AUTO_BAND_FRACTION * math.sqrt(AUTO_BAND_FRAMES * n_frames))


def resolve_band(band, n_frames: int) -> int | None:
    """``band`` as DTW takes it: "auto" -> :func:`auto_band` of ``n_frames``; None or a radius unchanged."""
    return auto_band(n_frames) if band == "auto" else band


# [Hz] Frame rates of motion capture and animation: 24 to 480 in practice. Outside, a rate is a unit
# mistake (a frame time in ms, 1e-7 s) that would make clips of absurd lengths in seconds.
MIN_FPS, MAX_FPS = 1.0, 1000.0

# [frames] The longest clip the core makes: 1e6 frames (2.3 hours at 120 fps, about 0.75 GB for 93 channels).
# Generation modes are checked against it before any work, so a factor like 1e12 is refused at once
# instead of asking for petabytes.
MAX_FRAMES = 1_000_000


def check_fps(fps, what: str) -> float:
    """``fps`` [Hz] as a float when within [MIN_FPS, MAX_FPS]; ValueError naming ``what`` otherwise.

    ``what`` names where the rate comes from (``"--amc-fps"``, ``"BVH file 'a.bvh', line 30"``).
    """
    if not (isinstance(fps, (int, float)) and not isinstance(fps, bool) and MIN_FPS <= fps <= MAX_FPS):
        raise ValueError(f"{what}: frame rate {fps:g} fps is outside {MIN_FPS:g}-{MAX_FPS:g} fps"
                         if isinstance(fps, (int, float)) else f"{what}: frame rate {fps!r} is not a number")
    return float(fps)


def check_frames(n_frames, what: str) -> None:
    """ValueError naming ``what`` when a clip of ``n_frames`` [frames] would exceed MAX_FRAMES (NaN too)."""
    if not n_frames <= MAX_FRAMES:
        raise ValueError(f"{what} would make {n_frames:.4g} frames, more than the limit of {MAX_FRAMES:,} frames")
