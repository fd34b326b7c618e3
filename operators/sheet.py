"""Contact sheets of result armatures: stick-figure meshes, and a Workbench render of poses over time.

The picture is laid out like the paper's Figs. 3-4: one row per armature (the original, then
one per input kind), one column per sampled frame (every ``every`` frames), with the row
labels on the left and the frame numbers on top. Each cell is its own small orthographic
render from the side, so a walker that travels stays in its cell; every cell has the same
scale, so poses of different rows and frames compare at a glance.

Rendering happens in a temporary scene (tagged, removed afterwards) that links the figures,
so the user's scene, its frame and its render settings are never changed. Everything that
stays (stick-figure objects and meshes) is tagged with ``OWNER_KEY`` = the group name.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from .action_io import OWNER_PROPERTY as OWNER_KEY

FIGURE_KEY = "motion_lds_stick_figure"  # on a stick-figure object: the name of its armature object
DEFAULT_CELL = (160, 240)  # [px] width, height of one pose
DEFAULT_COLOR = (0.18, 0.22, 0.28, 1.0)
LABEL_COLOR = (0.0, 0.0, 0.0, 1.0)
RADIUS_FRACTION = 0.018  # default stick radius as a fraction of the armature's rest-pose extent
JOINT_SCALE = 1.35  # joint spheres are this much thicker than the sticks
_SIDES = 8  # around a stick and a joint sphere
_MARGIN = 1.1  # framing slack around the figures
_UP = np.array((0.0, 0.0, 1.0))


# ---------------------------------------------------------------------------------------------
# Stick figures


def add_stick_figures(objects, *, group_name: str, radius: float | None = None,
                      color: Sequence[float] | None = None) -> list:
    """One skinned stick-figure mesh per armature, so the armature shows in renders.

    Each deforming bone becomes a low-poly stick from head to tail with a sphere at both
    ends, weighted fully to that bone; an Armature modifier makes the mesh follow the pose.
    The mesh object is a child of the armature (identity transform), so it moves with it.
    A figure made earlier for the same armature and group is replaced.

    Parameters
    ----------
    objects : iterable of bpy.types.Object
        Armature objects.
    group_name : str
        Tag (``OWNER_KEY``) of everything created; the figures go into the group's results
        collection (created when missing).
    radius : float, optional
        Stick radius [armature units]; default ``RADIUS_FRACTION`` of each armature's extent.
    color : sequence of 4 floats, optional
        RGBA object colour (what the Workbench render shows); default ``DEFAULT_COLOR``.

    Returns
    -------
    list of bpy.types.Object
        The stick-figure objects, in the order of ``objects``.

    Raises
    ------
    ValueError
        An object is not an armature, has no deforming bones, or ``radius`` is not positive.

    Notes
    -----
    Bones with Deform off (control bones, IK targets) are not drawn: the Armature modifier
    ignores them, and they are not part of the skeleton's pose.
    """
    if radius is not None and not radius > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    objects = list(objects)
    for obj in objects:
        _require_armature(obj)
    collection = _results_collection(group_name)
    figures = []
    for obj in objects:
        remove_stick_figure(obj, group_name=group_name)
        figure = _new_figure(obj, group_name, radius, DEFAULT_COLOR if color is None else tuple(color))
        collection.objects.link(figure)
        figures.append(figure)
    return figures


def stick_figure(obj, *, group_name: str):
    """The stick-figure object of armature ``obj`` for the group, or None."""
    for child in obj.children:
        if child.get(FIGURE_KEY) == obj.name and child.get(OWNER_KEY) == group_name:
            return child
    return None


def remove_stick_figure(obj, *, group_name: str) -> None:
    """Remove the armature's stick figure of the group (object and mesh), if any."""
    figure = stick_figure(obj, group_name=group_name)
    if figure is not None:
        mesh = figure.data
        bpy.data.objects.remove(figure)
        if mesh.users == 0:
            bpy.data.meshes.remove(mesh)


def remove_sheet_data(group_name: str) -> int:
    """Remove every mesh, camera, curve, world and scene this module tagged for the group.

    ``bridge.clear_results`` removes the tagged objects; this removes the data-blocks they
    leave behind (and anything a crashed render left). Returns how many went.
    """
    removed = 0
    for collection in (bpy.data.scenes, bpy.data.meshes, bpy.data.cameras, bpy.data.curves, bpy.data.worlds,
                       bpy.data.images):
        for datablock in [d for d in collection if d.get(OWNER_KEY) == group_name]:
            collection.remove(datablock)
            removed += 1
    return removed


