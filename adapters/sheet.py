"""Contact sheets of result armatures: stick-figure meshes, a Workbench render of poses over time,
and the Render Comparison Sheet operator.

The picture is laid out like the paper's Figs. 3-4: one row per armature (the original, then
one per input kind), one column per sampled frame (every ``every`` frames), with the row
labels on the left and the frame numbers on top. Each cell shows its row's figures from the
side, centred on them, so a walker that travels stays in its cell; every cell has the same
scale, so poses of different rows and frames compare at a glance.

The geometry (stick meshes, view, framing, cell layout) is :mod:`core.sheet_layout`; this
module evaluates the figures and renders. Rendering happens in a temporary scene (tagged, removed
afterwards) that links the figures, so the user's scene, its frame and its render settings are never
changed. Everything that stays (stick-figure objects and meshes) is tagged with ``OWNER_KEY`` = the
group name.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import bpy
from mathutils import Matrix

from ..core import sheet_layout as geometry
from ..core.sheet_layout import Framing, Layout, View
from .action_io import OWNER_PROPERTY as OWNER_KEY

FIGURE_KEY = "motion_lds_stick_figure"  # on a stick-figure object (value: its armature's name when made)
SHEET_KEY = "motion_lds_sheet"  # on the temporary render data of a sheet (besides OWNER_KEY)
DEFAULT_CELL = (160, 240)  # [px] width, height of one pose
DEFAULT_COLOR = (0.18, 0.22, 0.28, 1.0)
LABEL_COLOR = (0.0, 0.0, 0.0, 1.0)
RADIUS_FRACTION = 0.018  # default stick radius as a fraction of the armature's rest-pose extent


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
        if FIGURE_KEY in child and child.get(OWNER_KEY) == group_name:  # not by name: armatures get renamed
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
    """Remove the stick-figure meshes of the group, and any render data a failed sheet left.

    ``bridge.clear_results`` removes the tagged objects, actions and collections; this
    removes the tagged scenes, meshes, cameras, curves and images (and the temporary
    objects and collections of a sheet). Returns how many went.
    """
    removed = 0
    for datablocks, sheet_only in ((bpy.data.objects, True), (bpy.data.collections, True), (bpy.data.scenes, False),
                                   (bpy.data.meshes, False), (bpy.data.cameras, False), (bpy.data.curves, False),
                                   (bpy.data.images, False)):
        for datablock in [d for d in datablocks if d.get(OWNER_KEY) == group_name]:
            if sheet_only and SHEET_KEY not in datablock:
                continue  # the results themselves are bridge.clear_results' to remove
            datablocks.remove(datablock)
            removed += 1
    return removed


def _require_armature(obj) -> None:
    if obj is None or obj.type != 'ARMATURE':
        name = "None" if obj is None else f"'{obj.name}'"
        raise ValueError(f"Object {name} is not an armature")


def _results_collection(group_name: str):
    """The group's results collection (the one bridge.write_results makes), created when missing."""
    for collection in bpy.data.collections:
        if collection.get(OWNER_KEY) == group_name and SHEET_KEY not in collection:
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
    """A mesh of one stick + two joint spheres per bone (:func:`core.sheet_layout.stick_mesh`).

    Returns the mesh and ``owners`` (n_vertices,): the index in ``bones`` each vertex follows.
    """
    matrices = np.array([np.array(bone.matrix_local) for bone in bones])
    vertices, triangles, owners = geometry.stick_mesh(matrices, [bone.length for bone in bones], radius)
    return _bulk_mesh(name, vertices, triangles), owners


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
    mesh.shade_smooth()
    return mesh


# ---------------------------------------------------------------------------------------------
# Contact sheet


