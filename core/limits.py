"""Bounds the core works within: the largest value magnitude, and the DTW band of long clips."""

from __future__ import annotations

import numpy as np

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
