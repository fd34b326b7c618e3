"""Motion clips as plain arrays: the one data type that crosses the Blender/core border."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .limits import check_magnitude

LOCATION = "location"
ROTATION = "rotation_euler"
CHANNEL_PROPERTIES = (LOCATION, ROTATION)
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@dataclass(frozen=True)
class Channel:
    """One animated scalar: ``bone``'s ``property`` (location | rotation_euler) component ``index``."""

    bone: str
    property: str
    index: int

    def __str__(self) -> str:
        return f'{self.bone}.{self.property}[{self.index}]'


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Bone hierarchy and rest pose, in Blender's armature conventions.

    Attributes
    ----------
    bone_names : tuple of str, (n_bones,)
        Parents come before their children.
    parents : (n_bones,) int array
        Index of each bone's parent, -1 for a root.
    rest_matrices : (n_bones, 4, 4) float array
        Armature-space rest matrix of each bone (Blender ``bone.matrix_local``):
        rotation columns are the bone's rest axes, translation its head [scene units].
        For raw BVH data: identity rotations, translation = summed OFFSETs.
    rotation_orders : tuple of str, (n_bones,)
        Euler order of each bone's rotation channels, Blender spelling: ``"XYZ"``
        means R = Rz @ Ry @ Rx (X applied first). BVH "Zrotation Xrotation Yrotation"
        is ``"YXZ"``.

    Notes
    -----
    A pose bone's armature-space matrix is
    ``W[b] = W[p] @ inv(rest[p]) @ rest[b] @ T(location[b]) @ R(euler[b])``
    (``W[root] = rest[root] @ T @ R``), which is Blender's and, for identity rest
    rotations, BVH's forward kinematics.
    """

    bone_names: tuple[str, ...]
    parents: np.ndarray
    rest_matrices: np.ndarray
    rotation_orders: tuple[str, ...]

    def __post_init__(self) -> None:
        n_bones = len(self.bone_names)
        parents = np.asarray(self.parents, dtype=np.intp)
        rest = np.asarray(self.rest_matrices, dtype=np.float64)
        if parents.shape != (n_bones,):
            raise ValueError(f"skeleton: parents has shape {parents.shape}, expected ({n_bones},)")
        if rest.shape != (n_bones, 4, 4):
            raise ValueError(f"skeleton: rest_matrices has shape {rest.shape}, expected ({n_bones}, 4, 4)")
        if len(self.rotation_orders) != n_bones:
            raise ValueError(f"skeleton: {len(self.rotation_orders)} rotation orders for {n_bones} bones")
        for name, order in zip(self.bone_names, self.rotation_orders):
            if order not in EULER_ORDERS:
                raise ValueError(f"skeleton: bone '{name}' has rotation order {order!r}, "
                                 f"expected one of {EULER_ORDERS}")
        for index, (name, parent) in enumerate(zip(self.bone_names, parents)):
            if not -1 <= parent < index:
                raise ValueError(f"skeleton: bone '{name}' has parent index {parent}; parents must come first")
        if len(set(self.bone_names)) != n_bones:
            raise ValueError("skeleton: bone names are not unique")
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "rest_matrices", rest)
        object.__setattr__(self, "bone_names", tuple(self.bone_names))
        object.__setattr__(self, "rotation_orders", tuple(self.rotation_orders))

    @property
    def n_bones(self) -> int:
        return len(self.bone_names)

    def bone_index(self, name: str) -> int:
        try:
            return self.bone_names.index(name)
        except ValueError:
            raise ValueError(f"skeleton has no bone '{name}'") from None

    @property
    def root_names(self) -> tuple[str, ...]:
        return tuple(name for name, parent in zip(self.bone_names, self.parents) if parent < 0)


@dataclass(frozen=True, eq=False)
class Motion:
    """A clip: ``values`` (n_frames, n_channels) float64 with one :class:`Channel` per column.

    Location channels are in scene units, rotation channels in radians (Blender's
    storage; metrics report degrees). ``skeleton`` is needed only for forward
    kinematics (pose distance) and may be None otherwise.
    """

    name: str
    values: np.ndarray
    channels: tuple[Channel, ...]
    fps: float = 30.0
    skeleton: Skeleton | None = None
    frame_start: int = 1
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        values = np.asarray(self.values)
        if values.dtype.kind not in "fiu":
            raise ValueError(f"clip '{self.name}': values have dtype {values.dtype}, expected a real number type")
        values = np.array(values, dtype=np.float64)  # own copy: callers' arrays are never aliased
        if values.ndim != 2:
            raise ValueError(f"clip '{self.name}': values have shape {values.shape}, expected (n_frames, n_channels)")
        channels = tuple(self.channels)
        if values.shape[1] != len(channels):
            raise ValueError(f"clip '{self.name}': {values.shape[1]} value columns for {len(channels)} channels")
        if values.shape[0] == 0:
            raise ValueError(f"clip '{self.name}': no frames")
        if len(set(channels)) != len(channels):
            raise ValueError(f"clip '{self.name}': duplicate channels")
        for channel in channels:
            if channel.property not in CHANNEL_PROPERTIES or channel.index not in (0, 1, 2):
                raise ValueError(f"clip '{self.name}': unsupported channel {channel}")
        bad = ~np.isfinite(values)
        if bad.any():
            frame, column = np.argwhere(bad)[0]
            raise ValueError(f"clip '{self.name}': channel {channels[column]} is {values[frame, column]} "
                             f"at frame {self.frame_start + frame}")
        check_magnitude(values, f"clip '{self.name}'",
                        where=lambda frame, column: f"channel {channels[column]}, frame {self.frame_start + frame}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"clip '{self.name}': fps must be positive, got {self.fps}")
        values.setflags(write=False)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "channels", channels)

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    @property
    def n_channels(self) -> int:
        return self.values.shape[1]

    @property
    def rotation_mask(self) -> np.ndarray:
        """(n_channels,) bool: True for rotation channels."""
        return np.array([c.property == ROTATION for c in self.channels], dtype=bool)

    @property
    def root_bones(self) -> tuple[str, ...]:
        """The root bones: parent -1 in the skeleton, or the first channel's bone without one."""
        return self.skeleton.root_names if self.skeleton is not None else (self.channels[0].bone,)

    @property
    def root_mask(self) -> np.ndarray:
        """(n_channels,) bool: True for channels of :attr:`root_bones`."""
        roots = set(self.root_bones)
        return np.array([c.bone in roots for c in self.channels], dtype=bool)

    def with_values(self, values: np.ndarray, name: str | None = None) -> "Motion":
        """Same channels and skeleton, new (n_frames', n_channels) values."""
        return replace(self, values=values, name=self.name if name is None else name)

    def frames(self, first: int, last: int) -> "Motion":
        """The clip restricted to scene frames ``first`` .. ``last`` (inclusive), keeping their numbers.

        ValueError naming the clip when the range is empty or not inside
        ``frame_start .. frame_start + n_frames - 1``.
        """
        end = self.frame_start + self.n_frames - 1
        if not (isinstance(first, (int, np.integer)) and isinstance(last, (int, np.integer))):
            raise ValueError(f"clip '{self.name}': frame range ({first!r}, {last!r}) must be two integers")
        if not self.frame_start <= first <= last <= end:
            raise ValueError(f"clip '{self.name}': frame range {first}..{last} is not within its frames "
                             f"{self.frame_start}..{end}")
        start = first - self.frame_start
        return replace(self, values=self.values[start:start + last - first + 1], frame_start=int(first))

    def select(self, mask_or_indices) -> "Motion":
        """The clip restricted to some channels (bool mask or index array), in the given order."""
        indices = np.flatnonzero(mask_or_indices) if np.asarray(mask_or_indices).dtype == bool \
            else np.asarray(mask_or_indices, dtype=np.intp)
        return replace(self, values=self.values[:, indices], channels=tuple(self.channels[i] for i in indices))

    def channel_indices(self, channels) -> np.ndarray:
        """Column index of each of ``channels``; ValueError naming the first missing one."""
        lookup = {c: i for i, c in enumerate(self.channels)}
        missing = [c for c in channels if c not in lookup]
        if missing:
            raise ValueError(f"clip '{self.name}' has no channel {missing[0]}"
                             + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
        return np.array([lookup[c] for c in channels], dtype=np.intp)

    def unwrapped(self) -> "Motion":
        """Rotation channels made continuous over time (no 2*pi jumps between frames)."""
        rotations = self.rotation_mask
        continuous = np.unwrap(self.values[:, rotations], axis=0)
        if np.array_equal(continuous, self.values[:, rotations]):
            return self  # nothing to unwrap: the clip is immutable, so no copy is needed
        values = self.values.copy()
        values[:, rotations] = continuous
        return self.with_values(values)

    def without_root(self) -> "Motion":
        """The clip without its root bones' channels (the paper's future work)."""
        return self.select(~self.root_mask)


def check_group(group, *, minimum: int = 1) -> tuple[Motion, ...]:
    """Validate a group of clips of one action: same channels in the same order.

    Raises ValueError naming the clip and the first channel that differs.
    """
    group = tuple(group)
    if len(group) < minimum:
        raise ValueError(f"group has {len(group)} clip(s); at least {minimum} needed")
    for clip in group:
        if not isinstance(clip, Motion):
            raise ValueError(f"group member {clip!r} is not a Motion")
    reference = group[0]
    names = [clip.name for clip in group]
    if len(set(names)) != len(names):
        raise ValueError(f"group has duplicate clip names: {sorted({n for n in names if names.count(n) > 1})}")
    for clip in group[1:]:
        if clip.channels != reference.channels:
            missing = [c for c in reference.channels if c not in set(clip.channels)]
            extra = [c for c in clip.channels if c not in set(reference.channels)]
            what = (f"lacks channel {missing[0]}" if missing else
                    f"has extra channel {extra[0]}" if extra else "has the channels in another order")
            raise ValueError(f"clip '{clip.name}' {what} (compared with clip '{reference.name}')")
    return group
