"""Acclaim motion files (AMC): :class:`AmcMotion` and :func:`parse_amc` of an ASF skeleton."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..limits import MAX_MAGNITUDE
from .asf import ROOT, ROTATION_DOFS, AsfSkeleton, read_text


@dataclass(frozen=True, eq=False)
class AmcMotion:
    """A parsed AMC file of one skeleton.

    Attributes
    ----------
    frames : (n_frames,) int array
        Frame numbers as written (consecutive, normally from 1).
    values : dict of str -> (n_frames, n_dof) float array
        Per joint (``"root"`` and every bone with dof) the values in the joint's dof order:
        rotations [rad], translations and ``l`` [length units].
    angle_unit : str
        ``"deg"`` or ``"rad"``: the unit of the angles in the file.
    fully_specified : bool
        The file had ``:FULLY-SPECIFIED``.
    source : str
    """

    frames: np.ndarray
    values: dict
    angle_unit: str
    fully_specified: bool = True
    source: str = "<text>"

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])


def parse_amc(text_or_path, skeleton: AsfSkeleton, *, source: str | None = None) -> AmcMotion:
    """Parse an Acclaim motion file of ``skeleton``.

    Parameters
    ----------
    text_or_path : str or os.PathLike
        AMC text (a str containing a newline) or the path of an .amc file.
    skeleton : AsfSkeleton
    source : str, optional
        Name used in error messages.

    Returns
    -------
    AmcMotion
        Angles in radians (the file's ``:DEGREES`` / ``:RADIANS``, else the ASF's angle
        unit), lengths in ASF units.

    Raises
    ------
    ValueError
        Naming the file and line: unreadable, empty, binary or truncated file, no frames,
        frame numbers that do not count up by one, a bone the skeleton lacks, a bone
        given twice in a frame or missing from a frame, a wrong number of values for a
        bone's dof, a value that is not a number, NaN or infinity.

    Notes
    -----
    The whole body is tokenised at once and, when every frame lists the same bones in
    the same order (the normal case), converted with one numpy call; otherwise a
    line-by-line pass parses it or finds the first error and its line.
    """
    text, source = read_text(text_or_path, "AMC", source)
    lines = text.splitlines()
    body_start, angle_unit, fully_specified = _amc_header(lines, skeleton, source)
    if body_start == len(lines):
        raise ValueError(f"AMC file '{source}': has no frames" + (" (empty file)" if not text.strip() else ""))
    dof = {ROOT: skeleton.root.order}
    dof.update({bone.name: bone.dof for bone in skeleton.bones})
    body = "\n".join(lines[body_start:])
    parsed = _amc_bulk(body, dof) if "#" not in body and ":" not in body else None
    if parsed is None:
        parsed = _amc_lines(lines, body_start, dof, source)
    frames, values = parsed
    factor = np.pi / 180.0 if angle_unit == "deg" else 1.0
    for name, array in values.items():
        rotations = [i for i, d in enumerate(dof[name]) if d in ROTATION_DOFS]
        array[:, rotations] *= factor
        array.setflags(write=False)
    frames.setflags(write=False)
    return AmcMotion(frames=frames, values=values, angle_unit=angle_unit, fully_specified=fully_specified,
                     source=source)


def _amc_header(lines: list[str], skeleton: AsfSkeleton, source: str) -> tuple[int, str, bool]:
    """(index of the first body line, angle unit, fully specified) from the comment/keyword lines."""
    angle_unit, fully_specified = skeleton.units.angle, False
    for index, line in enumerate(lines):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if not stripped.startswith(":"):
            return index, angle_unit, fully_specified
        keyword = stripped.split()[0].upper()
        if keyword == ":FULLY-SPECIFIED":
            fully_specified = True
        elif keyword in (":DEGREES", ":RADIANS"):
            angle_unit = "deg" if keyword == ":DEGREES" else "rad"
        else:
            raise ValueError(f"AMC file '{source}', line {index + 1}: unknown keyword {keyword!r}")
    return len(lines), angle_unit, fully_specified


def _amc_bulk(body: str, dof: dict):
    """(frames, values) when every frame repeats frame 1's layout exactly; None otherwise."""
    tokens = body.split()
    names, widths, position = [], [], 1
    while position < len(tokens) and tokens[position] in dof and tokens[position] not in names:
        width = len(dof[tokens[position]])
        names.append(tokens[position])
        widths.append(width)
        position += 1 + width
    per_frame = position
    missing = [name for name, d in dof.items() if d and name not in names]
    if missing or not names or len(tokens) % per_frame:
        return None
    table = np.array(tokens).reshape(-1, per_frame)
    starts = np.cumsum([1] + [1 + w for w in widths[:-1]])
    if not (table[:, starts] == np.array(names)).all():
        return None
    try:
        frames = table[:, 0].astype(np.int64)
        columns = {name: table[:, s + 1:s + 1 + w].astype(np.float64) for name, s, w in zip(names, starts, widths)}
    except ValueError:
        return None
    if not np.array_equal(frames, frames[0] + np.arange(frames.size)):
        return None
    if not all((np.abs(array) <= MAX_MAGNITUDE).all() for array in columns.values()):  # NaN, inf, huge
        return None
    return frames, {name: columns.get(name, np.zeros((frames.size, 0))) for name in dof
                    if name in columns or not dof[name]}