@dataclass(frozen=True)
class _Pose:
    """One row at one frame: the evaluated figures' corners and frozen copies of their meshes."""

    corners: np.ndarray  # (8 * n_figures, 3) world bounding-box corners
    snapshots: tuple  # (mesh, (4, 4) world matrix, RGBA colour) per figure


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
        Add a left column (one cell wide) with the row labels and a top strip with the
        frame numbers.
    view_direction : sequence of 3 floats, optional
        World direction the camera looks along (its vertical part is dropped); default a
        side view of the figures' travel, the travel going right (looking along -X when
        the figures stay in place).

    Returns
    -------
    pathlib.Path
        ``filepath``: a ``n_columns * width`` by ``n_rows * height`` px picture, plus the
        label column and frame-number strip with ``labels``.

    Raises
    ------
    ValueError
        Empty rows, objects that are not armatures, a non-positive ``every``, a cell smaller
        than 16 px, an empty frame range, or a vertical ``view_direction``.

    Notes
    -----
    The figures are evaluated frame by frame in a temporary scene, and a frozen copy of
    each row's figures at each sampled frame is moved into its cell of a flat layout,
    centred on the figures horizontally and on the row's whole vertical range; one
    orthographic Workbench render then draws the sheet at one scale (the largest extent
    over all cells), over a transparent background composited onto white. (Copies, because
    a still render of a second scene poses armatures as in the user's scene, not at its
    own frame.) The user's scene, its frame and render settings are not changed.
    """
    cell = _check_sheet_args(rows, every, resolution)
    given_view = None if view_direction is None else geometry.view_along(view_direction)
    armature_rows = [list(objects) for _, objects in rows]
    figure_rows = [[stick_figure(obj, group_name=group_name) or add_stick_figures([obj], group_name=group_name)[0]
                    for obj in objects] for objects in armature_rows]
    first, last = _frame_range([obj for objects in armature_rows for obj in objects], frames, context.scene)
    sampled = geometry.sampled_frames(first, last, every)
    filepath = Path(filepath)
    with tempfile.TemporaryDirectory(prefix="motion_lds_sheet_") as folder, _SheetScene(group_name) as sheet:
        sheet.link_sources([obj for row in (*armature_rows, *figure_rows) for obj in row])
        poses = sheet.sample(figure_rows, sampled)
        corners = [[pose.corners for pose in row] for row in poses]
        view = given_view or geometry.side_view(corners)
        framing = geometry.framing(corners, view, cell)
        units_per_px = framing.height / cell[1]
        label_width, strip = 0, 0
        if labels:
            label_width, strip = sheet.add_texts([str(label) for label, _ in rows], [str(f) for f in sampled],
                                                 cell, units_per_px, view)
        layout = Layout(cell, len(rows), len(sampled), label_width, strip, units_per_px)
        sheet.place(poses, framing, layout, view)
        if labels:
            sheet.place_texts(layout, view)
        picture = sheet.render(layout, view, geometry.camera_distance(framing), os.path.join(folder, "sheet.png"))
    _write_png(picture, filepath, group_name)
    return filepath


def _check_sheet_args(rows, every, resolution) -> tuple[int, int]:
    if not rows or any(not objects for _, objects in rows):
        raise ValueError("Give at least one row, each with at least one armature")
    for _, objects in rows:
        for obj in objects:
            _require_armature(obj)
    geometry.check_every(every)
    return geometry.check_cell(resolution)


def _frame_range(objects, frames, scene) -> tuple[float, float]:
    """The given (first, last), else the union of the armatures' action frame ranges, else the scene's."""
    if frames is not None:
        return frames
    ranges = [obj.animation_data.action.frame_range for obj in objects
              if obj.animation_data is not None and obj.animation_data.action is not None]
    if not ranges:
        return scene.frame_start, scene.frame_end
    return min(r[0] for r in ranges), max(r[1] for r in ranges)


class _SheetScene:
    """A temporary Workbench scene: the sources (hidden from the render), the frozen poses,
    the texts and a camera; everything in it is removed on exit."""

    def __init__(self, group_name: str):
        self.group_name = group_name
        self.objects, self.data = [], []  # removed on exit, objects first
        self.labels, self.numbers = [], []  # text objects, in row and column order

    def __enter__(self):
        self.scene = self._tag(bpy.data.scenes.new(f"Motion LDS sheet: {self.group_name}"))
        _workbench_settings(self.scene)
        self.sources = self._tag(bpy.data.collections.new(f"Motion LDS sheet sources: {self.group_name}"))
        self.sources.hide_render = True  # evaluated for the poses, never drawn themselves
        self.scene.collection.children.link(self.sources)
        camera = self._tag(bpy.data.cameras.new("Motion LDS sheet camera"))
        camera.type, camera.sensor_fit = 'ORTHO', 'AUTO'
        self.data.append(camera)
        self.scene.camera = self._object("Motion LDS sheet camera", camera)
        return self

    def __exit__(self, *exc_info):
        for obj in self.objects:
            bpy.data.objects.remove(obj)
        for datablock in self.data:
            _datablocks_of(datablock).remove(datablock)
        bpy.data.collections.remove(self.sources)
        bpy.data.scenes.remove(self.scene)
        return False

    def _tag(self, datablock):
        datablock[OWNER_KEY] = self.group_name
        datablock[SHEET_KEY] = True
        return datablock

    def _object(self, name, data):
        obj = self._tag(bpy.data.objects.new(name, data))
        self.scene.collection.objects.link(obj)
        self.objects.append(obj)
        return obj

    def link_sources(self, objects) -> None:
        for obj in dict.fromkeys(objects):  # a figure drawn in two rows is linked once
            self.sources.objects.link(obj)

    def sample(self, figure_rows, frames) -> list[list[_Pose]]:
        """Each row's figures evaluated at each frame: [row][column]."""
        per_frame = []
        for frame in frames:
            self.scene.frame_set(frame)
            depsgraph = self.scene.view_layers[0].depsgraph
            per_frame.append([self._pose(figures, depsgraph) for figures in figure_rows])
        return [[poses[r] for poses in per_frame] for r in range(len(figure_rows))]

    def _pose(self, figures, depsgraph) -> _Pose:
        corners, snapshots = [], []
        for figure in figures:
            evaluated = figure.evaluated_get(depsgraph)
            mesh = self._tag(bpy.data.meshes.new_from_object(evaluated, preserve_all_data_layers=False,
                                                             depsgraph=depsgraph))
            self.data.append(mesh)
            corners.append(_world_corners(evaluated))
            snapshots.append((mesh, np.array(evaluated.matrix_world), tuple(figure.color)))
        return _Pose(np.concatenate(corners), tuple(snapshots))

    def place(self, poses, framing: Framing, layout: Layout, view: View) -> None:
        """A frozen copy of every pose, moved so its framing centre is drawn in its cell's centre."""
        for r, row in enumerate(poses):
            for c, pose in enumerate(row):
                shift = layout.world(*layout.cell_centre(r, c), view) - framing.centres[r, c]
                for mesh, matrix, color in pose.snapshots:
                    obj = self._object(mesh.name, mesh)
                    obj.matrix_world = _matrix(matrix[:3, :3], matrix[:3, 3] + shift)
                    obj.color = color

    def add_texts(self, labels, numbers, cell, units_per_px: float, view: View) -> tuple[int, int]:
        """Text objects for the row labels and frame numbers, sized to fit their cells.

        Returns (label column width, frame-number strip height) [px]; :meth:`place_texts`
        puts them in place once the layout is known.
        """
        width, height = cell
        self.labels = [self._text(text, view) for text in labels]
        self.numbers = [self._text(text, view) for text in numbers]
        widest_label, widest_number, tallest = self._text_extents(view)
        px_per_unit = min(0.9 * width / widest_label, 0.9 * width / widest_number, 0.1 * height / tallest)
        for obj in (*self.labels, *self.numbers):
            obj.data.size = px_per_unit * units_per_px
        return width, max(12, int(round(2.0 * px_per_unit * tallest)))

    def _text(self, text: str, view: View):
        curve = self._tag(bpy.data.curves.new("Motion LDS sheet text", 'FONT'))
        self.data.append(curve)
        curve.body, curve.align_x, curve.align_y = text, 'CENTER', 'CENTER'
        obj = self._object("Motion LDS sheet text", curve)
        obj.matrix_world = _matrix(view.basis(), np.zeros(3))
        obj.color = LABEL_COLOR
        return obj

    def _text_extents(self, view: View) -> tuple[float, float, float]:
        """(widest label, widest frame number, tallest text) at size 1 [world units]."""
        self.scene.view_layers[0].update()
        depsgraph = self.scene.view_layers[0].depsgraph
        axes = np.stack([view.right, view.up], axis=1)
        extents = [np.ptp(_world_corners(obj.evaluated_get(depsgraph)) @ axes, axis=0)
                   for obj in (*self.labels, *self.numbers)]
        widths, heights = np.array(extents).T
        tiny = 1e-6  # an empty label has no extent
        return (max(widths[:len(self.labels)].max(), tiny), max(widths[len(self.labels):].max(), tiny),
                max(heights.max(), tiny))

    def place_texts(self, layout: Layout, view: View) -> None:
        """Labels centred in the left column, frame numbers centred in the top strip."""
        targets = [layout.world(0.5 * layout.label_width, layout.cell_centre(r, 0)[1], view)
                   for r in range(len(self.labels))]
        targets += [layout.world(layout.cell_centre(0, c)[0], 0.5 * layout.strip, view)
                    for c in range(len(self.numbers))]
        self.scene.view_layers[0].update()
        depsgraph = self.scene.view_layers[0].depsgraph
        for obj, target in zip((*self.labels, *self.numbers), targets):
            corners = _world_corners(obj.evaluated_get(depsgraph))
            obj.matrix_world = _matrix(view.basis(), target - 0.5 * (corners.min(axis=0) + corners.max(axis=0)))

    def render(self, layout: Layout, view: View, distance: float, path: str) -> np.ndarray:
        """One render of the whole sheet; the picture over white, (height, width, 3) top-down."""
        width, height = layout.size
        camera = self.scene.camera
        camera.data.ortho_scale = max(width, height) * layout.units_per_px
        camera.data.clip_start, camera.data.clip_end = 1e-3 * distance, 2.0 * distance
        camera.matrix_world = _matrix(view.basis(), -distance * view.forward)
        self.scene.render.resolution_x, self.scene.render.resolution_y = width, height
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
    scene.display.render_aa = '5'  # smooth edges at about half the time of the default 8 samples


