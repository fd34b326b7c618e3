"""Acclaim skeleton files (ASF): the skeleton types and :func:`parse_asf`.

Angles are stored in radians whatever the file's unit; lengths stay in ASF length units.
Conventions of the whole package: :mod:`core.acclaim`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .._files import read_text_file
from ..limits import MAX_MAGNITUDE
from ..motion import EULER_ORDERS

ROOT = "root"
ROTATION_DOFS = ("rx", "ry", "rz")
TRANSLATION_DOFS = ("tx", "ty", "tz")
DOF_NAMES = ROTATION_DOFS + TRANSLATION_DOFS + ("l",)
ANGLE_UNITS = {"deg": "deg", "degree": "deg", "degrees": "deg", "rad": "rad", "radian": "rad", "radians": "rad"}
_REQUIRED_BONE_KEYS = ("name", "direction", "length", "axis")


@dataclass(frozen=True)
class AcclaimUnits:
    """``:units`` of an ASF: mass and length multipliers, and the angle unit written in the file."""

    mass: float = 1.0
    length: float = 1.0
    angle: str = "deg"


@dataclass(frozen=True, eq=False)
class AsfRoot:
    """The ``:root`` section.

    Attributes
    ----------
    order : tuple of str
        The root's AMC values in file order, lower case (``("tx", "ty", "tz", "rx", "ry", "rz")``).
    axis_order : str
        Euler order of ``orientation`` (Blender spelling).
    position : (3,) float array [length units]
    orientation : (3,) float array [rad]
        Angles about X, Y, Z.
    """

    order: tuple[str, ...]
    axis_order: str
    position: np.ndarray
    orientation: np.ndarray


@dataclass(frozen=True, eq=False)
class AsfBone:
    """One ``begin ... end`` block of ``:bonedata``.

    Attributes
    ----------
    name : str
    id : int or None
    direction : (3,) float array
        In the global (rest) frame, as written (normally unit length).
    length : float [length units]
    axis : (3,) float array [rad]
        Angles about X, Y, Z of the bone's local frame C.
    axis_order : str
        Euler order of ``axis`` (Blender spelling).
    dof : tuple of str
        Degrees of freedom in AMC value order (``rx ry rz tx ty tz l``), also the order
        in which rotations are applied.
    limits : (n_dof, 2) float array
        Per dof (min, max): [rad] for rotations, [length units] otherwise; +-inf allowed.
        All infinite when the file has no ``limits``.
    parent : int
        Index of the parent in ``AsfSkeleton.bones``, -1 for a child of the root.
    """

    name: str
    id: int | None
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dof: tuple[str, ...]
    limits: np.ndarray
    parent: int

    @property
    def rotation_dofs(self) -> tuple[str, ...]:
        return tuple(d for d in self.dof if d in ROTATION_DOFS)

    @property
    def translation_dofs(self) -> tuple[str, ...]:
        return tuple(d for d in self.dof if d in TRANSLATION_DOFS)


@dataclass(frozen=True, eq=False)
class AsfSkeleton:
    """A parsed ASF file.

    ``bones`` are in file order, except that a bone listed before its parent is moved
    after it (in passes over the file order: parents always come first).
    """

    name: str
    version: str
    units: AcclaimUnits
    root: AsfRoot
    bones: tuple[AsfBone, ...]
    documentation: str = ""
    source: str = "<text>"

    @property
    def bone_names(self) -> tuple[str, ...]:
        return tuple(bone.name for bone in self.bones)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``("root",) + bone_names``: the joints of :func:`joint_positions`."""
        return (ROOT,) + self.bone_names

    @property
    def joint_parents(self) -> np.ndarray:
        """(n_joints,) int: parent joint of each joint, -1 for the root."""
        return np.array([-1] + [bone.parent + 1 for bone in self.bones], dtype=np.intp)

    def bone(self, name: str) -> AsfBone:
        for bone in self.bones:
            if bone.name == name:
                return bone
        raise ValueError(f"ASF file '{self.source}' has no bone '{name}'")

    def dof_of(self, name: str) -> tuple[str, ...]:
        """The AMC value order of joint ``name`` (the root's ``order`` for ``"root"``)."""
        return self.root.order if name == ROOT else self.bone(name).dof


def read_text(text_or_path, kind: str, source: str | None) -> tuple[str, str]:
    """(text, source name) from text (a str with a newline) or a path (str without newline, PathLike)."""
    if isinstance(text_or_path, str) and ("\n" in text_or_path or "\r" in text_or_path):
        return text_or_path, source or "<text>"
    path = os.fspath(text_or_path)
    source = source or path
    text = read_text_file(path, kind, source, fallback_encoding="latin-1")  # HDM05 headers: Latin-1 ("f\xfcr Bonn")
    return text, source