def _require_armature(obj) -> None:
    if obj is None or obj.type != 'ARMATURE':
        name = "None" if obj is None else f"'{obj.name}'"
        raise ValueError(f"Object {name} is not an armature")


def _results_collection(group_name: str):
    """The group's results collection (the one bridge.write_results makes), created when missing."""
    for collection in bpy.data.collections:
        if collection.get(OWNER_KEY) == group_name and collection.name.startswith("Motion LDS"):
            return collection
    collection = bpy.data.collections.new(f"Motion LDS: {group_name}")
    collection[OWNER_KEY] = group_name
    bpy.context.scene.collection.children.link(collection)
    return collection


def _new_figure(armature_object, group_name: str, radius: float | None, color):
    bones = [bone for bone in armature_object.data.bones if bone.use_deform and bone.length > 0]
    if not bones:
        raise ValueError(f"Armature '{armature_object.name}' has no deforming bones to draw")
    if radius is None:
        radius = RADIUS_FRACTION * _rest_extent(bones)
    mesh, owners = _stick_mesh(f"{armature_object.name} stick figure", bones, radius)
    mesh[OWNER_KEY] = group_name
    figure = bpy.data.objects.new(mesh.name, mesh)
    figure[OWNER_KEY] = group_name
    figure[FIGURE_KEY] = armature_object.name
    for index, bone in enumerate(bones):
        figure.vertex_groups.new(name=bone.name).add(np.flatnonzero(owners == index).tolist(), 1.0, 'REPLACE')
    figure.parent = armature_object  # identity parent inverse: mesh space is armature space
    figure.color = color
    modifier = figure.modifiers.new("Armature", 'ARMATURE')
    modifier.object = armature_object
    return figure


def _rest_extent(bones) -> float:
    points = np.array([tuple(bone.head_local) for bone in bones] + [tuple(bone.tail_local) for bone in bones])
    return float(np.ptp(points, axis=0).max())


def _stick_mesh(name: str, bones, radius: float):
    """A mesh of one stick + two joint spheres per bone, in armature space.

    Returns the mesh and ``owners`` (n_vertices,): the index in ``bones`` each vertex follows.
    """
    stick_vertices, stick_faces = _cylinder()
    sphere_vertices, sphere_faces = _sphere()
    vertices, faces, owners = [], [], []
    offset = 0
    for index, bone in enumerate(bones):
        matrix = np.array(bone.matrix_local)  # bone space (Y along the bone) -> armature space
        r = min(radius, 0.35 * bone.length)  # short bones (eyes, fingers) stay thin
        parts = [stick_vertices * (r, bone.length, r),
                 sphere_vertices * JOINT_SCALE * r,
                 sphere_vertices * JOINT_SCALE * r + (0.0, bone.length, 0.0)]
        for local, part_faces in zip(parts, (stick_faces, sphere_faces, sphere_faces)):
            vertices.append(local @ matrix[:3, :3].T + matrix[:3, 3])
            faces.append(part_faces + offset)
            owners.append(np.full(len(local), index))
            offset += len(local)
    return _bulk_mesh(name, np.concatenate(vertices), np.concatenate(faces)), np.concatenate(owners)


def _cylinder():
    """Unit stick: a ring of ``_SIDES`` at y = 0 and at y = 1 (radius 1), side faces as triangles."""
    angle = 2 * np.pi * np.arange(_SIDES) / _SIDES
    ring = np.stack([np.cos(angle), np.zeros(_SIDES), np.sin(angle)], axis=1)
    vertices = np.concatenate([ring, ring + (0.0, 1.0, 0.0)])
    i = np.arange(_SIDES)
    j = (i + 1) % _SIDES
    faces = np.concatenate([np.stack([i, j, j + _SIDES], 1), np.stack([i, j + _SIDES, i + _SIDES], 1)])
    return vertices, faces


