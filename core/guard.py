"""Guard rails on generated motion: what a model writes must stay finite and near its source clips.

A model driven by a new input is an extrapolation. An unstable A (spectral radius above 1), or a
stable one with huge gains, turns any input into values that grow without bound; such a clip must be
refused in one line naming the mode, the frame and the bone, never written as a success. And a mode
whose clip would be longer than :data:`core.limits.MAX_FRAMES` is refused before any work.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .limits import check_frames
from .motion import LOCATION, Channel, Motion

# How far a generated channel may leave its source clips' envelope: ENVELOPE_FACTOR times the channel's
# half-range (at least the floor of its kind) around the range's middle, and for clips longer than the
# sources that much more in proportion (a walk extended by cycles travels on, a turning root winds on).
# A mode within its bounds (scale up to a few times, time and extend) stays far inside; an unstable
# model leaves it within a few dozen frames.
ENVELOPE_FACTOR = 10.0
ROTATION_FLOOR = 0.5 * np.pi  # [rad] half-range allowed to a rotation its sources hold still


def check_generated(values: np.ndarray, channels: Sequence[Channel], source_motions: Sequence[Motion],
                    mode: str) -> None:
    """ValueError when generated ``values`` are not finite or leave the sane envelope of the sources.

    Parameters
    ----------
    values : (n_frames, n_channels) float array
        The generated clip: locations [scene units], rotations [rad].
    channels : sequence of Channel, (n_channels,)
    source_motions : sequence of Motion
        The clips the model was made from (or any with its channels); channels none of them has
        are only checked for being finite.
    mode : str
        The generation mode as the user named it (``"time 2"``), for the message.

    Raises
    ------
    ValueError
        ``"generate <mode>: generated frame F, bone 'B': <property>[i] is V, ..."`` for the first
        frame at fault (frames counted from 1).

    Notes
    -----
    Per channel ``c`` with source range ``[lo, hi]``, allowed is
    ``|v - (lo + hi) / 2| <= ENVELOPE_FACTOR * max(1, n_frames / n_source) * max((hi - lo) / 2, floor)``
    with ``n_source`` the longest source clip [frames]. The floor of a rotation is ROTATION_FLOOR; of a
    location it is the largest location half-range of the sources (the root's travel), 1 without one.
    """
    values = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(values)
    if bad.any():
        frame, column = np.argwhere(bad)[0]
        raise ValueError(_where(mode, frame, channels[column], values[frame, column])
                         + ": the model's output overflowed (is the model unstable?)")
    centre, allowed = _envelope(channels, source_motions, values.shape[0])
    outside = np.abs(values - centre) > allowed
    if outside.any():
        frame, column = np.argwhere(outside)[0]
        raise ValueError(_where(mode, frame, channels[column], values[frame, column])
                         + f", far outside its source clips' range ({centre[column] - allowed[column]:.4g} to "
                         f"{centre[column] + allowed[column]:.4g} allowed): the model is unstable or its "
                         "input leaves what it was identified on")


def _where(mode: str, frame: int, channel: Channel, value: float) -> str:
    return (f"generate {mode}: generated frame {int(frame) + 1}, bone '{channel.bone}': "
            f"{channel.property}[{channel.index}] is {value:.4g}")


def _envelope(channels: Sequence[Channel], source_motions: Sequence[Motion],
              n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(centre, allowed deviation), each (n_channels,); infinite deviation for channels no source has."""
    lows, highs = np.full(len(channels), np.inf), np.full(len(channels), -np.inf)
    longest = 1
    for motion in source_motions:
        lookup = {channel: index for index, channel in enumerate(motion.channels)}
        longest = max(longest, motion.n_frames)
        for column, channel in enumerate(channels):
            if channel in lookup:
                source = motion.values[:, lookup[channel]]
                lows[column] = min(lows[column], source.min())
                highs[column] = max(highs[column], source.max())
    known = np.isfinite(lows)
    lows, highs = np.where(known, lows, 0.0), np.where(known, highs, 0.0)
    half = 0.5 * (highs - lows)
    is_location = np.array([channel.property == LOCATION for channel in channels], dtype=bool)
    location_floor = half[is_location & known].max(initial=0.0) or 1.0
    floor = np.where(is_location, location_floor, ROTATION_FLOOR)
    scale = ENVELOPE_FACTOR * max(1.0, n_frames / longest)
    allowed = np.where(known, scale * np.maximum(half, floor), np.inf)
    return 0.5 * (highs + lows), allowed


def check_mode_length(text: str, n_source_frames: int) -> None:
    """ValueError before any work when the generation mode ``text`` would exceed MAX_FRAMES frames.

    Parameters
    ----------
    text : str
        A mode as :func:`core.generate.parse_mode` reads it (``"time:2"``, ``"sine:period=40,cycles=5"``).
    n_source_frames : int
        The longest clip of the group [frames]: ``time`` stretches it, and ``extend`` adds cycles of its
        period, which is shorter than the clip.

    Numbers that do not parse are left to the mode's own builder, which names them.
    """
    from .generate import parse_mode  # generate calls this module: import on use

    mode, arguments = parse_mode(text)
    factors = {"time": lambda f: f[0] * n_source_frames, "extend": lambda f: (1.0 + f[0]) * n_source_frames,
               "reference": lambda f: f[0], "sine": lambda f: f["period"] * f["cycles"]}
    factors["pose_distance"] = factors["sine"]
    if mode not in factors:
        return
    try:
        if mode in ("sine", "pose_distance"):
            numbers = {name: float(value) for name, _, value in
                       (item.partition("=") for item in arguments[0].split(","))}
            numbers = {"period": abs(numbers["period"]), "cycles": abs(numbers["cycles"])}
        else:
            numbers = [abs(float(arguments[-1]))]
    except (ValueError, KeyError):
        return
    check_frames(factors[mode](numbers), f"generation mode {text!r}")