class _AsfLines:
    """The ASF as (line number, tokens) with comments removed and ``,()`` read as spaces."""

    def __init__(self, text: str, source: str):
        self.source = source
        table = str.maketrans({",": " ", "(": " ", ")": " "})
        self.lines = []
        for number, line in enumerate(text.splitlines(), start=1):
            tokens = line.split("#", 1)[0].translate(table).split()
            if tokens:
                self.lines.append((number, tokens, line))
        self.position = 0

    def error(self, message: str, line: int | None = None) -> ValueError:
        where = f", line {line}" if line is not None else ""
        return ValueError(f"ASF file '{self.source}'{where}: {message}")

    def floats(self, tokens, count: int, what: str, line: int, *, infinite: bool = False) -> np.ndarray:
        """``count`` numbers within MAX_MAGNITUDE; ``infinite``: +-inf allowed too (open limits)."""
        if len(tokens) < count:
            raise self.error(f"{what} needs {count} numbers, found {len(tokens)}", line)
        try:
            values = np.array([float(t) for t in tokens[:count]])
        except ValueError:
            raise self.error(f"{what} is not a number: {' '.join(tokens[:count])!r}", line) from None
        if np.isnan(values).any():
            raise self.error(f"{what} is NaN", line)
        huge = np.abs(values) > MAX_MAGNITUDE
        if infinite:
            huge &= np.isfinite(values)
        if huge.any():
            raise self.error(f"{what} is {values[huge][0]:.3g}, beyond the supported magnitude {MAX_MAGNITUDE:.0e}",
                             line)
        return values


def parse_asf(text_or_path, *, source: str | None = None) -> AsfSkeleton:
    """Parse an Acclaim skeleton file.

    Parameters
    ----------
    text_or_path : str or os.PathLike
        ASF text (a str containing a newline) or the path of an .asf file.
    source : str, optional
        Name used in error messages (default: the path, or ``"<text>"``).

    Returns
    -------
    AsfSkeleton
        Angles in radians, lengths in ASF length units.

    Raises
    ------
    ValueError
        Naming the file and line: unreadable, empty or binary file, a missing ``:root``,
        ``:bonedata`` or ``:hierarchy``, an unknown keyword, dof or angle unit, a bone
        without name, direction, length or axis, limits not matching the dof, duplicate
        bone names, a name in ``:hierarchy`` that is no bone, a bone with two parents or
        not connected to the root, NaN.
    """
    text, source = read_text(text_or_path, "ASF", source)
    lines = _AsfLines(text, source)
    if not lines.lines:
        raise lines.error("is empty")
    sections = _split_sections(lines)
    for required in (":root", ":bonedata"):
        if required not in sections:
            raise lines.error(f"has no {required} section")
    units = _parse_units(lines, sections.get(":units", (None, [])))
    root = _parse_root(lines, sections[":root"], units)
    blocks = _parse_bonedata(lines, sections[":bonedata"], units)
    if blocks and ":hierarchy" not in sections:
        raise lines.error("has no :hierarchy section")
    parents = _parse_hierarchy(lines, sections.get(":hierarchy", (None, [])), [b["name"] for b in blocks])
    bones = _ordered_bones(blocks, parents)
    header = sections.get(":name", (None, []))[1]
    version = sections.get(":version", (None, []))[1]
    documentation = "\n".join(raw.strip() for _, _, raw in sections.get(":documentation", (None, []))[1])
    return AsfSkeleton(name=" ".join(header[0][1]) if header else "",
                       version=" ".join(version[0][1]) if version else "", units=units, root=root, bones=bones,
                       documentation=documentation, source=source)


def _split_sections(lines: _AsfLines) -> dict:
    """{':keyword': (line number, [(line, tokens, raw), ...])}; a keyword's own arguments form its first entry."""
    sections = {}
    current = None
    for number, tokens, raw in lines.lines:
        if tokens[0].startswith(":"):
            keyword = tokens[0].lower()
            if keyword in sections:
                raise lines.error(f"section {keyword} appears twice", number)
            current = sections[keyword] = (number, [])
            if len(tokens) > 1:
                current[1].append((number, tokens[1:], raw))
        elif current is None:
            raise lines.error(f"text before the first section keyword: {raw.strip()[:40]!r}", number)
        else:
            current[1].append((number, tokens, raw))
    return sections