def _sphere():
    """Low-poly unit UV sphere (three rings of ``_SIDES`` and two poles), triangles."""
    latitudes = np.pi * np.array([0.25, 0.5, 0.75])
    angle = 2 * np.pi * np.arange(_SIDES) / _SIDES
    rings = [np.stack([np.sin(lat) * np.cos(angle), np.full(_SIDES, np.cos(lat)), np.sin(lat) * np.sin(angle)], 1)
             for lat in latitudes]
    vertices = np.concatenate([[(0.0, 1.0, 0.0)], *rings, [(0.0, -1.0, 0.0)]])
    south = len(vertices) - 1
    i = np.arange(_SIDES)
    j = (i + 1) % _SIDES
    faces = [np.stack([np.zeros(_SIDES, int), 1 + j, 1 + i], 1)]
    for ring in range(len(latitudes) - 1):
        a, b = 1 + ring * _SIDES, 1 + (ring + 1) * _SIDES
        faces += [np.stack([a + i, a + j, b + j], 1), np.stack([a + i, b + j, b + i], 1)]
    last = 1 + (len(latitudes) - 1) * _SIDES
    faces.append(np.stack([np.full(_SIDES, south), last + i, last + j], 1))
    return vertices, np.concatenate(faces)


def _bulk_mesh(name: str, vertices: np.ndarray, triangles: np.ndarray):
    """A smooth-shaded triangle mesh from (n_vertices, 3) and (n_triangles, 3) arrays."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.loops.add(triangles.size)
    mesh.loops.foreach_set("vertex_index", triangles.astype(np.int32).ravel())
    mesh.polygons.add(len(triangles))
    mesh.polygons.foreach_set("loop_start", np.arange(0, triangles.size, 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    mesh.validate()
    mesh.shade_smooth()
    return mesh



# ---------------------------------------------------------------------------------------------
# Contact sheet


@dataclass(frozen=True)
class _View:
    """Camera axes in world space (unit vectors); the camera looks along ``forward``."""

    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray

    def basis(self) -> np.ndarray:
        """(3, 3) rotation whose columns are the camera's local X, Y, Z in world space."""
        return np.stack([self.right, self.up, -self.forward], axis=1)


@dataclass(frozen=True)
class _Framing:
    """Where each cell's camera looks and how much it sees."""

    centres: np.ndarray  # (n_rows, n_columns, 3) world point in the middle of each cell
    height: float  # vertical extent seen by every cell [world units]
    distance: float  # camera to centre [world units]


def render_sheet(context, rows, *, every: int, filepath, group_name: str, resolution=DEFAULT_CELL,
                 frames=None, labels: bool = True, view_direction=None) -> Path:
    """Render the poses of armatures every ``every`` frames into one PNG, rows over columns.

    Parameters
    ----------
    context : bpy.types.Context
        Only ``context.scene`` is read (its frame range when no armature is animated).
    rows : sequence of (str, sequence of Object)
        Row label and the armatures drawn in that row (normally one: a clip's original,
        then its reconstruction per input kind). Armatures without a stick figure of the
        group get one (:func:`add_stick_figures`).
    every : int
        Column step [frames]; columns are ``first, first + every, ...`` up to ``last``.
    filepath : str or os.PathLike
        Where the PNG goes (folders created); written to a temporary name, then renamed.
    group_name : str
        Tag of the stick figures and of the temporary render data.
    resolution : (int, int)
        One cell (pose) [px], width and height.
    frames : (int, int), optional
        First and last frame; default the union of the armatures' action frame ranges.
    labels : bool
        Add a left column with the row labels and a top strip with the frame numbers.
    view_direction : sequence of 3 floats, optional
        World direction the camera looks along (its vertical part is dropped); default a
        side view of the figures' travel, the travel going right (looking along -X when
        the figures stay in place).

    Returns
    -------
    pathlib.Path
        ``filepath``. The picture is ``n_columns * width`` by ``n_rows * height`` pixels,
        plus a ``round(0.75 * width)`` label column and a frame-number strip with ``labels``.

    Raises
    ------
    ValueError
        Empty rows, objects that are not armatures, a non-positive ``every``, a cell smaller
        than 16 px, an empty frame range, or a vertical ``view_direction``.

    Notes
    -----
    Every cell is an orthographic Workbench render of one row at one frame, centred on that
    row's figures at that frame horizontally and on the row's whole vertical range, with
    one scale for the whole sheet (the largest figure extent over all cells). Backgrounds
    are transparent in the render and composited over white.
    """
    cell = _check_sheet_args(rows, every, resolution)
    rows = [(str(label), list(objects)) for label, objects in rows]
    figures = [[stick_figure(obj, group_name=group_name) or add_stick_figures([obj], group_name=group_name)[0]
                for obj in objects] for _, objects in rows]
    sampled = _sampled_frames([obj for _, objects in rows for obj in objects], every, frames, context.scene)
    filepath = Path(filepath)
    with tempfile.TemporaryDirectory(prefix="motion_lds_sheet_") as folder:
        with _SheetScene(group_name, [objs for _, objs in rows], figures) as sheet:
            corners = sheet.corners(sampled)
            view = _view(corners, view_direction)
            framing = _framing(corners, view, cell)
            picture = _tile(sheet.render_cells(sampled, view, framing, cell, folder))
            if labels:
                picture = sheet.add_labels(picture, [label for label, _ in rows], sampled, view, cell, folder)
        _write_png(picture, filepath, group_name)
    context.scene.frame_set(context.scene.frame_current)  # the sheet's frames posed the shared armatures
    return filepath


