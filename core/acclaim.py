"""Acclaim ASF/AMC motion capture (CMU, HDM05): parser, reference forward kinematics, and Motion conversion.

Pure numpy; never imports bpy. :func:`parse_asf` reads a skeleton, :func:`parse_amc` a
motion of that skeleton, :func:`forward_kinematics` / :func:`joint_positions` place the
joints exactly as the Acclaim definition does, and :func:`armature_rest` /
:func:`to_motion` give the Blender armature (rest frames) and pose channels that
reproduce that forward kinematics.

Conventions
-----------
* Angles are stored in radians whatever the file's unit (``:units angle deg`` in the ASF,
  ``:DEGREES`` / ``:RADIANS`` in the AMC); lengths stay in ASF length units unless a
  ``scale`` is given. ``1 length unit = 1 / units.length inch``, so
  :func:`metres_per_unit` is ``0.0254 / units.length`` (HDM05 and CMU: ``length 0.45``,
  one unit = 5.644 cm).
* Euler orders use Blender's spelling: the letters in the order the rotations are
  applied, so ``"XYZ"`` means R = Rz @ Ry @ Rx. An ASF ``axis 0 0 20 XYZ`` is
  ``C = Rz(20) Ry(0) Rx(0)``; a dof list ``rx rz`` is ``M = Rz(rz) Rx(rx)``; the root's
  ``order TX TY TZ RX RY RZ`` gives root rotations in order ``"XYZ"`` (about fixed axes).
* Forward kinematics (column vectors, world = the ASF's global frame, Y up):
  ``L = C M C^-1`` per bone, ``W[b] = W[parent] L[b]``; the root has
  ``C = orientation`` (Euler in the root's ``axis`` order) and starts at
  ``position + (tx, ty, tz)``; a bone starts where its parent ends and ends at
  ``start + W[b] direction (length + l)``; bone translation dofs move the start by
  ``W[parent] C (tx, ty, tz)``.
* Joints are numbered ``0`` = root, ``1 + i`` = ``skeleton.bones[i]``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ._files import read_text_file
from .kinematics import continuous_euler, euler_to_matrix, matrix_to_euler
from .motion import EULER_ORDERS, LOCATION, ROTATION, Channel, Motion, Skeleton

ROOT = "root"
METRES_PER_INCH = 0.0254
ROTATION_DOFS = ("rx", "ry", "rz")
TRANSLATION_DOFS = ("tx", "ty", "tz")
DOF_NAMES = ROTATION_DOFS + TRANSLATION_DOFS + ("l",)
_ANGLE_UNITS = {"deg": "deg", "degree": "deg", "degrees": "deg", "rad": "rad", "radian": "rad", "radians": "rad"}
_REQUIRED_BONE_KEYS = ("name", "direction", "length", "axis")
_ROOT_TAIL_FRACTION = 0.5  # root tail length, as a fraction of the mean bone length
_MIN_BONE_LENGTH = 1e-4  # fraction of the mean bone length below which a bone gets a small tail


# --- data ---------------------------------------------------------------------------------------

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


@dataclass(frozen=True, eq=False)
class AcclaimPose:
    """Forward kinematics of an AMC motion, per frame and joint (joint 0 = root).

    Attributes
    ----------
    joint_names : tuple of str, (n_joints,)
    parents : (n_joints,) int array, -1 for the root
    starts : (n_frames, n_joints, 3) float array [scaled length units]
        Where each joint's bone starts (the root: its position).
    ends : (n_frames, n_joints, 3) float array
        Where each bone ends (the root: equal to its start).
    rotations : (n_frames, n_joints, 3, 3) float array
        Global rotation ``W`` of each joint relative to the rest pose (identity at rest).
    """

    joint_names: tuple[str, ...]
    parents: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    rotations: np.ndarray


@dataclass(frozen=True, eq=False)
class AcclaimRest:
    """A Blender armature for an ASF skeleton: bone ``"root"`` then the ASF bones.

    Attributes
    ----------
    skeleton : Skeleton
        Bone names, parents and armature-space rest matrices (Y axis head -> tail, roll as
        in :func:`armature_rest`), with the rotation orders the pose channels use.
    tails : (n_bones, 3) float array [scaled length units]
    connected : (n_bones,) bool array
        The bone's head is its parent's tail and it has no translation dof.
    """

    skeleton: Skeleton
    tails: np.ndarray
    connected: np.ndarray


# --- reading ------------------------------------------------------------------------------------

def _read_text(text_or_path, kind: str, source: str | None) -> tuple[str, str]:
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

    def floats(self, tokens, count: int, what: str, line: int) -> np.ndarray:
        if len(tokens) < count:
            raise self.error(f"{what} needs {count} numbers, found {len(tokens)}", line)
        try:
            values = np.array([float(t) for t in tokens[:count]])
        except ValueError:
            raise self.error(f"{what} is not a number: {' '.join(tokens[:count])!r}", line) from None
        if np.isnan(values).any():
            raise self.error(f"{what} is NaN", line)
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
    text, source = _read_text(text_or_path, "ASF", source)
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
                       version=" ".join(version[0][1]) if version else "", units=units, root=root, bones=bones, documentation=documentation, source=source)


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
            if tokens[1].lower() not in _ANGLE_UNITS:
                raise lines.error(f"unknown angle unit {tokens[1]!r}; expected deg or rad", number)
            values["angle"] = _ANGLE_UNITS[tokens[1].lower()]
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
        block[key] = int(lines.floats(tokens[1:], 1, "bone id", number)[0])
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
        limits = lines.floats(tokens, len(tokens), "bone limits", number).reshape(-1, 2)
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


# --- AMC ----------------------------------------------------------------------------------------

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
    text, source = _read_text(text_or_path, "AMC", source)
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
    if not all(np.isfinite(array).all() for array in columns.values()):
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
        current[name] = values
    if current is None:
        raise error("has no frames", last_index)
    close_frame(len(lines))
    values = {name: np.array(r, dtype=np.float64).reshape(len(frames), len(dof[name]))
              for name, r in rows.items()}
    return np.array(frames, dtype=np.int64), values


# --- forward kinematics ---------------------------------------------------------------------------

def metres_per_unit(skeleton: AsfSkeleton) -> float:
    """Metres per ASF length unit: one unit is ``1 / units.length`` inch (HDM05, CMU: 0.45 -> 0.05644 m)."""
    return METRES_PER_INCH / skeleton.units.length


def _axis_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """C: (3, 3) rotation of Euler ``angles`` [rad] (about X, Y, Z) in ``order`` (Blender semantics)."""
    return euler_to_matrix(angles, order)


def _dof_rotation(values: np.ndarray, dof: tuple[str, ...]) -> np.ndarray:
    """M: (n_frames, 3, 3) rotation of a joint's dof values, applied in dof order."""
    angles = np.zeros((values.shape[0], 3))
    letters = ""
    for column, name in enumerate(dof):
        if name in ROTATION_DOFS:
            angles[:, ROTATION_DOFS.index(name)] = values[:, column]
            letters += name[1].upper()
    return euler_to_matrix(angles, _complete_order(letters))


