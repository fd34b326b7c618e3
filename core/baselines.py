"""No-model predictions of a held-out clip from the other clips of its group.

A generator that does not beat these adds nothing (DESIGN.md §6): the other clips' mean pose
held constant, and their DTW medoid or average warped onto the held-out clip's timeline.
They use the other clips only, like the generation evaluation's models.
"""

from __future__ import annotations

import numpy as np

from . import rotations, signals

BASELINES = ("mean_pose", "warped_median", "warped_average")


def predict_onto(name: str, others: "signals.GroupAlignment", clip) -> np.ndarray:
    """The ``name`` baseline's prediction of a held-out ``clip`` from ``others``, the DTW work of the other clips.

    Parameters
    ----------
    name : {"mean_pose", "warped_median", "warped_average"}
    others : core.signals.GroupAlignment
        The DTW work of the other clips (at least two).
    clip : Motion
        The held-out clip, with the same channels.

    Returns
    -------
    (n_frames_clip, n_channels) float array
        In identification units: rotations [deg] on the clip's 2*pi branch, locations [scene units].

    Notes
    -----
    ``warped_median`` and ``warped_average`` align the other clips' reference to the clip by DTW
    against the clip's own features, so they know its timing: like the median/average inputs of
    generation, they are a timing-aware prior. ``mean_pose`` knows nothing of the clip. Nothing
    else of ``clip`` enters: the references, the DTW feature map and the rotation-vector
    orientation all come from ``others.group``.
    """
    _check_name(name)
    if name == "mean_pose":
        return _mean_pose_of(others.group, clip)
    return others.warped_onto(_REFERENCES[name], clip).copy()


_REFERENCES = {"warped_median": "median", "warped_average": "average"}


def _check_name(name: str) -> None:
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; choose from {BASELINES}")


def mean_pose(group, target: int) -> np.ndarray:
    """(n_frames_target, n_channels) the mean pose of the other clips, held constant.

    Each bone's rotation is the mean orientation of all the other clips' frames (the chordal
    quaternion mean, :func:`core.rotations.mean_orientation`), so equivalent Euler triples and
    branches never mix; it is written in Euler angles [deg] nearest the target's own Euler triple
    frame by frame (the same rotation on the target's branch, as the warped baselines are).
    Locations [scene units] and the rotation channels of bones without a full Euler triple are
    plain means on the target's 2*pi branch.
    """
    if len(group) < 2:
        raise ValueError(f"the mean-pose baseline needs another clip than '{group[target].name}'")
    return _mean_pose_of([other for k, other in enumerate(group) if k != target], group[target])


def _mean_pose_of(others, clip) -> np.ndarray:
    """(n_frames_clip, n_channels) :func:`mean_pose` of the clips ``others`` written on ``clip``."""
    reference = signals._input_units(clip)
    shifted = [signals._to_branch(signals._input_units(other), reference, clip.rotation_mask) for other in others]
    prediction = np.repeat(np.concatenate(shifted).mean(axis=0)[None, :], clip.n_frames, axis=0)
    layout = rotations.EulerLayout.of(clip)
    if layout.n_bones:
        quaternions = np.concatenate([layout.quaternions(other.values) for other in others])
        matrices = rotations.quaternion_to_matrix(rotations.mean_orientation(quaternions))  # (n_bones, 3, 3)
        frames = np.broadcast_to(matrices, (clip.n_frames,) + matrices.shape)
        eulers = layout.matrices_to_eulers(frames, clip.values[:, layout.columns])
        prediction[:, layout.columns] = np.rad2deg(eulers)
    return prediction