def _datablocks_of(datablock):
    """The ``bpy.data`` collection a temporary mesh, curve or camera lives in."""
    if isinstance(datablock, bpy.types.Mesh):
        return bpy.data.meshes
    return bpy.data.curves if isinstance(datablock, bpy.types.Curve) else bpy.data.cameras


def _world_corners(evaluated) -> np.ndarray:
    """(8, 3) world-space corners of an evaluated object's bounding box."""
    local = np.array([tuple(corner) for corner in evaluated.bound_box])
    matrix = np.array(evaluated.matrix_world)
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def _matrix(rotation: np.ndarray, translation: np.ndarray) -> Matrix:
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, translation
    return Matrix(matrix.tolist())


def _read_png(path: str) -> np.ndarray:
    """A rendered RGBA PNG composited over white: (height, width, 3) floats in [0, 1], top row first."""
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
    """Save an (height, width, 3) top-down image as an 8-bit PNG, atomically (temporary name, then rename)."""
    filepath.parent.mkdir(parents=True, exist_ok=True)
    temporary = filepath.with_name(f".{filepath.stem}.{os.getpid()}.tmp.png")
    height, width = picture.shape[:2]
    image = bpy.data.images.new(f"Motion LDS sheet {group_name}", width, height, alpha=False)
    image[OWNER_KEY], image[SHEET_KEY] = group_name, True
    try:
        rgba = np.concatenate([picture[::-1], np.ones((height, width, 1))], axis=2)
        image.pixels.foreach_set(rgba.astype(np.float32).ravel())
        image.filepath_raw = str(temporary)
        image.file_format = 'PNG'
        image.save()
    finally:
        bpy.data.images.remove(image)
    os.replace(temporary, filepath)


# ---------------------------------------------------------------------------------------------
# Operator


def comparison_rows(settings, clip: str) -> list:
    """[(label, [armature])] of one clip in the results table: its original, then each input
    (reconstructions, then generations)."""
    cells = [row for row in settings.results if row.clip == clip]
    originals = [row.original for row in cells if row.original is not None]
    rows = [("original", originals[:1])] if originals else []
    # labels as bridge.result_rows gives them: the kind, or "generated KIND"
    rows += [(row.kind if row.evaluation == "reconstruction" else f"generated {row.kind}", [row.object])
             for row in cells if row.object is not None]
    return rows


def result_frames(settings, clip: str) -> tuple[int, int] | None:
    """(first, last) scene frames the clip's results cover, None when none is animated.

    A run on a frame range reconstructs only those frames, while the original row keeps the
    whole clip: the sheet shows the frames that can be compared.
    """
    ranges = [row.object.animation_data.action.frame_range for row in settings.results
              if row.clip == clip and row.object is not None and row.object.animation_data is not None
              and row.object.animation_data.action is not None]
    if not ranges:
        return None
    return int(round(min(r[0] for r in ranges))), int(round(max(r[1] for r in ranges)))
