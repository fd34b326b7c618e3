"""A clip's leading reference pose: a first frame that is a rest or calibration pose, not motion.

CMU's BVH files begin with the subject's reference pose (root rotation and most joint rotations
zero) before the motion starts at the second frame. Left in, it is a jump of the whole body at
the first frame: it enters the models, the inputs (a pose distance measured from it) and the
envelope of what the clip does.
"""

from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np

from .kinematics import joint_positions
from .motion import Motion

REFERENCE_POSE_FACTOR = 10.0  # a first step this many times the clip's median step is no motion
# (measured: CMU's reference poses 20-40 times, HDM05's first frames at most 1.1 times)
REFERENCE_POSES = ("trim", "keep")


class ReferencePoseWarning(UserWarning):
    """A clip's leading reference pose was left out."""


def _pose_features(clip: Motion) -> np.ndarray:
    """(n_frames, n_features) root-relative joint positions [scene units], or the values without a skeleton."""
    if clip.skeleton is None:
        return np.degrees(clip.unwrapped().values)
    heads = joint_positions(clip)
    root = int(np.flatnonzero(clip.skeleton.parents < 0)[0])
    return (heads - heads[:, root:root + 1]).reshape(clip.n_frames, -1)


def has_reference_pose(clip: Motion) -> bool:
    """True when the first frame's pose is far from the second's (:data:`REFERENCE_POSE_FACTOR` times
    the median distance from one frame to the next), measured on root-relative joint positions."""
    if clip.n_frames < 3:
        return False
    steps = np.linalg.norm(np.diff(_pose_features(clip), axis=0), axis=1)
    return bool(steps[0] > REFERENCE_POSE_FACTOR * max(np.median(steps[1:]), 1e-12))


def trimmed(group: Sequence[Motion]) -> tuple[Motion, ...]:
    """The clips without their leading reference pose; a :class:`ReferencePoseWarning` names each clip trimmed."""
    clips = []
    for clip in group:
        if has_reference_pose(clip):
            warnings.warn(f"clip '{clip.name}': frame {clip.frame_start} is a reference pose, not motion; it is "
                          f"left out (frames {clip.frame_start + 1}-{clip.frame_start + clip.n_frames - 1} are "
                          "used; reference_pose 'keep' keeps it)", ReferencePoseWarning, stacklevel=3)
            clip = clip.frames(clip.frame_start + 1, clip.frame_start + clip.n_frames - 1)
        clips.append(clip)
    return tuple(clips)
