"""Reconstruction errors: per-frame rotation RMSE and geodesic angle [deg], root position error, MATLAB-style fit %."""

from __future__ import annotations

import numpy as np

from .limits import check_magnitude
from .motion import LOCATION, Motion
from .rotations import EulerLayout, geodesic_angle


def _check_pair(original: Motion, reconstruction: Motion) -> None:
    """Same channels in the same order and the same number of frames, else ValueError naming the clip."""
    for clip in (original, reconstruction):
        if not isinstance(clip, Motion):
            raise ValueError(f"{clip!r} is not a Motion")
    if reconstruction.channels != original.channels:
        known = set(original.channels)
        odd = next((c for c in reconstruction.channels if c not in known), None)
        what = (f"has channel {odd} that clip '{original.name}' lacks" if odd is not None
                else f"does not have the channels of clip '{original.name}' in the same order")
        raise ValueError(f"clip '{reconstruction.name}' {what}")
    if reconstruction.n_frames != original.n_frames:
        raise ValueError(f"clip '{reconstruction.name}' has {reconstruction.n_frames} frames, "
                         f"clip '{original.name}' {original.n_frames}")


def wrap_degrees(angles) -> np.ndarray:
    """Angles [deg] wrapped to [-180, 180)."""
    return np.mod(np.asarray(angles, dtype=np.float64) + 180.0, 360.0) - 180.0


def rotation_rmse_per_frame(original: Motion, reconstruction: Motion) -> np.ndarray:
    """Per-frame RMSE over all rotation channels, as in the paper's Figs. 5-6.

    Parameters
    ----------
    original, reconstruction : Motion
        Same channels (rotations in radians) and frame count.

    Returns
    -------
    (n_frames,) float64 array [deg]
        ``sqrt(mean_c wrap(rec[t, c] - orig[t, c])**2)``, differences wrapped to [-180, 180)
        so that 359 deg against 1 deg is a 2 deg error.

    Raises
    ------
    ValueError
        Different channels or frame counts, or no rotation channels (naming the clip).
    """
    _check_pair(original, reconstruction)
    rotations = original.rotation_mask
    if not rotations.any():
        raise ValueError(f"clip '{original.name}' has no rotation channels")
    difference = np.rad2deg(reconstruction.values[:, rotations] - original.values[:, rotations])
    return np.sqrt(np.mean(wrap_degrees(difference) ** 2, axis=1))


def _root_location_columns(motion: Motion) -> np.ndarray:
    """(3,) column of each root location component, -1 where the clip has none."""
    columns = np.full(3, -1, dtype=np.intp)
    root_mask = motion.root_mask
    for column, channel in enumerate(motion.channels):
        if root_mask[column] and channel.property == LOCATION and columns[channel.index] < 0:
            columns[channel.index] = column
    return columns


def root_position_error(original: Motion, reconstruction: Motion) -> np.ndarray:
    """Per-frame Euclidean error of the root location.

    Parameters
    ----------
    original, reconstruction : Motion
        Same channels and frame count.

    Returns
    -------
    (n_frames,) float64 array [scene units]
        Over the root location components the clips have (missing ones count as equal);
        all zeros if there are no root location channels.
    """
    _check_pair(original, reconstruction)
    columns = _root_location_columns(original)
    columns = columns[columns >= 0]
    difference = reconstruction.values[:, columns] - original.values[:, columns]
    return np.linalg.norm(difference, axis=1) if columns.size else np.zeros(original.n_frames)


def _as_channels(name: str, values) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[0] == 0:
        raise ValueError(f"{name} has shape {values.shape}, expected (n_frames, n_channels)")
    if not np.isfinite(values).all():
        raise ValueError(f"{name} contains NaN or inf")
    check_magnitude(values, name)
    return values


def fit_percent(y, y_hat) -> np.ndarray:
    """MATLAB's fit (normalised RMSE) per channel: ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)``.

    Parameters
    ----------
    y, y_hat : (n_frames, n_channels) or (n_frames,) array_like
        Measured and estimated outputs, same shape.

    Returns
    -------
    (n_channels,) float64 array [%]
        100 is a perfect fit, 0 is as good as the channel's mean, negative is worse.

    Notes
    -----
    A constant channel (``||y - mean(y)||`` at rounding level) has no variance to explain and
    the formula divides by zero; such a channel scores 100 if ``y_hat`` matches it to the same
    tolerance and 0 otherwise, so the result is never NaN or inf. :func:`mean_fit_percent`
    leaves constant channels out.
    """
    y, y_hat = _as_channels("y", y), _as_channels("y_hat", y_hat)
    if y.shape != y_hat.shape:
        raise ValueError(f"y has shape {y.shape}, y_hat {y_hat.shape}; expected equal shapes")
    error = np.linalg.norm(y - y_hat, axis=0)
    spread = np.linalg.norm(y - y.mean(axis=0), axis=0)
    tolerance = _tolerance(y)
    constant = spread <= tolerance
    safe_spread = np.where(constant, 1.0, spread)
    return np.where(constant, np.where(error <= tolerance, 100.0, 0.0), 100.0 * (1.0 - error / safe_spread))


def _tolerance(y: np.ndarray) -> np.ndarray:
    """(n_channels,) norm below which a channel's variation (or error) is rounding noise."""
    return 1e-12 * np.maximum(np.abs(y).max(axis=0), 1.0) * np.sqrt(y.shape[0])


def mean_fit_percent(y, y_hat) -> float:
    """Mean of :func:`fit_percent` over the channels that vary (all channels if none vary) [%]."""
    y_arr = _as_channels("y", y)
    fits = fit_percent(y_arr, y_hat)
    varying = np.linalg.norm(y_arr - y_arr.mean(axis=0), axis=0) > _tolerance(y_arr)
    return float(fits[varying].mean() if varying.any() else fits.mean())


def geodesic_rmse_per_frame(original: Motion, reconstruction: Motion) -> np.ndarray:
    """Per-frame RMS over bones of the geodesic angle between original and reconstructed rotations.

    Parameters
    ----------
    original, reconstruction : Motion
        Same channels (rotations in radians, Euler in each bone's skeleton order) and frame count.

    Returns
    -------
    (n_frames,) float64 array [deg]
        ``sqrt(mean_b angle(R_orig[t, b], R_rec[t, b])**2)`` over the bones with all three
        Euler channels. Branch-independent: equivalent Euler triples (other solution, whole
        turns, gimbal-lock splits) are 0 apart, unlike :func:`rotation_rmse_per_frame`.

    Raises
    ------
    ValueError
        Different channels or frame counts, or no bone with three rotation channels (naming the clip).
    """
    _check_pair(original, reconstruction)
    layout = EulerLayout.of(original)
    if not layout.n_bones:
        raise ValueError(f"clip '{original.name}' has no bone with all three rotation_euler channels")
    angles = geodesic_angle(layout.quaternions(original.values), layout.quaternions(reconstruction.values))
    return np.rad2deg(np.sqrt(np.mean(angles ** 2, axis=1)))
