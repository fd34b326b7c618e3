"""No-model predictions of a held-out clip from the other clips of its group.

A generator that does not beat these adds nothing (DESIGN.md §6): the other clips' mean pose
held constant, and their DTW medoid or average warped onto the held-out clip's timeline.
They use the other clips only, like the generation evaluation's models.
"""

from __future__ import annotations

import numpy as np

from . import signals

BASELINES = ("mean_pose", "warped_median", "warped_average")


def predict(name: str, alignment: "signals.GroupAlignment", target: int) -> np.ndarray:
    """The ``name`` baseline's prediction of clip ``target`` from the group's other clips.

    Parameters
    ----------
    name : {"mean_pose", "warped_median", "warped_average"}
    alignment : core.signals.GroupAlignment
        The DTW work of the whole group (at least three clips).
    target : int
        Index of the held-out clip in the group.

    Returns
    -------
    (n_frames_target, n_channels) float array
        In identification units: rotations [deg] on the target's 2*pi branch, locations
        [scene units].

    Notes
    -----
    ``warped_median`` and ``warped_average`` align the other clips' reference to the target by
    DTW against the target's own features, so they know its timing: like the median/average
    inputs of generation, they are a timing-aware prior. ``mean_pose`` knows nothing of the clip.
    """
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; choose from {BASELINES}")
    if name == "warped_median":
        return alignment.warped("median", target, exclude_target=True).copy()
    if name == "warped_average":
        return alignment.warped("average", target, exclude_target=True).copy()
    return mean_pose(alignment.group, target)


def mean_pose(group, target: int) -> np.ndarray:
    """(n_frames_target, n_channels) the mean over all frames of the other clips, held constant.

    Rotations [deg] are averaged on one 2*pi branch and put on the target's branch.
    """
    if len(group) < 2:
        raise ValueError(f"the mean-pose baseline needs another clip than '{group[target].name}'")
    reference = signals._input_units(group[target])
    rotations = group[target].rotation_mask
    others = [signals._to_branch(signals._input_units(clip), reference, rotations)
              for k, clip in enumerate(group) if k != target]
    mean = np.concatenate(others).mean(axis=0)
    return np.repeat(mean[None, :], group[target].n_frames, axis=0)