def _complete_order(letters: str) -> str:
    """A Blender Euler order starting with ``letters`` (the applied axes), the others after in XYZ order."""
    return letters + "".join(axis for axis in "XYZ" if axis not in letters)


def _dof_vector(values: np.ndarray, dof: tuple[str, ...], names: tuple[str, ...]) -> np.ndarray:
    """(n_frames, len(names)) the columns of ``names`` among a joint's dof values (0 where absent)."""
    out = np.zeros((values.shape[0], len(names)))
    for column, name in enumerate(dof):
        if name in names:
            out[:, names.index(name)] = values[:, column]
    return out


def _check_motion(skeleton: AsfSkeleton, motion: AmcMotion) -> None:
    for name in skeleton.joint_names:
        width = len(skeleton.dof_of(name))
        array = motion.values.get(name)
        if array is None or array.shape != (motion.n_frames, width):
            raise ValueError(f"AMC motion '{motion.source}' does not fit ASF skeleton '{skeleton.source}': "
                             f"joint '{name}' needs {width} values per frame")


def local_rotations(skeleton: AsfSkeleton, motion: AmcMotion) -> np.ndarray:
    """(n_frames, n_joints, 3, 3) ``L = C M C^-1`` of every joint, in the global rest frame."""
    _check_motion(skeleton, motion)
    out = np.empty((motion.n_frames, len(skeleton.joint_names), 3, 3))
    root = skeleton.root
    frames = [(root.orientation, root.axis_order, root.order, ROOT)]
    frames += [(bone.axis, bone.axis_order, bone.dof, bone.name) for bone in skeleton.bones]
    for joint, (axis, axis_order, dof, name) in enumerate(frames):
        c = _axis_matrix(axis, axis_order)
        out[:, joint] = c @ _dof_rotation(motion.values[name], dof) @ c.T
    return out