def _parse_units(lines: _AsfLines, section) -> AcclaimUnits:
    values = {"mass": 1.0, "length": 1.0, "angle": "deg"}
    for number, tokens, _ in section[1]:
        key = tokens[0].lower()
        if key not in values or len(tokens) != 2:
            raise lines.error(f":units line {' '.join(tokens)!r} is not 'mass|length <number>' or 'angle deg|rad'",
                              number)
        if key == "angle":
            if tokens[1].lower() not in ANGLE_UNITS:
                raise lines.error(f"unknown angle unit {tokens[1]!r}; expected deg or rad", number)
            values["angle"] = ANGLE_UNITS[tokens[1].lower()]
        else:
            value = float(lines.floats(tokens[1:], 1, f"units {key}", number)[0])
            if not (np.isfinite(value) and value > 0):
                raise lines.error(f"units {key} must be a positive number, got {tokens[1]}", number)
            values[key] = value
    return AcclaimUnits(**values)


def _angles(values: np.ndarray, units: AcclaimUnits) -> np.ndarray:
    return np.deg2rad(values) if units.angle == "deg" else values


def _euler_order(lines: _AsfLines, token: str, number: int) -> str:
    order = token.upper()
    if order not in EULER_ORDERS:
        raise lines.error(f"rotation order {token!r} is not a permutation of XYZ", number)
    return order


def _parse_root(lines: _AsfLines, section, units: AcclaimUnits) -> AsfRoot:
    number0, entries = section
    fields = {}
    for number, tokens, _ in entries:
        key = tokens[0].lower()
        if key in fields:
            raise lines.error(f"root {key} given twice", number)
        if key == "order":
            order = tuple(t.lower() for t in tokens[1:])
            bad = [t for t in order if t not in ROTATION_DOFS + TRANSLATION_DOFS]
            if bad or len(set(order)) != len(order):
                raise lines.error(f"root order {' '.join(tokens[1:])!r} must list distinct TX TY TZ RX RY RZ", number)
            fields[key] = order
        elif key == "axis":
            if len(tokens) != 2:
                raise lines.error("root axis must be one rotation order such as XYZ", number)
            fields[key] = _euler_order(lines, tokens[1], number)
        elif key in ("position", "orientation"):
            fields[key] = lines.floats(tokens[1:], 3, f"root {key}", number)
        else:
            raise lines.error(f"unknown root keyword {tokens[0]!r}", number)
    if "order" not in fields:
        raise lines.error("root has no 'order' line", number0)
    return AsfRoot(order=fields["order"], axis_order=fields.get("axis", "XYZ"),
                   position=fields.get("position", np.zeros(3)),
                   orientation=_angles(fields.get("orientation", np.zeros(3)), units))


def _parse_bonedata(lines: _AsfLines, section, units: AcclaimUnits) -> list[dict]:
    """One dict per begin/end block: name, id, direction, length, axis, axis_order, dof, limits, line."""
    blocks, block = [], None
    entries = section[1]
    index = 0
    while index < len(entries):
        number, tokens, _ = entries[index]
        index += 1
        key = tokens[0].lower()
        if key == "begin":
            if block is not None:
                raise lines.error("'begin' inside a bone block (missing 'end')", number)
            block = {"line": number}
        elif block is None:
            raise lines.error(f"{tokens[0]!r} outside a begin/end bone block", number)
        elif key == "end":
            blocks.append(_finish_bone(lines, block, number, units))
            block = None
        elif key == "limits":
            values = tokens[1:]
            while index < len(entries) and _is_number(entries[index][1][0]):
                values += entries[index][1]
                index += 1
            block["limits"] = (number, values)
        else:
            _bone_field(lines, block, key, tokens, number)
    if block is not None:
        raise lines.error(f"bone block starting at line {block['line']} has no 'end' (truncated file?)")
    names = [b["name"] for b in blocks]
    for position, name in enumerate(names):
        if name in names[:position] or name.lower() == ROOT:
            raise lines.error(f"bone name {name!r} is used twice" if name.lower() != ROOT
                              else "a bone may not be named 'root'", blocks[position]["line"])
    return blocks


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _bone_field(lines: _AsfLines, block: dict, key: str, tokens, number: int) -> None:
    if key in block:
        raise lines.error(f"bone field {key!r} given twice", number)
    if key == "id":
        value = float(lines.floats(tokens[1:], 1, "bone id", number)[0])
        if not value.is_integer():
            raise lines.error(f"bone id must be a whole number, found {tokens[1]!r}", number)
        block[key] = int(value)
    elif key == "name":
        if len(tokens) != 2:
            raise lines.error("bone name must be one word", number)
        block[key] = tokens[1]
    elif key == "direction":
        block[key] = lines.floats(tokens[1:], 3, "bone direction", number)
    elif key == "length":
        block[key] = float(lines.floats(tokens[1:], 1, "bone length", number)[0])
    elif key == "axis":
        if len(tokens) != 5:
            raise lines.error("bone axis must be three angles and a rotation order (axis 0 0 20 XYZ)", number)
        block[key] = lines.floats(tokens[1:4], 3, "bone axis", number)
        block["axis_order"] = _euler_order(lines, tokens[4], number)
    elif key == "dof":
        dof = tuple(t.lower() for t in tokens[1:])
        bad = [t for t in dof if t not in DOF_NAMES]
        if bad or len(set(dof)) != len(dof):
            raise lines.error(f"dof {' '.join(tokens[1:])!r} must list distinct rx ry rz tx ty tz l", number)
        block[key] = dof
    elif key in ("bodymass", "cofmass"):
        block[key] = float(lines.floats(tokens[1:], 1, f"bone {key}", number)[0])
    else:
        raise lines.error(f"unknown bone keyword {tokens[0]!r}", number)


