"""Geometry of the comparison sheet (Figs. 3-4), without Blender: stick meshes, view, framing, cell layout,
the colours of bones by their error and the sheet's title.

The Blender side (:mod:`adapters.sheet`) evaluates the figures and renders; everything it
computes with numpy alone lives here so it is tested without bpy. World space is Blender's:
Z up, units of the scene. Pictures are addressed in pixels from the top left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import Motion
from .rotations import EulerLayout, geodesic_angle

UP = np.array((0.0, 0.0, 1.0))
MARGIN = 1.1  # framing slack around the figures
SIDES = 8  # around a stick and a joint sphere
JOINT_SCALE = 1.35  # joint spheres are this much thicker than the sticks
MIN_CELL = 16  # [px] smallest cell side
FIGURE_COLOR = (0.18, 0.22, 0.28, 1.0)  # a figure drawn without errors (the original, Generate's clips)
GHOST_COLOR = (0.80, 0.82, 0.86, 1.0)  # the original drawn light behind a result
LABEL_COLOR = (0.0, 0.0, 0.0, 1.0)
# Lower edges [deg] of the error classes a result's bones are coloured by; the last class is open.
ERROR_EDGES_DEG = (0.0, 1.0, 2.0, 4.0, 7.0, 11.0, 16.0)
_ERROR_RAMP = ((0.18, 0.22, 0.28), (0.20, 0.42, 0.62), (0.22, 0.60, 0.55), (0.85, 0.72, 0.20),
               (0.93, 0.50, 0.12), (0.86, 0.22, 0.10), (0.62, 0.04, 0.10))  # dark (right) to red (far off)


# ---------------------------------------------------------------------------------------------
# Stick-figure meshes


def cylinder() -> tuple[np.ndarray, np.ndarray]:
    """Unit stick: a ring of ``SIDES`` at y = 0 and at y = 1 (radius 1).

    Returns (2 * SIDES, 3) float vertices and (2 * SIDES, 3) int triangles (side faces).
    """
    angle = 2 * np.pi * np.arange(SIDES) / SIDES
    ring = np.stack([np.cos(angle), np.zeros(SIDES), np.sin(angle)], axis=1)
    vertices = np.concatenate([ring, ring + (0.0, 1.0, 0.0)])
    i = np.arange(SIDES)
    j = (i + 1) % SIDES
    faces = np.concatenate([np.stack([i, j, j + SIDES], 1), np.stack([i, j + SIDES, i + SIDES], 1)])
    return vertices, faces


def sphere() -> tuple[np.ndarray, np.ndarray]:
    """Low-poly unit UV sphere: three rings of ``SIDES`` and two poles.

    Returns (3 * SIDES + 2, 3) float vertices and (6 * SIDES, 3) int triangles.
    """
    latitudes = np.pi * np.array([0.25, 0.5, 0.75])
    angle = 2 * np.pi * np.arange(SIDES) / SIDES
    rings = [np.stack([np.sin(lat) * np.cos(angle), np.full(SIDES, np.cos(lat)), np.sin(lat) * np.sin(angle)], 1)
             for lat in latitudes]
    vertices = np.concatenate([[(0.0, 1.0, 0.0)], *rings, [(0.0, -1.0, 0.0)]])
    south = len(vertices) - 1
    i = np.arange(SIDES)
    j = (i + 1) % SIDES
    faces = [np.stack([np.zeros(SIDES, int), 1 + j, 1 + i], 1)]
    for ring in range(len(latitudes) - 1):
        a, b = 1 + ring * SIDES, 1 + (ring + 1) * SIDES
        faces += [np.stack([a + i, a + j, b + j], 1), np.stack([a + i, b + j, b + i], 1)]
    last = 1 + (len(latitudes) - 1) * SIDES
    faces.append(np.stack([np.full(SIDES, south), last + i, last + j], 1))
    return vertices, np.concatenate(faces)


def stick_mesh(matrices, lengths, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One stick and two joint spheres per bone, in armature space.

    Parameters
    ----------
    matrices : (n_bones, 4, 4) array_like
        Rest matrices, bone space (Y along the bone) -> armature space.
    lengths : (n_bones,) array_like [armature units]
        Bone lengths, positive.
    radius : float [armature units]
        Stick radius; a bone shorter than ``radius / 0.35`` gets a thinner one, so short
        bones (eyes, fingers) stay thin.

    Returns
    -------
    vertices : (n_vertices, 3) float array
    triangles : (n_triangles, 3) int array
    owners : (n_vertices,) int array
        The bone (index into ``matrices``) each vertex follows.
    """
    matrices = np.asarray(matrices, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    stick_vertices, stick_faces = cylinder()
    sphere_vertices, sphere_faces = sphere()
    vertices, faces, owners = [], [], []
    offset = 0
    for index, (matrix, length) in enumerate(zip(matrices, lengths)):
        r = min(radius, 0.35 * length)
        parts = [stick_vertices * (r, length, r),
                 sphere_vertices * JOINT_SCALE * r,
                 sphere_vertices * JOINT_SCALE * r + (0.0, length, 0.0)]
        for local, part_faces in zip(parts, (stick_faces, sphere_faces, sphere_faces)):
            vertices.append(local @ matrix[:3, :3].T + matrix[:3, 3])
            faces.append(part_faces + offset)
            owners.append(np.full(len(local), index))
            offset += len(local)
    return np.concatenate(vertices), np.concatenate(faces), np.concatenate(owners)


# ---------------------------------------------------------------------------------------------
# View, framing and layout


@dataclass(frozen=True)
class View:
    """Camera axes in world space (unit vectors); the camera looks along ``forward``."""

    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray

    def basis(self) -> np.ndarray:
        """(3, 3) rotation whose columns are the camera's local X, Y, Z in world space."""
        return np.stack([self.right, self.up, -self.forward], axis=1)


@dataclass(frozen=True)
class Framing:
    centres: np.ndarray  # (n_rows, n_columns, 3) world point shown in the middle of each cell
    height: float  # world extent of a cell's height, the same for every cell
    depth: float  # the largest extent along the view direction


@dataclass(frozen=True)
class Layout:
    """Where cells go in the picture [px, from the top left] and its scale.

    From the top: the title strip, the frame-number strip, then one row of cells per row.
    """

    cell: tuple[int, int]  # (width, height)
    n_rows: int
    n_columns: int
    label_width: int  # 0 without labels
    strip: int  # height of the frame-number strip, 0 without labels
    units_per_px: float  # world units per pixel
    title: int = 0  # height of the title strip, 0 without a title

    @property
    def top(self) -> int:
        """Height above the first row of cells [px]."""
        return self.title + self.strip

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the whole picture [px]."""
        return self.label_width + self.n_columns * self.cell[0], self.top + self.n_rows * self.cell[1]

    def world(self, x: float, y: float, view: View) -> np.ndarray:
        """The world point drawn at pixel (x, y); the picture's centre is the world origin."""
        width, height = self.size
        return self.units_per_px * ((x - 0.5 * width) * view.right + (0.5 * height - y) * view.up)

    def cell_centre(self, row: int, column: int) -> tuple[float, float]:
        """Pixel (x, y) of the centre of cell (row, column)."""
        return (self.label_width + (column + 0.5) * self.cell[0], self.top + (row + 0.5) * self.cell[1])


def check_cell(resolution) -> tuple[int, int]:
    """(width, height) [px] of one cell; ValueError when a side is under ``MIN_CELL``."""
    width, height = (int(v) for v in resolution)
    if width < MIN_CELL or height < MIN_CELL:
        raise ValueError(f"a cell must be at least {MIN_CELL} x {MIN_CELL} px, got {width} x {height}")
    return width, height


def check_every(every) -> int:
    """The column step [frames]; ValueError unless a positive whole number."""
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every must be a positive whole number of frames, got {every!r}")
    return int(every)


def sampled_frames(first: float, last: float, every: int) -> list[int]:
    """Columns of the sheet: frames ``first, first + every, ...`` up to ``last`` (rounded to whole frames).

    ValueError for a non-positive or non-integer ``every`` or an empty range.
    """
    every = check_every(every)
    first, last = int(round(first)), int(round(last))
    if last < first:
        raise ValueError(f"the frame range {first}-{last} is empty")
    return list(range(first, last + 1, every))


def view_along(view_direction) -> View:
    """A horizontal view along ``view_direction`` (3 floats; its vertical part dropped)."""
    forward = np.asarray(view_direction, dtype=np.float64)
    forward = forward - (forward @ UP) * UP
    if np.linalg.norm(forward) < 1e-6:
        raise ValueError(f"view_direction {tuple(view_direction)} is vertical; give a horizontal direction")
    forward /= np.linalg.norm(forward)
    return View(np.cross(forward, UP), UP, forward)


def side_view(corners) -> View:
    """A horizontal view from the side of the figures' travel, the travel going right.

    ``corners[row][column]`` is a (k, 3) array of world points (bounding-box corners) of a
    row's figures at a sampled frame, (0, 3) where the row draws nothing. Figures that move
    less than a fifth of their height are seen looking along -X.
    """
    drawn = [[points for points in row if len(points)] for row in corners]  # a row may be blank at some frames
    travel = np.mean([row[-1].mean(axis=0) - row[0].mean(axis=0) for row in drawn if row], axis=0)
    travel = travel - (travel @ UP) * UP
    size = max(float(np.ptp(points[:, 2])) for row in drawn for points in row)
    moved = np.linalg.norm(travel) > 0.2 * size
    right = travel / np.linalg.norm(travel) if moved else np.array((0.0, 1.0, 0.0))
    return View(right, UP, np.cross(UP, right))


def framing(corners, view: View, cell: tuple[int, int]) -> Framing:
    """Cell centres (horizontal per cell, vertical per row) and one scale that fits every cell.

    ``corners[row][column]``: (k, 3) world points as for :func:`side_view` ((0, 3) for a blank
    cell, whose centre is left at the origin); ``cell`` the (width, height) of a cell [px], whose
    aspect decides whether widths or heights bound.
    """
    centres = np.zeros((len(corners), len(corners[0]), 3))
    widths, heights, depths = [], [], []
    for r, row in enumerate(corners):
        vertical = np.concatenate(row) @ view.up
        if not vertical.size:
            continue
        heights.append(np.ptp(vertical))
        for c, points in enumerate(row):
            if not len(points):  # a blank cell: nothing to centre
                continue
            across, along = points @ view.right, points @ view.forward
            widths.append(np.ptp(across))
            depths.append(np.ptp(along))
            centres[r, c] = (0.5 * (across.min() + across.max()) * view.right
                             + 0.5 * (vertical.min() + vertical.max()) * view.up
                             + 0.5 * (along.min() + along.max()) * view.forward)
    width, height = cell
    seen = MARGIN * max(max(heights), max(widths) * height / width, 1e-6)
    return Framing(centres, seen, max(depths))


def camera_distance(framing_: Framing) -> float:
    """How far the orthographic camera stands from the picture plane [world units]: beyond every figure."""
    return 2.0 * (framing_.height + framing_.depth) + 1.0


# ---------------------------------------------------------------------------------------------
# Errors and title


def error_colors() -> np.ndarray:
    """(n_classes, 4) RGBA colour of each error class of :data:`ERROR_EDGES_DEG`, dark to red."""
    return np.concatenate([np.array(_ERROR_RAMP), np.ones((len(_ERROR_RAMP), 1))], axis=1)


def error_classes(errors_deg) -> np.ndarray:
    """Class (index into :func:`error_colors`) of each error [deg]; NaN (no error known) is class 0."""
    errors = np.nan_to_num(np.asarray(errors_deg, dtype=np.float64), nan=0.0)
    return np.searchsorted(np.array(ERROR_EDGES_DEG), errors, side="right") - 1


def error_legend() -> list[str]:
    """The lower edge of each error class as a legend label ("16+" for the open last one)."""
    labels = [f"{edge:g}" for edge in ERROR_EDGES_DEG]
    labels[-1] += "+"
    return labels


@dataclass(frozen=True)
class BoneErrors:
    """Per frame and bone the angle between a result's and the original's rotation [deg]."""

    frame_start: int  # scene frame of the first row
    bones: tuple  # bone names, one per column
    degrees: np.ndarray  # (n_frames, n_bones)

    def at(self, frame: int) -> dict:
        """{bone: error [deg]} at scene frame ``frame``; empty outside the frames both clips have."""
        row = int(frame) - self.frame_start
        if not 0 <= row < self.degrees.shape[0]:
            return {}
        return dict(zip(self.bones, self.degrees[row].tolist()))


def bone_errors(original: Motion, result: Motion) -> BoneErrors:
    """The geodesic angle between each bone's rotation in ``result`` and in ``original``, frame by frame.

    Frames are matched by scene frame (``frame_start``) over the frames both clips have; bones by
    name, those with all three Euler channels in both. Branch-independent, as
    :func:`core.metrics.geodesic_rmse_per_frame`, whose per-frame RMS over bones this is before the mean.

    Raises
    ------
    ValueError
        The clips share no frame, or no bone with three rotation channels.
    """
    first = max(original.frame_start, result.frame_start)
    last = min(original.frame_start + original.n_frames, result.frame_start + result.n_frames) - 1
    if last < first:
        raise ValueError(f"clips '{original.name}' and '{result.name}' share no frame")
    layouts = [EulerLayout.of(original), EulerLayout.of(result)]
    bones = tuple(bone for bone in layouts[0].bones if bone in layouts[1].bones)
    if not bones:
        raise ValueError(f"clips '{original.name}' and '{result.name}' share no bone with three rotation channels")
    quaternions = []
    for motion, layout in zip((original, result), layouts):
        rows = slice(first - motion.frame_start, last + 1 - motion.frame_start)
        columns = [layout.bones.index(bone) for bone in bones]
        quaternions.append(layout.quaternions(motion.values[rows])[:, columns])
    return BoneErrors(first, bones, np.degrees(geodesic_angle(*quaternions)))


def title(group: str, clip: str, evaluations, *, note: str = "") -> str:
    """The sheet's title: group, clip, and what its rows are (in-sample reconstruction, held-out generation)."""
    said = {"reconstruction": "reconstruction (in-sample)", "generation": "generation (held-out performer)"}
    parts = [f"{group}: clip {clip}"] + [said[e] for e in dict.fromkeys(evaluations) if e in said]
    return " · ".join(parts + ([note] if note else []))