def forward_kinematics(skeleton: AsfSkeleton, motion: AmcMotion, *, scale: float = 1.0) -> AcclaimPose:
    """Joint placements of every frame by the Acclaim definition (module docstring, "Conventions").

    Parameters
    ----------
    skeleton : AsfSkeleton
    motion : AmcMotion
        Parsed with ``skeleton``.
    scale : float
        Multiplies every length; ``metres_per_unit(skeleton)`` gives metres.

    Returns
    -------
    AcclaimPose
        ``starts``/``ends`` (n_frames, n_joints, 3) [ASF units * scale], ``rotations``
        (n_frames, n_joints, 3, 3); joint 0 is the root, joint 1 + i is ``skeleton.bones[i]``.
    """
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale}")
    rotations = local_rotations(skeleton, motion)
    n_frames, n_joints = motion.n_frames, len(skeleton.joint_names)
    starts = np.empty((n_frames, n_joints, 3))
    ends = np.empty((n_frames, n_joints, 3))
    root = skeleton.root
    translation = _dof_vector(motion.values[ROOT], root.order, TRANSLATION_DOFS)
    starts[:, 0] = ends[:, 0] = scale * (root.position + translation)
    for index, bone in enumerate(skeleton.bones):
        joint, parent = index + 1, bone.parent + 1
        values = motion.values[bone.name]
        parent_rotation = rotations[:, parent].copy()
        rotations[:, joint] = parent_rotation @ rotations[:, joint]
        start = ends[:, parent]
        if bone.translation_dofs:
            c = _axis_matrix(bone.axis, bone.axis_order)
            offset = _dof_vector(values, bone.dof, TRANSLATION_DOFS) @ c.T
            start = start + scale * np.einsum("fij,fj->fi", parent_rotation, offset)
        length = bone.length + (_dof_vector(values, bone.dof, ("l",))[:, 0] if "l" in bone.dof else 0.0)
        starts[:, joint] = start
        ends[:, joint] = start + scale * np.einsum("fij,j->fi", rotations[:, joint], bone.direction) \
            * np.reshape(length, (-1, 1))
    return AcclaimPose(joint_names=skeleton.joint_names, parents=skeleton.joint_parents,
                       starts=starts, ends=ends, rotations=rotations)


def joint_positions(skeleton: AsfSkeleton, motion: AmcMotion, *, scale: float = 1.0) -> np.ndarray:
    """(n_frames, n_joints, 3) where each joint's bone starts (joint 0: root); see :func:`forward_kinematics`."""
    return forward_kinematics(skeleton, motion, scale=scale).starts


# --- Blender armature and pose channels --------------------------------------------------------

# Blender bone axes (X, Y, Z) as signed axes of the ASF frame C, by which C axis lies nearest the
# bone direction (index, sign): the nearest becomes Y; the relabelling is a proper rotation and
# keeps Blender X on a positive C axis.
_RELABEL = {
    (0, 1): ((2, 0, 1), (1, 1, 1)), (0, -1): ((2, 0, 1), (1, -1, -1)),
    (1, 1): ((0, 1, 2), (1, 1, 1)), (1, -1): ((0, 1, 2), (1, -1, -1)),
    (2, 1): ((1, 2, 0), (1, 1, 1)), (2, -1): ((1, 2, 0), (1, -1, -1)),
}


