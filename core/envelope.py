"""The envelope of a source clip, and the guard that keeps generated clips inside it.

A generated clip is outside its source's envelope at a frame where a bone turns further than the
source ever does (per rotation-vector component about the bone's mean orientation), the root
leaves the source's height range or moves over the ground faster than the source's fastest frame,
or a bone's rotation changes from one frame to the next by more than the source's largest change
(motion that grows or pops), each by more than a :class:`Margins`: :data:`STRICT` measures
quality, :data:`GUARD` refuses. Rigs without
two legs (:func:`core.locomotion.legs_of`) are checked on their rotations alone.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from . import locomotion, rotations
from .kinematics import bone_transforms
from .motion import Motion


@dataclass(frozen=True)
class Margins:
    """How far outside what the source does a frame may go.

    ``rotation`` [deg] beyond a bone's range; ``height`` [leg lengths] beyond the root's height
    range; ``speed`` times the root's fastest ground step; ``change`` times a bone's largest
    per-frame rotation change, and at least ``change_floor`` [deg / frame] (a still bone may move).
    """

    rotation: float
    height: float
    speed: float
    change: float
    change_floor: float


# The quality measure (bench/generate_quality.py): the "outside by more than 20 deg".
STRICT = Margins(rotation=20.0, height=0.1, speed=2.0, change=2.0, change_floor=5.0)
# The guard's: what no kept clip does. Far enough out that a model's style or a new timing passes
# (time 0.5 doubles the speed; an identified walk swings its joints some 20-30 deg wider on short
# synthetic clips) and divergence, a root that rises or races, and pops do not.
GUARD = Margins(rotation=45.0, height=0.25, speed=3.0, change=3.0, change_floor=10.0)
TOLERANCE = 0.01  # share of a generated clip's frames that may be outside the guard before it is refused (1 %)


@dataclass(frozen=True, eq=False)
class Envelope:
    """What a source clip does, to judge a generated clip by.

    Attributes
    ----------
    clip : str
        What it is the envelope of, for messages: "clip 'NAME'" or "clips 'A', 'B'" (their union).
    bones : tuple of str, (n_bones,)
        Bones with three Euler rotation channels.
    reference : (n_bones, 4) float array
        Each bone's mean orientation over the source (unit quaternions).
    low, high : (n_bones, 3) float array [deg]
        Each bone's rotation-vector range about ``reference`` in the source.
    change : (n_bones,) float array [deg / frame]
        Each bone's largest per-frame rotation change in the source.
    legs : Legs or None
        The source's legs (None for a rig without two).
    height : (2,) float array [scene units] or None
        The root's lowest and highest height along up in the source.
    speed : float [scene units / frame] or None
        The root's fastest ground-plane step in the source.
    """

    clip: str
    bones: tuple
    reference: np.ndarray
    low: np.ndarray
    high: np.ndarray
    change: np.ndarray
    legs: locomotion.Legs | None
    height: np.ndarray | None
    speed: float | None

    @classmethod
    def of(cls, clips: Motion | Sequence[Motion]) -> "Envelope":
        """The envelope of one clip or of several with the same channels (the union of what they do).

        Rotations [rad]; a skeleton for the root checks (the first clip's legs and leg length).
        """
        clips = (clips,) if isinstance(clips, Motion) else tuple(clips)
        layout = rotations.EulerLayout.of(clips[0])
        per_clip = [rotations.continuous_quaternions(layout.quaternions(clip.values)) for clip in clips]
        reference = rotations.mean_orientation(np.concatenate(per_clip))
        vectors = np.degrees(rotations.relative_rotation_vectors(np.concatenate(per_clip), reference))
        change = np.max([locomotion.quaternion_steps(q).max(axis=0, initial=0.0) for q in per_clip], axis=0)
        legs = height = speed = None
        if clips[0].skeleton is not None:
            try:
                legs = locomotion.legs_of(clips[0].skeleton, clips[0].name)
            except ValueError:  # no legs: the rotations alone are checked
                legs = None
        if legs is not None:
            tracks = [_root_track(clip, legs) for clip in clips]
            heights = np.concatenate([track[0] for track in tracks])
            height = np.array([heights.min(), heights.max()])
            speed = float(max(track[1].max(initial=0.0) for track in tracks))
        name = (f"clip '{clips[0].name}'" if len(clips) == 1
                else "clips " + ", ".join(f"'{clip.name}'" for clip in clips))
        return cls(name, layout.bones, reference, vectors.min(axis=0), vectors.max(axis=0), change, legs,
                   height, speed)

    def violations(self, motion: Motion, margins: Margins = STRICT) -> tuple[np.ndarray, list]:
        """((n_frames,) bool frames outside by ``margins``, [(frame index, text)] the first violation of each check).

        ``motion`` has the source's channels and skeleton; the texts name the bone or the root.
        """
        layout = rotations.EulerLayout.of(motion)
        if layout.bones != self.bones:
            raise ValueError(f"clip '{motion.name}' rotates other bones than {self.clip}")
        quaternions = rotations.continuous_quaternions(layout.quaternions(motion.values))
        vectors = np.degrees(rotations.relative_rotation_vectors(quaternions, self.reference))
        beyond = np.maximum(vectors - self.high, self.low - vectors).max(axis=2)  # (n_frames, n_bones) [deg]
        checks = [("rotation", beyond > margins.rotation, beyond,
                   lambda bone, value: f"bone '{self.bones[bone]}' turns {value:.0f} deg beyond its range in "
                                       f"{self.clip} (margin {margins.rotation:g} deg)")]
        allowed = np.maximum(margins.change * self.change, margins.change_floor)
        changes = np.vstack([np.zeros((1, len(self.bones))), locomotion.quaternion_steps(quaternions)])
        checks.append(("change", changes > allowed, changes,
                       lambda bone, value: f"bone '{self.bones[bone]}' turns {value:.0f} deg in one frame, more than "
                                           f"{margins.change:g} times its largest step in {self.clip} "
                                           f"({self.change[bone]:.0f} deg)"))
        if self.legs is not None:
            checks += self._root_checks(motion, margins)
        outside = np.zeros(motion.n_frames, dtype=bool)
        found = []
        for _, mask, values, describe in checks:
            frames = mask.any(axis=1)
            outside |= frames
            if frames.any():
                frame = int(np.argmax(frames))
                column = int(np.argmax(np.where(mask[frame], values[frame], -np.inf)))
                found.append((frame, describe(column, float(values[frame, column]))))
        return outside, sorted(found, key=lambda item: item[0])

    def _root_checks(self, motion: Motion, margins: Margins) -> list:
        length = self.legs.leg_length
        root_height, steps = _root_track(motion, self.legs)
        off = np.maximum(root_height - self.height[1], self.height[0] - root_height)[:, None] / length
        fast = np.concatenate([[0.0], steps])[:, None]
        limit = margins.speed * self.speed
        return [("height", off > margins.height, off,
                 lambda _, value: f"the root is {value:.2f} leg lengths outside its height range in clip "
                                  f"{self.clip} (margin {margins.height:g})"),
                ("speed", fast > limit, fast * motion.fps / length,
                 lambda _, value: f"the root moves {value:.1f} leg lengths/s over the ground, more than "
                                  f"{margins.speed:g} times its fastest in {self.clip} "
                                  f"({self.speed * motion.fps / length:.1f})")]


def _root_track(clip: Motion, legs: locomotion.Legs) -> tuple[np.ndarray, np.ndarray]:
    """((n_frames,) root height along up, (n_frames - 1,) ground-plane step lengths) [scene units]."""
    root = bone_transforms(clip)[0][:, legs.root]
    height = root @ legs.up
    ground = root - height[:, None] * legs.up
    return height, np.linalg.norm(np.diff(ground, axis=0), axis=1)


def guard(motion: Motion, envelope: Envelope, mode: str, *, allow: bool = False) -> Motion:
    """``motion`` if at most :data:`TOLERANCE` of its frames leave ``envelope`` by the :data:`GUARD`
    margins; else ValueError naming the mode, the first frame outside and its bone (or the root).

    ``allow``: return it anyway, flagged: ``metadata["outside_envelope"]`` holds that message and
    ``metadata["outside_share"]`` the share of its frames outside.
    """
    outside, found = envelope.violations(motion, GUARD)
    if outside.mean() <= TOLERANCE:
        return motion
    frame, text = found[0]
    message = (f"{mode}: frame {motion.frame_start + frame}: {text}; {outside.mean():.0%} of the "
               f"{motion.n_frames} generated frames are outside the source's envelope")
    if not allow:
        raise ValueError(message + " (allow_outside_envelope keeps such a result)")
    return replace(motion, metadata={**motion.metadata, "outside_envelope": message,
                                     "outside_share": float(outside.mean())})