def _amc_lines(lines: list[str], body_start: int, dof: dict, source: str):
    """(frames, values) by a line-by-line pass that names the line of the first error."""
    def error(message, index):
        return ValueError(f"AMC file '{source}', line {index + 1}: {message}")

    required = [name for name, d in dof.items() if d]
    frames, rows, current = [], {name: [] for name in dof}, None
    last_index = body_start

    def close_frame(index):
        absent = [name for name in required if name not in current]
        if absent:
            raise error(f"frame {frames[-1]} has no line for bone '{absent[0]}'"
                        + (" (truncated file?)" if index >= len(lines) else ""), min(index, len(lines) - 1))
        for name in dof:
            rows[name].append(current.get(name, ()))

    for index in range(body_start, len(lines)):
        tokens = lines[index].split()
        if not tokens or tokens[0].startswith("#"):
            continue
        last_index = index
        if len(tokens) == 1 and tokens[0].lstrip("+-").isdigit():
            number = int(tokens[0])
            if current is not None:
                close_frame(index)
                if number != frames[-1] + 1:
                    raise error(f"frame number {number} follows frame {frames[-1]} (expected {frames[-1] + 1})",
                                index)
            frames.append(number)
            current = {}
            continue
        name = tokens[0]
        if current is None:
            raise error(f"expected a frame number, found {lines[index].strip()[:40]!r}", index)
        if name not in dof:
            raise error(f"frame {frames[-1]} names bone '{name}', which the skeleton does not have", index)
        if name in current:
            raise error(f"frame {frames[-1]} gives bone '{name}' twice", index)
        expected = len(dof[name])
        if len(tokens) - 1 != expected:
            raise error(f"bone '{name}' has {len(tokens) - 1} values in frame {frames[-1]}, expected {expected} "
                        f"({' '.join(dof[name]) or 'no dof'})", index)
        try:
            values = tuple(float(t) for t in tokens[1:])
        except ValueError:
            raise error(f"bone '{name}' in frame {frames[-1]} has a value that is not a number", index) from None
        if not np.isfinite(values).all():
            raise error(f"bone '{name}' in frame {frames[-1]} has a NaN or infinite value", index)
        if max(map(abs, values), default=0.0) > MAX_MAGNITUDE:
            raise error(f"bone '{name}' in frame {frames[-1]} has a value beyond the supported magnitude "
                        f"{MAX_MAGNITUDE:.0e}", index)
        current[name] = values
    if current is None:
        raise error("has no frames", last_index)
    close_frame(len(lines))
    values = {name: np.array(r, dtype=np.float64).reshape(len(frames), len(dof[name]))
              for name, r in rows.items()}
    return np.array(frames, dtype=np.int64), values