def _rest_frame(c: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    """(F, axes): a bone's rest rotation (Y along ``direction``) and which C axis each of its X, Y, Z labels."""
    norm = np.linalg.norm(direction)
    if norm == 0.0:
        return c.copy(), (0, 1, 2)
    y = direction / norm
    dots = c.T @ y
    nearest = int(np.argmax(np.abs(dots)))
    axes, signs = _RELABEL[(nearest, 1 if dots[nearest] > 0 else -1)]
    frame = c[:, list(axes)] * np.array(signs, dtype=np.float64)
    return _rotation_between(frame[:, 1], y) @ frame, axes


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``u`` to unit vector ``v`` (|angle| < 90 degrees here)."""
    axis = np.cross(u, v)
    cos = float(np.dot(u, v))
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + cos)


def _native_order(dof: tuple[str, ...], axes: tuple[int, ...]) -> str:
    """Blender Euler order of a bone whose X, Y, Z label C axes ``axes``: its rotation dofs, relabelled."""
    letters = "".join("XYZ"[axes.index(ROTATION_DOFS.index(d))] for d in dof if d in ROTATION_DOFS)
    return _complete_order(letters)


def _check_rotation_order(rotation_order: str | None) -> None:
    if rotation_order is not None and rotation_order not in EULER_ORDERS:
        raise ValueError(f"rotation_order {rotation_order!r} is not None (native) or one of {EULER_ORDERS}")


def armature_rest(skeleton: AsfSkeleton, *, scale: float = 1.0, rotation_order: str | None = None) -> AcclaimRest:
    """The Blender armature of an ASF skeleton: bone ``"root"``, then one bone per ASF bone.

    Parameters
    ----------
    skeleton : AsfSkeleton
    scale : float
        Multiplies every length (``metres_per_unit(skeleton)`` for metres).
    rotation_order : str, optional
        Euler order of every bone's pose rotation; None: each bone's native order (below).

    Returns
    -------
    AcclaimRest
        Armature space = the ASF global frame (Y up), scaled.

    Notes
    -----
    * A bone's head is its start and its tail its end in the rest pose; a bone shorter
      than 1e-4 of the mean bone length gets a tail of that length along its rest Y axis.
    * The root bone starts at ``position``, its rest rotation is the root's ``orientation``
      frame C, and its tail lies along C's Y axis, half the mean bone length away.
    * Rest rotation (roll) of a bone: the ASF frame C with its axes relabelled so that the
      axis nearest the bone direction (+-) becomes Blender's Y (a proper signed permutation,
      Blender X on a positive C axis), then tilted by the smallest rotation that puts Y
      exactly on the direction. When the direction lies along a C axis (as in CMU and
      HDM05 files), ``inv(rest) L rest`` is the dof rotation M with relabelled axes, so the
      native order (the dof letters relabelled, missing axes after) keys each dof in one
      channel (up to sign) and the other channels stay 0.
    """
    _check_rotation_order(rotation_order)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale}")
    lengths = np.array([bone.length * np.linalg.norm(bone.direction) for bone in skeleton.bones])
    mean_length = scale * (lengths[lengths > 0].mean() if (lengths > 0).any() else 1.0)
    root = skeleton.root
    c_root = _axis_matrix(root.orientation, root.axis_order)
    n_bones = 1 + len(skeleton.bones)
    rest = np.tile(np.eye(4), (n_bones, 1, 1))
    tails = np.empty((n_bones, 3))
    rest[0, :3, :3] = c_root
    rest[0, :3, 3] = scale * root.position
    tails[0] = rest[0, :3, 3] + c_root[:, 1] * _ROOT_TAIL_FRACTION * mean_length
    ends = np.empty((n_bones, 3))
    ends[0] = rest[0, :3, 3]
    orders = [_complete_order("".join(d[1].upper() for d in root.order if d in ROTATION_DOFS))]
    connected = np.zeros(n_bones, dtype=bool)
    for index, bone in enumerate(skeleton.bones):
        joint, parent = index + 1, bone.parent + 1
        frame, axes = _rest_frame(_axis_matrix(bone.axis, bone.axis_order), bone.direction)
        head = ends[parent]
        ends[joint] = head + scale * bone.length * bone.direction
        rest[joint, :3, :3], rest[joint, :3, 3] = frame, head
        too_short = np.linalg.norm(ends[joint] - head) < _MIN_BONE_LENGTH * mean_length
        tails[joint] = head + frame[:, 1] * _MIN_BONE_LENGTH * mean_length if too_short else ends[joint]
        orders.append(_native_order(bone.dof, axes))
        connected[joint] = parent > 0 and not bone.translation_dofs and np.array_equal(head, tails[parent])
    if rotation_order is not None:
        orders = [rotation_order] * n_bones
    parents = np.array([-1] + [bone.parent + 1 for bone in skeleton.bones], dtype=np.intp)
    return AcclaimRest(skeleton=Skeleton(skeleton.joint_names, parents, rest, tuple(orders)),
                       tails=tails, connected=connected)


def to_motion(skeleton: AsfSkeleton, motion: AmcMotion, *, scale: float = 1.0, rotation_order: str | None = None,
              name: str | None = None, fps: float = 120.0, frame_start: int = 1,
              rest: AcclaimRest | None = None) -> Motion:
    """The AMC motion as pose channels of the :func:`armature_rest` armature.

    Parameters
    ----------
    skeleton, motion : AsfSkeleton, AmcMotion
    scale : float
        Multiplies every length, as in :func:`armature_rest`.
    rotation_order : str, optional
        Euler order of every bone; None: native per bone. Ignored when ``rest`` is given.
    name : str, optional
        Clip name (default: the AMC file name without extension).
    fps : float
        Frame rate [Hz]; AMC files do not store it (CMU and HDM05: 120).
    frame_start : int
        First frame of the clip.
    rest : AcclaimRest, optional
        The armature to pose (default ``armature_rest(skeleton, scale=scale, rotation_order=...)``).

    Returns
    -------
    Motion
        With ``rest.skeleton``. Channels: root location (when the root has translation
        dofs) and rotation, then per bone its location (translation dofs) and rotation
        (rotation dofs), Euler [rad] in the bone's order, continuous over time. Bones
        without such dofs have no channels. Their Motion forward kinematics
        (``core.kinematics.joint_positions``) reproduces :func:`joint_positions`.

    Raises
    ------
    ValueError
        A motion that does not fit the skeleton, or a bone with a non-zero ``l`` (stretch) dof,
        which pose location and rotation cannot express.

    Notes
    -----
    With F the rest rotation of a bone and L its ASF rotation ``C M C^-1``, the pose
    rotation is ``inv(F) L F`` (as Blender's BVH importer does): then the bone's
    armature-space rotation is ``W_asf F``. Translations t (in the ASF frame for the root,
    in the bone's C frame otherwise) become pose locations ``inv(F) t`` (``inv(F) C t``).
    """
    if rest is None:
        rest = armature_rest(skeleton, scale=scale, rotation_order=rotation_order)
    local = local_rotations(skeleton, motion)
    frames_rest = rest.skeleton.rest_matrices[:, :3, :3]
    columns, channels = [], []
    joints = [(ROOT, skeleton.root.order, np.eye(3))]
    joints += [(bone.name, bone.dof, _axis_matrix(bone.axis, bone.axis_order)) for bone in skeleton.bones]
    for joint, (joint_name, dof, c) in enumerate(joints):
        values = motion.values[joint_name]
        if "l" in dof and np.any(_dof_vector(values, dof, ("l",))):
            raise ValueError(f"AMC file '{motion.source}': bone '{joint_name}' stretches (dof l), "
                             f"which an armature pose cannot express")
        f = frames_rest[joint]
        if any(d in TRANSLATION_DOFS for d in dof):
            translation = scale * _dof_vector(values, dof, TRANSLATION_DOFS) @ c.T
            columns.append(translation @ f)  # rows: inv(F) t = F^T t
            channels += [Channel(joint_name, LOCATION, i) for i in range(3)]
        if any(d in ROTATION_DOFS for d in dof):
            order = rest.skeleton.rotation_orders[joint]
            pose = f.T @ local[:, joint] @ f
            columns.append(continuous_euler(matrix_to_euler(pose, order), order))
            channels += [Channel(joint_name, ROTATION, i) for i in range(3)]
    if name is None:
        name = os.path.splitext(os.path.basename(motion.source))[0]
    values = np.concatenate(columns, axis=1) if columns else np.zeros((motion.n_frames, 0))
    metadata = {"asf": skeleton.source, "amc": motion.source, "amc_first_frame": int(motion.frames[0]),
                "scale": scale}
    return Motion(name=name, values=values, channels=tuple(channels), fps=fps, skeleton=rest.skeleton,
                  frame_start=frame_start, metadata=metadata)