def _check_sheet_args(rows, every, resolution) -> tuple[int, int]:
    if not rows or any(not objects for _, objects in rows):
        raise ValueError("Give at least one row, each with at least one armature")
    for _, objects in rows:
        for obj in objects:
            _require_armature(obj)
    if not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive whole number of frames, got {every!r}")
    width, height = (int(v) for v in resolution)
    if width < 16 or height < 16:
        raise ValueError(f"a cell must be at least 16 x 16 px, got {width} x {height}")
    return width, height


def _sampled_frames(objects, every: int, frames, scene) -> list[int]:
    if frames is None:
        ranges = [obj.animation_data.action.frame_range for obj in objects
                  if obj.animation_data is not None and obj.animation_data.action is not None]
        first, last = ((min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges
                       else (scene.frame_start, scene.frame_end))
    else:
        first, last = frames
    first, last = int(round(first)), int(round(last))
    if last < first:
        raise ValueError(f"the frame range {first}-{last} is empty")
    return list(range(first, last + 1, every))


def _view(corners, view_direction) -> _View:
    """Camera axes: a horizontal view, from the given direction or from the side of the travel."""
    if view_direction is not None:
        forward = np.asarray(view_direction, dtype=np.float64)
        forward = forward - (forward @ _UP) * _UP
        if np.linalg.norm(forward) < 1e-6:
            raise ValueError(f"view_direction {tuple(view_direction)} is vertical; give a horizontal direction")
        forward /= np.linalg.norm(forward)
        return _View(np.cross(forward, _UP), _UP, forward)
    travel = np.mean([row[-1].mean(axis=0) - row[0].mean(axis=0) for row in corners], axis=0)
    travel = travel - (travel @ _UP) * _UP
    size = max(float(np.ptp(cell[:, 2])) for row in corners for cell in row)
    right = travel / np.linalg.norm(travel) if np.linalg.norm(travel) > 0.2 * size else np.array((0.0, 1.0, 0.0))
    return _View(right, _UP, np.cross(_UP, right))


def _framing(corners, view: _View, cell: tuple[int, int]) -> _Framing:
    """Cell centres (horizontal per cell, vertical per row) and one scale that fits every cell."""
    n_rows, n_columns = len(corners), len(corners[0])
    centres = np.empty((n_rows, n_columns, 3))
    widths, heights, depths = [], [], []
    for r, row in enumerate(corners):
        vertical = np.concatenate(row) @ view.up
        heights.append(np.ptp(vertical))
        for c, points in enumerate(row):
            across, along = points @ view.right, points @ view.forward
            widths.append(np.ptp(across))
            depths.append(np.ptp(along))
            centres[r, c] = (0.5 * (across.min() + across.max()) * view.right
                             + 0.5 * (vertical.min() + vertical.max()) * view.up
                             + 0.5 * (along.min() + along.max()) * view.forward)
    width, height = cell
    seen = _MARGIN * max(max(heights), max(widths) * height / width, 1e-6)
    return _Framing(centres, seen, distance=2.0 * (seen + max(depths)) + 1.0)


def _tile(cells) -> np.ndarray:
    """(n_rows, n_columns) nested list of (h, w, 3) top-down images -> one (H, W, 3) image."""
    return np.concatenate([np.concatenate(row, axis=1) for row in cells], axis=0)


class _SheetScene:
    """A temporary Workbench scene with one collection per row, a camera and a text object."""

    def __init__(self, group_name: str, armature_rows, figure_rows):
        self.group_name = group_name
        self.armature_rows, self.figure_rows = armature_rows, figure_rows

    def __enter__(self):
        tag = self.group_name
        self.scene = bpy.data.scenes.new(f"Motion LDS sheet: {tag}")
        self.scene[OWNER_KEY] = tag
        _workbench_settings(self.scene)
        self.collections = []
        for index, (armatures, figures) in enumerate(zip(self.armature_rows, self.figure_rows)):
            collection = self._collection(f"Motion LDS sheet row {index}")
            for obj in {*armatures, *figures}:
                collection.objects.link(obj)
        camera_data = bpy.data.cameras.new("Motion LDS sheet camera")
        camera_data[OWNER_KEY] = tag
        camera_data.type, camera_data.sensor_fit = 'ORTHO', 'VERTICAL'
        self.camera = self._object("Motion LDS sheet camera", camera_data, self.scene.collection)
        self.scene.camera = self.camera
        text_data = bpy.data.curves.new("Motion LDS sheet label", 'FONT')
        text_data[OWNER_KEY] = tag
        text_data.align_x, text_data.align_y = 'CENTER', 'CENTER'
        self.text_collection = self._collection("Motion LDS sheet labels")
        self.text = self._object("Motion LDS sheet label", text_data, self.text_collection)
        self.text.color = LABEL_COLOR
        return self

    def __exit__(self, *exc_info):
        for datablock in (self.text, self.camera):
            data = datablock.data
            bpy.data.objects.remove(datablock)
            (bpy.data.curves if isinstance(data, bpy.types.Curve) else bpy.data.cameras).remove(data)
        for collection in (*self.collections, self.text_collection):
            bpy.data.collections.remove(collection)
        bpy.data.scenes.remove(self.scene)
        return False

    def _collection(self, name):
        collection = bpy.data.collections.new(name)
        collection[OWNER_KEY] = self.group_name
        self.scene.collection.children.link(collection)
        if name.startswith("Motion LDS sheet row"):
            self.collections.append(collection)
        return collection

    def _object(self, name, data, collection):
        obj = bpy.data.objects.new(name, data)
        obj[OWNER_KEY] = self.group_name
        collection.objects.link(obj)
        return obj

    def _show(self, row: int | None) -> None:
        """Only row ``row`` (or only the labels, for None) renders."""
        for index, collection in enumerate(self.collections):
            collection.hide_render = index != row
        self.text_collection.hide_render = row is not None

    def corners(self, frames) -> list[list[np.ndarray]]:
        """World bounding-box corners of each row's evaluated figures: [row][column] (8 * n_figures, 3)."""
        per_frame = []
        depsgraph = self.scene.view_layers[0].depsgraph
        for frame in frames:
            self.scene.frame_set(frame)
            per_frame.append([np.concatenate([_world_corners(f.evaluated_get(depsgraph)) for f in figures])
                              for figures in self.figure_rows])
        return [[per_frame[c][r] for c in range(len(frames))] for r in range(len(self.figure_rows))]

    def render_cells(self, frames, view: _View, framing: _Framing, cell, folder) -> list[list[np.ndarray]]:
        """Render every (row, frame) cell; returns [row][column] (h, w, 3) top-down images."""
        self._aim(view, framing.height)
        cells = []
        for r in range(len(self.figure_rows)):
            self._show(r)
            row = []
            for c, frame in enumerate(frames):
                self.scene.frame_set(frame)
                self._place_camera(framing.centres[r, c], view, framing.distance)
                row.append(self._render(cell, os.path.join(folder, f"cell_{r}_{c}.png")))
            cells.append(row)
        return cells

    def add_labels(self, picture, labels, frames, view: _View, cell, folder) -> np.ndarray:
        """The picture with a label column on the left and a frame-number strip on top."""
        width, height = cell
        label_width = int(round(0.75 * width))
        self._show(None)
        numbers = [str(frame) for frame in frames]
        sizes = {text: self._text_size(text, view) for text in {*labels, *numbers}}
        px_per_unit = min(0.9 * label_width / max(sizes[t][0] for t in labels),
                          0.09 * height / max(size[1] for size in sizes.values()))
        strip = max(12, int(round(1.8 * px_per_unit * max(size[1] for size in sizes.values()))))
        self._aim(view, height / px_per_unit)
        column = [self._render_text(text, view, (label_width, height), folder) for text in labels]
        self._aim(view, strip / px_per_unit)
        header = [self._render_text(text, view, (width, strip), folder) for text in numbers]
        top = np.concatenate([np.ones((strip, label_width, 3)), *header], axis=1)
        return np.concatenate([top, np.concatenate([np.concatenate(column, axis=0), picture], axis=1)], axis=0)

    def _text_size(self, text, view: _View) -> tuple[float, float]:
        """(width, height) of ``text`` at size 1 [world units], facing the camera."""
        self.text.data.body = text
        self.text.matrix_world = _matrix(view.basis(), np.zeros(3))
        self.scene.view_layers[0].update()
        corners = _world_corners(self.text.evaluated_get(self.scene.view_layers[0].depsgraph))
        return float(np.ptp(corners @ view.right)), float(np.ptp(corners @ view.up))

    def _render_text(self, text, view: _View, size, folder) -> np.ndarray:
        self.text.data.body = text
        self.scene.view_layers[0].update()
        corners = _world_corners(self.text.evaluated_get(self.scene.view_layers[0].depsgraph))
        self._place_camera(0.5 * (corners.min(axis=0) + corners.max(axis=0)), view, 10.0)
        return self._render(size, os.path.join(folder, f"text_{abs(hash((text, size)))}.png"))

    def _aim(self, view: _View, seen_height: float) -> None:
        self.camera.data.ortho_scale = seen_height
        self.camera.data.clip_start, self.camera.data.clip_end = 1e-3, 1e9

    def _place_camera(self, centre, view: _View, distance: float) -> None:
        self.camera.matrix_world = _matrix(view.basis(), np.asarray(centre) - distance * view.forward)
        self.camera.data.clip_end = 4.0 * distance

    def _render(self, size, path: str) -> np.ndarray:
        """Render the scene at ``size`` (width, height) px; the image over white, (h, w, 3) top-down."""
        self.scene.render.resolution_x, self.scene.render.resolution_y = size
        self.scene.render.filepath = path
        bpy.ops.render.render(write_still=True, scene=self.scene.name)
        return _read_png(path)


def _workbench_settings(scene) -> None:
    render = scene.render
    render.engine = 'BLENDER_WORKBENCH'
    render.resolution_percentage = 100
    render.film_transparent = True  # the alpha is the figure mask: composited over white exactly
    render.dither_intensity = 0.0
    render.use_file_extension = False
    render.image_settings.file_format = 'PNG'
    render.image_settings.color_mode = 'RGBA'
    scene.view_settings.view_transform = 'Standard'  # object colours as given, white stays white
    shading = scene.display.shading
    shading.light, shading.color_type = 'STUDIO', 'OBJECT'


def _world_corners(evaluated) -> np.ndarray:
    """(8, 3) world-space corners of an evaluated object's bounding box."""
    local = np.array([tuple(corner) for corner in evaluated.bound_box])
    matrix = np.array(evaluated.matrix_world)
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def _matrix(rotation: np.ndarray, translation: np.ndarray):
    from mathutils import Matrix
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, translation
    return Matrix(matrix.tolist())


def _read_png(path: str) -> np.ndarray:
    """A rendered RGBA PNG composited over white: (h, w, 3) float in [0, 1], top row first."""
    image = bpy.data.images.load(path, check_existing=False)
    try:
        width, height = image.size
        pixels = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    rgba = pixels.reshape(height, width, 4)[::-1]
    alpha = rgba[..., 3:]
    return rgba[..., :3] * alpha + (1.0 - alpha)


def _write_png(picture: np.ndarray, filepath: Path, group_name: str) -> None:
    """Save an (H, W, 3) top-down image as an 8-bit PNG, atomically (temporary name, then rename)."""
    filepath.parent.mkdir(parents=True, exist_ok=True)
    temporary = filepath.with_name(f".{filepath.stem}.{os.getpid()}.tmp.png")
    height, width = picture.shape[:2]
    image = bpy.data.images.new(f"Motion LDS sheet {group_name}", width, height, alpha=False)
    image[OWNER_KEY] = group_name
    try:
        rgba = np.concatenate([picture[::-1], np.ones((height, width, 1))], axis=2)
        image.pixels.foreach_set(rgba.astype(np.float32).ravel())
        image.filepath_raw = str(temporary)
        image.file_format = 'PNG'
        image.save()
    finally:
        bpy.data.images.remove(image)
    os.replace(temporary, filepath)