def _finish_bone(lines: _AsfLines, block: dict, end_line: int, units: AcclaimUnits) -> dict:
    missing = [key for key in _REQUIRED_BONE_KEYS if key not in block]
    if missing:
        what = f"bone '{block['name']}'" if "name" in block else f"bone block at line {block['line']}"
        raise lines.error(f"{what} has no {', '.join(missing)}", end_line)
    if not np.isfinite(block["direction"]).all() or not np.isfinite(block["length"]) or block["length"] < 0:
        raise lines.error(f"bone '{block['name']}' needs a finite direction and a length >= 0", block["line"])
    dof = block.get("dof", ())
    limits = np.full((len(dof), 2), [-np.inf, np.inf])
    if "limits" in block:
        number, tokens = block["limits"]
        if len(tokens) != 2 * len(dof):
            raise lines.error(f"bone '{block['name']}' has {len(dof)} dof but {len(tokens)} limit values "
                              f"(expected {2 * len(dof)})", number)
        limits = lines.floats(tokens, len(tokens), "bone limits", number, infinite=True).reshape(-1, 2)
        rotations = np.array([d in ROTATION_DOFS for d in dof], dtype=bool)
        limits[rotations] = _angles(limits[rotations], units)
    block["dof"] = dof
    block["limits"] = limits
    block["axis"] = _angles(block["axis"], units)
    return block


def _parse_hierarchy(lines: _AsfLines, section, names: list[str]) -> dict:
    """{bone name: parent name} from ``:hierarchy``; every bone must hang from the root."""
    entries = section[1]
    parents = {}
    known = set(names) | {ROOT}
    inside = False
    for number, tokens, _ in entries:
        word = tokens[0].lower()
        if word == "begin" and len(tokens) == 1:
            inside = True
            continue
        if word == "end" and len(tokens) == 1:
            inside = False
            continue
        if not inside:
            raise lines.error(f":hierarchy line {' '.join(tokens)!r} outside begin/end", number)
        for name in tokens:
            if name not in known:
                raise lines.error(f":hierarchy names unknown bone '{name}'", number)
        for child in tokens[1:]:
            if child == ROOT:
                raise lines.error("the root cannot be a child in :hierarchy", number)
            if child in parents:
                raise lines.error(f"bone '{child}' has two parents in :hierarchy "
                                  f"('{parents[child]}' and '{tokens[0]}')", number)
            parents[child] = tokens[0]
    if inside:
        raise lines.error(":hierarchy has no 'end' (truncated file?)")
    for name in names:
        ancestor, seen = name, set()
        while ancestor != ROOT:
            if ancestor not in parents or ancestor in seen:
                line = section[0]
                raise lines.error(f"bone '{name}' is not connected to the root in :hierarchy", line)
            seen.add(ancestor)
            ancestor = parents[ancestor]
    return parents


def _ordered_bones(blocks: list[dict], parents: dict) -> tuple[AsfBone, ...]:
    """AsfBones in file order, each bone moved after its parent where the file lists it earlier."""
    placed, order, remaining = {ROOT}, [], list(blocks)
    while remaining:  # terminates: _parse_hierarchy checked that every bone hangs from the root
        for block in remaining:
            if parents[block["name"]] in placed:
                order.append(block)
                placed.add(block["name"])
        remaining = [b for b in remaining if b["name"] not in placed]
    index = {b["name"]: i for i, b in enumerate(order)}
    return tuple(AsfBone(name=b["name"], id=b.get("id"), direction=b["direction"], length=b["length"],
                         axis=b["axis"], axis_order=b["axis_order"], dof=b["dof"], limits=b["limits"],
                         parent=-1 if parents[b["name"]] == ROOT else index[parents[b["name"]]])
                 for b in order)
