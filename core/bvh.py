"""BVH (Biovision Hierarchy) motion files read into, and written from, :class:`core.motion.Motion`.

Pure numpy; never imports bpy. The files written are the standard layout that Blender's
own importer (``io_anim_bvh``) accepts: one keyword per line, ``{`` on its own line,
``OFFSET`` then ``CHANNELS`` directly after it, three rotation channels per joint.

Conventions
-----------
* One bone per ROOT/JOINT, in file (depth-first) order; End Sites are not bones, their
  offsets are kept in ``metadata["end_sites"]`` (bone name -> tuple of (x, y, z) offsets).
* ``rest_matrices``: identity rotation, translation = summed OFFSETs (armature space).
* ``rotation_orders``: BVH lists a joint's rotations in the order they are multiplied,
  so "Zrotation Xrotation Yrotation" means R = Rz @ Rx @ Ry, Blender order ``"YXZ"``
  (the letters reversed).
* Channels per bone: ``location`` components present, then ``rotation_euler``
  components present, each by axis index (X=0, Y=1, Z=2); rotations in radians.
* Position channels: BVH's position *replaces* the joint's OFFSET, whereas the Motion
  FK ``W = W[p] @ inv(rest[p]) @ rest[b] @ T(location) @ R`` *adds* the location to the
  rest head. So, for every joint with position channels (normally only the root),
  ``location = BVH position - OFFSET`` and the writer's ``position = location + OFFSET``;
  the FK of both then agree (and this is what Blender's importer keys as pose location).
* ``fps = 1 / frame_time``, snapped to the nearest integer when the printed frame time
  equals 1/integer to its printed number of decimals (CMU's 0.00833333 -> 120);
  the raw value is kept in ``metadata["frame_time"]``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation

import numpy as np

from ._files import read_text_file
from .kinematics import continuous_euler, euler_to_matrix, matrix_to_euler
from .limits import MAX_MAGNITUDE, check_fps
from .motion import LOCATION, ROTATION, Channel, Motion, Skeleton

_AXIS_LETTERS = "XYZ"
_CHANNEL_KINDS = {f"{letter.lower()}{kind}": (prop, axis)
                  for axis, letter in enumerate(_AXIS_LETTERS)
                  for kind, prop in (("position", LOCATION), ("rotation", ROTATION))}
_MOTION_LINE = re.compile(r"^[ \t]*MOTION[ \t]*$", re.IGNORECASE | re.MULTILINE)
_DEFAULT_END_SITE_LENGTH = 1.0  # scene units, for a leaf bone whose own offset is zero


@dataclass
class _Joint:
    """One ROOT/JOINT block as parsed: channels as (property, axis) in file order."""

    name: str
    parent: int
    offset: np.ndarray
    line: int
    channels: list[tuple[str, int]] = field(default_factory=list)
    end_sites: list[tuple[float, float, float]] = field(default_factory=list)


class _Tokens:
    """The hierarchy header as a stream of (line number, word) with error messages naming the line."""

    def __init__(self, header: str, source: str):
        self.source = source
        self.items = [(number, word)
                      for number, line in enumerate(header.splitlines(), start=1)
                      for word in line.replace("{", " { ").replace("}", " } ").split()]
        self.position = 0

    def error(self, message: str, line: int | None = None) -> ValueError:
        if line is None:
            line = self.items[min(self.position, len(self.items) - 1)][0] if self.items else 1
        return ValueError(f"BVH file '{self.source}', line {line}: {message}")

    def at_end(self) -> bool:
        return self.position >= len(self.items)

    def next(self, what: str) -> tuple[int, str]:
        if self.at_end():
            raise self.error(f"hierarchy ends where {what} was expected (no MOTION section?)")
        item = self.items[self.position]
        self.position += 1
        return item

    def peek(self) -> str:
        return "" if self.at_end() else self.items[self.position][1]

    def expect(self, keyword: str) -> int:
        line, word = self.next(f"'{keyword}'")
        if word.upper() != keyword.upper():
            raise self.error(f"expected '{keyword}', found '{word}'", line)
        return line

    def rest_of_line(self, line: int) -> list[str]:
        """Words left on ``line`` before any brace (joint names may contain spaces)."""
        words = []
        while not self.at_end() and self.items[self.position][0] == line and self.peek() not in "{}":
            words.append(self.items[self.position][1])
            self.position += 1
        return words

    def floats(self, count: int, what: str) -> np.ndarray:
        values = []
        for _ in range(count):
            line, word = self.next(f"{count} numbers after {what}")
            try:
                values.append(float(word))
            except ValueError:
                raise self.error(f"{what} needs {count} numbers, found '{word}'", line) from None
        if not np.all(np.isfinite(values)):
            raise self.error(f"{what} has a non-finite value {values}", line)
        if np.max(np.abs(values)) > MAX_MAGNITUDE:
            raise self.error(f"{what} has a value beyond the supported magnitude {MAX_MAGNITUDE:.0e}: {values}", line)
        return np.array(values, dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------

def read_bvh(path, *, name: str | None = None, skip_frames: int = 0) -> Motion:
    """Read a BVH file into a :class:`Motion` with a :class:`Skeleton`.

    Parameters
    ----------
    path : str or os.PathLike
        The .bvh file (text, any line endings).
    name : str, optional
        Clip name; default the file name without extension.
    skip_frames : int
        Frames dropped from the start after validation (e.g. 1 for CMU's reference pose).

    Returns
    -------
    Motion
        ``values`` (n_frames - skip_frames, n_channels): locations [file units],
        rotations [rad]; ``metadata``: ``source``, ``frame_time`` [s], ``end_sites``,
        ``skip_frames``, ``blender_layout_problem`` (:func:`blender_layout_problem`).

    Raises
    ------
    ValueError
        Naming the file and the line or frame: missing/unreadable, empty or binary file,
        malformed hierarchy, unknown channel, wrong row length, NaN, frame count mismatch.
    """
    source = os.fspath(path)
    text = read_text_file(source, "BVH", keep_bom=True)  # parse_bvh notes the BOM Blender's importer cannot read
    if name is None:
        name = os.path.splitext(os.path.basename(source))[0]
    return parse_bvh(text, name, source=source, skip_frames=skip_frames)


def parse_bvh(text: str, name: str, *, source: str | None = None, skip_frames: int = 0) -> Motion:
    """Parse BVH ``text`` into a :class:`Motion` named ``name``; see :func:`read_bvh`.

    ``source`` names the text in error messages (default ``name``).
    """
    source = name if source is None else source
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    layout = blender_layout_problem(text)
    text = text.removeprefix("\ufeff")
    if not text.strip():
        raise ValueError(f"BVH file '{source}': is empty")
    match = _MOTION_LINE.search(text)
    header = text if match is None else text[:match.start()]
    joints = _parse_hierarchy(_Tokens(header, source))
    if match is None:
        raise ValueError(f"BVH file '{source}': no MOTION section after the hierarchy")
    first_line = text.count("\n", 0, match.start()) + 2  # line number after 'MOTION'
    frame_count, frame_time, time_token, rows = _parse_motion_header(text[match.end():], first_line, source)
    n_columns = sum(len(joint.channels) for joint in joints)
    raw = _parse_frames(rows, n_columns, frame_count, source)
    skeleton, end_sites = _make_skeleton(joints)
    channels, values = _make_channels(joints, raw, source, rows)
    if not 0 <= skip_frames < frame_count:
        raise ValueError(f"BVH file '{source}': skip_frames={skip_frames} must be in [0, {frame_count})")
    metadata = {"source": source, "frame_time": frame_time, "end_sites": end_sites, "skip_frames": skip_frames,
                "blender_layout_problem": layout}
    return Motion(name=name, values=values[skip_frames:], channels=channels,
                  fps=_fps_from_frame_time(frame_time, time_token), skeleton=skeleton, metadata=metadata)


def blender_layout_problem(text: str) -> str | None:
    """Why Blender's BVH importer would misread ``text`` that this reader reads, or None.

    Blender's ``io_anim_bvh`` reads the hierarchy line by line: a ROOT/JOINT line, then it skips one
    line (the ``{``), reads OFFSET from the next and CHANNELS from the one after; braces count only
    alone on their line, MOTION only alone on its line; a joint with one or two rotation channels
    reads the missing ones from the wrong column. It opens the file without decoding a UTF-8 BOM.
    A file with any of these is valid BVH: hand Blender a copy :func:`write_bvh` writes instead.

    Parameters
    ----------
    text : str
        The file's text with its line endings normalised to ``\n`` (a BOM, if any, still first).
    """
    if text.startswith("\ufeff"):
        return "it starts with a UTF-8 byte-order mark"
    lines = [(number, line.split()) for number, line in enumerate(text.split("\n"), start=1)]
    lines = [(number, words) for number, words in lines if words]
    for index, (number, words) in enumerate(lines):
        keyword = words[0].upper()
        if keyword == "MOTION":
            return None if len(words) == 1 else f"line {number}: MOTION shares its line with other words"
        if any(brace in word for word in words for brace in "{}") and len(words) > 1:
            return f"line {number}: a brace shares its line with other words"
        if keyword not in ("ROOT", "JOINT", "END"):
            continue
        if keyword == "END" and (len(words) < 2 or words[1].upper() != "SITE"):
            return f"line {number}: 'End' without 'Site'"
        last = "}" if keyword == "END" else "CHANNELS"
        block = [following for _, following in lines[index + 1:index + 4]]
        if len(block) < 3 or block[0] != ["{"] or block[1][0].upper() != "OFFSET" or len(block[1]) != 4 \
                or block[2][0].upper() != last:
            return f"line {number}: {words[0]} is not followed by '{{', OFFSET and {last} on lines of their own"
        rotations = sum(word.lower().endswith("rotation") for word in block[2][2:]) if last == "CHANNELS" else 0
        if rotations not in (0, 3):
            return f"line {number}: joint '{' '.join(words[1:])}' has {rotations} rotation channels, not 3"
    return None


def _parse_hierarchy(tokens: _Tokens) -> list[_Joint]:
    """ROOT/JOINT/End Site blocks up to MOTION, as joints in file order with parent indices."""
    if tokens.at_end() or tokens.peek().upper() != "HIERARCHY":
        found = tokens.peek()[:40] if not tokens.at_end() else "nothing"
        raise tokens.error(f"not a BVH file: expected 'HIERARCHY', found '{found}'")
    tokens.next("'HIERARCHY'")
    joints: list[_Joint] = []
    open_blocks: list[int | None] = []  # joint index, or None for an End Site block
    while not tokens.at_end():
        line, word = tokens.next("a joint")
        keyword = word.upper()
        if keyword in ("ROOT", "JOINT"):
            if keyword == "ROOT" and open_blocks:
                raise tokens.error(f"'{word}' inside another block", line)
            if keyword == "JOINT" and (not open_blocks or open_blocks[-1] is None):
                raise tokens.error(f"'{word}' outside a joint", line)
            joints.append(_parse_joint(tokens, line, open_blocks[-1] if open_blocks else -1, joints))
            open_blocks.append(len(joints) - 1)
        elif keyword == "END":
            if not open_blocks or open_blocks[-1] is None:
                raise tokens.error("'End Site' outside a joint", line)
            tokens.rest_of_line(line)  # 'Site' and an optional name
            tokens.expect("{")
            tokens.expect("OFFSET")
            joints[open_blocks[-1]].end_sites.append(tuple(tokens.floats(3, "OFFSET").tolist()))
            open_blocks.append(None)
        elif word == "}":
            if not open_blocks:
                raise tokens.error("'}' without an open block", line)
            open_blocks.pop()
        else:
            raise tokens.error(f"unexpected '{word}' in the hierarchy", line)
    if open_blocks:
        raise tokens.error(f"{len(open_blocks)} block(s) not closed before MOTION")
    if not joints:
        raise tokens.error("hierarchy has no ROOT")
    return joints


def _parse_joint(tokens: _Tokens, line: int, parent: int, joints: list[_Joint]) -> _Joint:
    """A ROOT/JOINT's name, '{', OFFSET and optional CHANNELS."""
    name = "_".join(tokens.rest_of_line(line))  # like Blender's importer
    if not name:
        raise tokens.error("joint without a name", line)
    if any(joint.name == name for joint in joints):
        raise tokens.error(f"duplicate joint name '{name}'", line)
    tokens.expect("{")
    tokens.expect("OFFSET")
    joint = _Joint(name, parent, tokens.floats(3, "OFFSET"), line)
    if tokens.peek().upper() == "CHANNELS":
        channels_line = tokens.expect("CHANNELS")
        count_line, count_word = tokens.next("the channel count")
        if not (count_word.isascii() and count_word.isdigit()):
            raise tokens.error(f"CHANNELS of joint '{name}' needs a count, found '{count_word}'", count_line)
        for _ in range(int(count_word)):
            word_line, word = tokens.next(f"the channels of joint '{name}'")
            kind = _CHANNEL_KINDS.get(word.lower())
            if kind is None:
                raise tokens.error(f"unknown channel '{word}' for joint '{name}' "
                                   "(expected X/Y/Z + position/rotation)", word_line)
            if kind in joint.channels:
                raise tokens.error(f"channel '{word}' repeated for joint '{name}'", word_line)
            joint.channels.append(kind)
        if not tokens.at_end() and tokens.items[tokens.position][0] == channels_line and tokens.peek() not in "{}":
            raise tokens.error(f"CHANNELS of joint '{name}' lists more names than its count {count_word}",
                               channels_line)
    return joint


def _parse_motion_header(motion_text: str, first_line: int, source: str):
    """'Frames:' and 'Frame Time:' lines, then the frame rows as (line number, words)."""
    lines = [(number, line.split()) for number, line in enumerate(motion_text.splitlines()[1:], start=first_line)]
    lines = [(number, words) for number, words in lines if words]
    where = f"BVH file '{source}'"
    if len(lines) < 2:
        raise ValueError(f"{where}, line {first_line}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    (frames_line, frames_words), (time_line, time_words) = lines[0], lines[1]
    count = frames_words[1] if len(frames_words) == 2 else ""
    if frames_words[0].lower() != "frames:" or not (count.isascii() and count.isdigit()):
        found = " ".join(frames_words)[:60]
        raise ValueError(f"{where}, line {frames_line}: expected 'Frames: <count>', found '{found}'")
    if len(time_words) != 3 or [w.lower() for w in time_words[:2]] != ["frame", "time:"]:
        found = " ".join(time_words)[:60]
        raise ValueError(f"{where}, line {time_line}: expected 'Frame Time: <seconds>', found '{found}'")
    try:
        frame_time = float(time_words[2])
    except ValueError:
        frame_time = float("nan")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise ValueError(f"{where}, line {time_line}: frame time must be a positive number, found '{time_words[2]}'")
    check_fps(1.0 / frame_time, f"{where}, line {time_line}: 'Frame Time: {time_words[2]}'")
    frame_count = int(frames_words[1])
    if frame_count == 0:
        raise ValueError(f"{where}, line {frames_line}: 'Frames: 0', the clip has no frames")
    return frame_count, frame_time, time_words[2], lines[2:]


def _parse_frames(rows, n_columns: int, frame_count: int, source: str) -> np.ndarray:
    """(frame_count, n_columns) float64 from the rows, all checked; values converted in one numpy call."""
    lengths = np.fromiter((len(words) for _, words in rows), dtype=np.intp, count=len(rows))
    bad = np.flatnonzero(lengths != n_columns)
    if bad.size:
        index = int(bad[0])
        hint = " (file truncated?)" if index == len(rows) - 1 and lengths[index] < n_columns else ""
        raise ValueError(f"BVH file '{source}', line {rows[index][0]}: frame {index + 1} has {lengths[index]} values, "
                         f"expected {n_columns} (one per channel){hint}")
    if len(rows) != frame_count:
        last = f"last frame at line {rows[-1][0]}" if rows else "no frame lines"
        problem = "truncated: only" if len(rows) < frame_count else "has"
        raise ValueError(f"BVH file '{source}': {problem} {len(rows)} frame line(s) ({last}) "
                         f"but 'Frames:' says {frame_count}")
    flat = [word for _, words in rows for word in words]
    try:
        values = np.array(flat, dtype=np.float64)
    except ValueError:
        values = None
    if values is None:
        for index, (line, words) in enumerate(rows):
            for column, word in enumerate(words):
                try:
                    float(word)
                except ValueError:
                    raise ValueError(f"BVH file '{source}', line {line}: frame {index + 1}, value {column + 1} "
                                     f"'{word[:40]}' is not a number") from None
    return values.reshape(frame_count, n_columns)


def _make_skeleton(joints: list[_Joint]) -> tuple[Skeleton, dict]:
    """Skeleton with summed-OFFSET heads and rotation orders from the channel order."""
    heads = np.zeros((len(joints), 3))
    for index, joint in enumerate(joints):  # parents come first in file order
        heads[index] = joint.offset + (heads[joint.parent] if joint.parent >= 0 else 0.0)
    rest = np.tile(np.eye(4), (len(joints), 1, 1))
    rest[:, :3, 3] = heads
    orders = tuple(_rotation_order([axis for prop, axis in joint.channels if prop == ROTATION]) for joint in joints)
    skeleton = Skeleton(tuple(j.name for j in joints), np.array([j.parent for j in joints]), rest, orders)
    end_sites = {joint.name: tuple(joint.end_sites) for joint in joints if joint.end_sites}
    return skeleton, end_sites


def _rotation_order(axes_in_file_order: list[int]) -> str:
    """Blender Euler order for rotation channels listed in multiplication order (letters reversed).

    Missing axes (joints with fewer than 3 rotation channels) have zero angles, so where they
    go does not change R; they are put first in the Blender order (applied first).
    """
    present = [_AXIS_LETTERS[axis] for axis in reversed(axes_in_file_order)]
    return "".join([letter for letter in _AXIS_LETTERS if letter not in present] + present)


def _make_channels(joints, raw: np.ndarray, source: str, rows) -> tuple[tuple[Channel, ...], np.ndarray]:
    """Channels per bone (location then rotation, by axis) and their values [units, rad]."""
    columns, channels, shift, scale = [], [], [], []
    start = 0
    for joint in joints:
        by_kind = {kind: start + k for k, kind in enumerate(joint.channels)}
        start += len(joint.channels)
        for prop in (LOCATION, ROTATION):
            for axis in range(3):
                if (prop, axis) in by_kind:
                    columns.append(by_kind[(prop, axis)])
                    channels.append(Channel(joint.name, prop, axis))
                    shift.append(joint.offset[axis] if prop == LOCATION else 0.0)
                    scale.append(1.0 if prop == LOCATION else np.pi / 180.0)
    values = raw[:, columns]
    bad = ~(np.abs(values) <= MAX_MAGNITUDE)  # NaN, infinity, or beyond what the core computes with
    if bad.any():
        frame, column = np.argwhere(bad)[0]
        raise ValueError(f"BVH file '{source}', line {rows[frame][0]}: frame {frame + 1}, channel "
                         f"{channels[column]} is {values[frame, column]:.3g}"
                         + ("" if np.isnan(values[frame, column]) or np.isinf(values[frame, column])
                            else f", beyond the supported magnitude {MAX_MAGNITUDE:.0e}"))
    return tuple(channels), (values - np.array(shift)) * np.array(scale)


def _fps_from_frame_time(frame_time: float, token: str) -> float:
    """1 / frame_time, or the integer fps whose frame time rounds to the printed ``token``."""
    fps = 1.0 / frame_time
    try:
        decimals = -Decimal(token).as_tuple().exponent
    except (InvalidOperation, TypeError):
        return fps
    nearest = round(fps)
    if nearest >= 1 and abs(1.0 / nearest - frame_time) <= 0.5 * 10.0 ** (-decimals) * (1 + 1e-9):
        return float(nearest)
    return fps


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------

def write_bvh(motion: Motion, path, *, precision: int = 6) -> None:
    """Write ``motion`` to a BVH file at ``path``; the exact inverse of :func:`read_bvh`.

    See :func:`format_bvh` for what is written. Raises ValueError naming the clip for an
    unwritable motion, or the file when it cannot be written.
    """
    text = format_bvh(motion, precision=precision)
    target = os.fspath(path)
    try:
        with open(target, "w", encoding="utf-8", newline="\n") as stream:
            stream.write(text)
    except OSError as exc:
        raise ValueError(f"BVH file '{target}': cannot be written ({exc.strerror or exc})") from exc


def format_bvh(motion: Motion, *, precision: int = 6) -> str:
    """BVH text of ``motion`` (which needs a skeleton with identity rest rotations).

    OFFSET = rest head minus the parent's rest head (10 significant digits). Per joint:
    ``Xposition Yposition Zposition`` if the bone has any location channel (missing ones
    written as location 0, i.e. position = OFFSET), then always the three rotation channels
    in the bone's rotation order (Blender "YXZ" -> "Zrotation Xrotation Yrotation"),
    missing ones 0. Values: ``precision`` decimals, rotations in degrees. Joints are written
    depth-first (children in skeleton order), which is the skeleton's own order for any
    skeleton read by :func:`read_bvh`. Leaf joints get an End Site from
    ``metadata["end_sites"]`` or, by default, a quarter of the bone's own offset (or
    1 unit up if that is zero).
    """
    skeleton = _check_writable(motion)
    order = _depth_first(skeleton)
    layout = _column_layout(motion, skeleton, order)
    hierarchy = _format_hierarchy(motion, skeleton, order, layout)
    source = np.concatenate([motion.values, np.zeros((motion.n_frames, 1))], axis=1)
    columns = np.array([column for column, _, _ in layout.columns], dtype=np.intp)
    offsets = np.array([offset for _, offset, _ in layout.columns])
    scales = np.array([scale for _, _, scale in layout.columns])
    table = source[:, columns] * scales + offsets
    row_format = " ".join([f"%.{precision}f"] * table.shape[1])
    frames = "\n".join(row_format % tuple(row) for row in table.tolist())
    frame_time = f"{1.0 / motion.fps:.10g}"
    return f"{hierarchy}MOTION\nFrames: {motion.n_frames}\nFrame Time: {frame_time}\n{frames}\n"


def with_identity_rest(motion: Motion, axes=None) -> Motion:
    """The same poses on the skeleton with identity rest rotations that BVH needs.

    Parameters
    ----------
    motion : Motion
        A clip whose skeleton has rest rotations, e.g. read from an armature that Blender's BVH
        importer made (rest = ``bone.matrix_local``); channels per bone as :func:`read_bvh` gives.
    axes : (3, 3) array, optional
        Rotation from the armature's space to the file's axes; Blender's BVH importer turns a Y-up
        file Z-up, so its inverse (the transpose of ``axis_conversion(from_forward='-Z', from_up='Y')``)
        gives back the file's own axes. Default: identity.

    Returns
    -------
    Motion
        Same channels and frames; heads ``axes @ head``; rest rotations identity; per bone, with
        ``M = axes @ Rest``, rotation ``M R M^T`` (continuous Euler angles in the bone's order [rad]) and
        location ``M loc`` [scene units].

    Notes
    -----
    Blender's importer keys ``R = Rest0^T R_bvh Rest0`` and ``loc = Rest0^T (position - offset)``
    (``import_bvh.py``) and then turns the rest, ``Rest = G Rest0``, by its axis conversion ``G``; with
    ``axes = G^T`` this is the exact inverse.
    """
    skeleton = motion.skeleton
    if skeleton is None:
        raise ValueError(f"clip '{motion.name}': has no skeleton; BVH needs one")
    axes = np.eye(3) if axes is None else np.asarray(axes, dtype=np.float64)
    if axes.shape != (3, 3) or not np.allclose(axes @ axes.T, np.eye(3), atol=1e-9):
        raise ValueError(f"clip '{motion.name}': axes must be a 3 x 3 rotation matrix")
    values = motion.values.copy()
    lookup = {channel: index for index, channel in enumerate(motion.channels)}
    for bone, name in enumerate(skeleton.bone_names):
        rest = axes @ skeleton.rest_matrices[bone, :3, :3]
        for prop in (LOCATION, ROTATION):
            columns = [lookup.get(Channel(name, prop, axis)) for axis in range(3)]
            if None in columns:
                if any(c is not None for c in columns):
                    raise ValueError(f"clip '{motion.name}': bone '{name}' has only some {prop} channels")
                continue
            if prop == LOCATION:
                values[:, columns] = values[:, columns] @ rest.T
            else:
                order = skeleton.rotation_orders[bone]
                turned = rest @ euler_to_matrix(values[:, columns], order) @ rest.T
                values[:, columns] = continuous_euler(matrix_to_euler(turned, order), order)
    rest_matrices = np.tile(np.eye(4), (skeleton.n_bones, 1, 1))
    rest_matrices[:, :3, 3] = skeleton.rest_matrices[:, :3, 3] @ axes.T
    flat = Skeleton(skeleton.bone_names, skeleton.parents, rest_matrices, skeleton.rotation_orders)
    return Motion(motion.name, values, motion.channels, motion.fps, flat, motion.frame_start, dict(motion.metadata))


def _check_writable(motion: Motion) -> Skeleton:
    skeleton = motion.skeleton
    if skeleton is None:
        raise ValueError(f"clip '{motion.name}': has no skeleton; BVH needs one")
    rotations = skeleton.rest_matrices[:, :3, :3]
    bad = np.flatnonzero(np.abs(rotations - np.eye(3)).max(axis=(1, 2)) > 1e-9)
    if bad.size:
        raise ValueError(f"clip '{motion.name}': bone '{skeleton.bone_names[bad[0]]}' has a rest rotation; "
                         "BVH needs identity rest rotations")
    known = set(skeleton.bone_names)
    for channel in motion.channels:
        if channel.bone not in known:
            raise ValueError(f"clip '{motion.name}': channel {channel} is for a bone not in the skeleton")
    return skeleton


def _depth_first(skeleton: Skeleton) -> list[int]:
    children = [[] for _ in range(skeleton.n_bones)]
    for index, parent in enumerate(skeleton.parents):
        if parent >= 0:
            children[parent].append(index)
    order, stack = [], [index for index in reversed(range(skeleton.n_bones)) if skeleton.parents[index] < 0]
    while stack:
        index = stack.pop()
        order.append(index)
        stack.extend(reversed(children[index]))
    return order


@dataclass
class _Layout:
    """Per bone its BVH channel names; per written column (source column or -1, offset, scale)."""

    names: dict[int, list[str]]
    columns: list[tuple[int, float, float]]


def _column_layout(motion: Motion, skeleton: Skeleton, order: list[int]) -> _Layout:
    lookup = {channel: index for index, channel in enumerate(motion.channels)}
    heads = skeleton.rest_matrices[:, :3, 3]
    names, columns = {}, []
    for bone in order:
        bone_name = skeleton.bone_names[bone]
        offset = heads[bone] - (heads[skeleton.parents[bone]] if skeleton.parents[bone] >= 0 else 0.0)
        names[bone] = []
        if any(Channel(bone_name, LOCATION, axis) in lookup for axis in range(3)):
            for axis, letter in enumerate(_AXIS_LETTERS):
                names[bone].append(f"{letter}position")
                columns.append((lookup.get(Channel(bone_name, LOCATION, axis), -1), float(offset[axis]), 1.0))
        for letter in reversed(skeleton.rotation_orders[bone]):
            axis = _AXIS_LETTERS.index(letter)
            names[bone].append(f"{letter}rotation")
            columns.append((lookup.get(Channel(bone_name, ROTATION, axis), -1), 0.0, 180.0 / np.pi))
    return _Layout(names, columns)


def _format_hierarchy(motion: Motion, skeleton: Skeleton, order: list[int], layout: _Layout) -> str:
    heads = skeleton.rest_matrices[:, :3, 3]
    end_sites = motion.metadata.get("end_sites", {}) if isinstance(motion.metadata, dict) else {}
    has_children = np.zeros(skeleton.n_bones, dtype=bool)
    has_children[skeleton.parents[skeleton.parents >= 0]] = True
    depth = np.zeros(skeleton.n_bones, dtype=np.intp)
    lines = ["HIERARCHY"]

    def close_until(level: int) -> None:
        while open_levels and open_levels[-1] >= level:
            lines.append("\t" * open_levels.pop() + "}")

    open_levels: list[int] = []
    for bone in order:
        parent = skeleton.parents[bone]
        depth[bone] = depth[parent] + 1 if parent >= 0 else 0
        level = int(depth[bone])
        close_until(level)
        tab = "\t" * level
        offset = heads[bone] - (heads[parent] if parent >= 0 else 0.0)
        lines += [f"{tab}{'ROOT' if parent < 0 else 'JOINT'} {skeleton.bone_names[bone]}", f"{tab}{{",
                  f"{tab}\tOFFSET {_format_vector(offset)}",
                  f"{tab}\tCHANNELS {len(layout.names[bone])} {' '.join(layout.names[bone])}"]
        if not has_children[bone]:
            for site in end_sites.get(skeleton.bone_names[bone]) or (_default_end_site(offset),):
                lines += [f"{tab}\tEnd Site", f"{tab}\t{{", f"{tab}\t\tOFFSET {_format_vector(site)}", f"{tab}\t}}"]
        open_levels.append(level)
    close_until(0)
    return "\n".join(lines) + "\n"


def _default_end_site(offset: np.ndarray) -> np.ndarray:
    length = float(np.linalg.norm(offset))
    if length < 1e-9:
        return np.array([0.0, _DEFAULT_END_SITE_LENGTH, 0.0])
    return 0.25 * np.asarray(offset, dtype=np.float64)


def _format_vector(vector) -> str:
    return " ".join(f"{float(value) + 0.0:.10g}" for value in vector)
