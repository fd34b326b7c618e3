"""Contact sheets of result armatures: stick-figure meshes and a Workbench render of poses over time
(the Render Comparison Sheet operator is :mod:`operators.render_sheet`).

The picture is laid out like the paper's Figs. 3-4: a title (group, clip, evaluations), one
row per armature (the original, then one per input kind with its mean error, then Generate's
clips), one column per sampled frame (every ``every`` frames), with the row labels on the left
and the frame numbers on top. Each cell shows its row's figures from the side, centred on them,
so a walker that travels stays in its cell; every cell has the same scale, so poses of different
rows and frames compare at a glance. A result row draws the original light behind each pose and
colours every bone by its rotation error against it, so differences are seen, not hunted for.

The geometry (stick meshes, view, framing, cell layout, error colours) is :mod:`core.sheet_layout`;
this module evaluates the figures and renders. Rendering happens in a temporary scene with
temporary stick figures, all tagged (``OWNER_KEY`` = the group name) and removed afterwards, so
the user's file, scene, frame and render settings are as they were. :func:`add_stick_figures`
makes figures that stay, for the user's own renders.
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
from .action_io import GENERATED_FROM_PROPERTY, GENERATED_PROPERTY, read_motion
from .action_io import OWNER_PROPERTY as OWNER_KEY

FIGURE_KEY = "motion_lds_stick_figure"  # on a stick-figure object (value: its armature's name when made)
SHEET_KEY = "motion_lds_sheet"  # on the temporary render data of a sheet (besides OWNER_KEY)
DEFAULT_CELL = (160, 240)  # [px] width, height of one pose
DEFAULT_COLOR = geometry.FIGURE_COLOR
LABEL_COLOR = geometry.LABEL_COLOR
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
    removes the tagged scenes, meshes, cameras, curves, images and materials (and the
    temporary objects and collections of a sheet). Returns how many went.
    """
    removed = 0
    for datablocks, sheet_only in ((bpy.data.objects, True), (bpy.data.collections, True), (bpy.data.scenes, False),
                                   (bpy.data.meshes, False), (bpy.data.cameras, False), (bpy.data.curves, False),
                                   (bpy.data.images, False), (bpy.data.materials, False)):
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
    return _figure_object(armature_object, group_name, radius, color, bones)[0]


def _figure_object(armature_object, group_name: str, radius: float, color, bones):
    """(figure object, (n_vertices,) index into ``bones`` each vertex follows): a stick figure
    skinned to ``bones``, a child of the armature, linked to no collection yet."""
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
    return figure, owners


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
class SheetRow:
    """One row of the sheet: its label (lines split by newlines), the armatures drawn in it, and
    optionally the original they are compared with.

    With a ``ghost`` every armature's bones are coloured by their rotation error against it
    (:func:`core.sheet_layout.bone_errors`) and the ghost is drawn light behind them.
    """

    label: str
    objects: tuple
    ghost: object = None


@dataclass(frozen=True)
class _Pose:
    """One row at one frame: the evaluated figures' corners and frozen copies of their meshes."""

    # (8 * n_figures, 3) world bounding-box corners the cell is framed on: its ghost's when it has one, so a
    # result that strays is seen straying from the original, and a diverged one does not shrink the whole
    # sheet; (0, 3) for a blank cell
    corners: np.ndarray
    snapshots: tuple  # (mesh, (4, 4) world matrix, behind: bool, (3,) world centre) per figure; behind: the ghost


def render_sheet(context, rows, *, every: int, filepath, group_name: str, resolution=DEFAULT_CELL,
                 frames=None, labels: bool = True, view_direction=None, title: str = "") -> Path:
    """Render the poses of armatures every ``every`` frames into one PNG, rows over columns.

    Parameters
    ----------
    context : bpy.types.Context
        Only ``context.scene`` is read (its frame range when no armature is animated).
    rows : sequence of SheetRow or (str, sequence of Object)
        Each row's label and armatures (normally one: a clip's original, then its result per
        input kind, then Generate's clips), and the original a result row is compared with.
    every : int
        Column step [frames]; columns are ``first, first + every, ...`` up to ``last``.
    filepath : str or os.PathLike
        Where the PNG goes (folders created); written to a temporary name, then renamed.
    group_name : str
        Tag of the temporary render data.
    resolution : (int, int)
        One cell (pose) [px], width and height.
    frames : (int, int), optional
        First and last frame; default the union of the armatures' action frame ranges. A row
        draws nothing at frames outside its own armatures' action ranges.
    labels : bool
        Add a left column (one cell wide) with the row labels, a top strip with the frame
        numbers and, with ``title``, a title strip with the title and the colours of the errors.
    view_direction : sequence of 3 floats, optional
        World direction the camera looks along (its vertical part is dropped); default a
        side view of the figures' travel, the travel going right (looking along -X when
        the figures stay in place).
    title : str
        The sheet's title (:func:`core.sheet_layout.title`); none when empty.

    Returns
    -------
    pathlib.Path
        ``filepath``: a ``n_columns * width`` by ``n_rows * height`` px picture, plus the
        label column, frame-number strip and title strip with ``labels``.

    Raises
    ------
    ValueError
        Empty rows, objects that are not armatures, a non-positive ``every``, a cell smaller
        than 16 px, an empty frame range, or a vertical ``view_direction``.

    Notes
    -----
    Every armature gets a temporary stick figure in a temporary scene; the figures are
    evaluated frame by frame there, and a frozen copy of each row's figures at each sampled
    frame is moved into its cell of a flat layout, centred on the figures (on the ghost where
    there is one) horizontally and on the row's whole vertical range, a ghost's copy set back
    behind the result's; one
    orthographic Workbench render then draws the sheet at one scale (the largest extent over
    all cells), over a transparent background composited onto white. (Copies, because a still
    render of a second scene poses armatures as in the user's scene, not at its own frame.)
    Everything made for the sheet is removed afterwards: the user's file, scene, frame and
    render settings are as they were.
    """
    rows = [row if isinstance(row, SheetRow) else SheetRow(str(row[0]), tuple(row[1])) for row in rows]
    cell = _check_sheet_args(rows, every, resolution)
    given_view = None if view_direction is None else geometry.view_along(view_direction)
    first, last = _frame_range([obj for row in rows for obj in row.objects], frames, context.scene)
    sampled = geometry.sampled_frames(first, last, every)
    errors = [[_bone_errors(row.ghost, obj) for obj in row.objects] if row.ghost is not None else None
              for row in rows]
    filepath = Path(filepath)
    with tempfile.TemporaryDirectory(prefix="motion_lds_sheet_") as folder, _SheetScene(group_name) as sheet:
        poses = sheet.sample(rows, errors, sampled)
        corners = [[pose.corners for pose in row] for row in poses]
        view = given_view or geometry.side_view(corners)
        framing = geometry.framing(corners, view, cell)
        units_per_px = framing.height / cell[1]
        label_width, strip, title_height = 0, 0, 0
        n_columns = len(sampled)
        if labels:
            label_width, strip = sheet.add_texts([row.label for row in rows], [str(f) for f in sampled],
                                                 cell, units_per_px, view)
            if title:
                title_height = sheet.add_title(title, label_width + n_columns * cell[0], cell, units_per_px, view)
        layout = Layout(cell, len(rows), n_columns, label_width, strip, units_per_px, title_height)
        sheet.place(poses, framing, layout, view)
        if labels:
            sheet.place_texts(layout, view)
        picture = sheet.render(layout, view, geometry.camera_distance(framing), os.path.join(folder, "sheet.png"))
    _write_png(picture, filepath, group_name)
    return filepath


def _check_sheet_args(rows, every, resolution) -> tuple[int, int]:
    if not rows or any(not row.objects for row in rows):
        raise ValueError("Give at least one row, each with at least one armature")
    for row in rows:
        for obj in (*row.objects, *([row.ghost] if row.ghost is not None else [])):
            _require_armature(obj)
    geometry.check_every(every)
    return geometry.check_cell(resolution)


def _frame_range(objects, frames, scene) -> tuple[float, float]:
    """The given (first, last), else the union of the armatures' action frame ranges, else the scene's."""
    if frames is not None:
        return frames
    ranges = [_action_range(obj) for obj in objects]
    ranges = [r for r in ranges if r is not None]
    if not ranges:
        return scene.frame_start, scene.frame_end
    return min(r[0] for r in ranges), max(r[1] for r in ranges)


def _action_range(obj) -> tuple[float, float] | None:
    action = obj.animation_data.action if obj.animation_data is not None else None
    return None if action is None else tuple(action.frame_range)


def _bone_errors(ghost, obj) -> "geometry.BoneErrors | None":
    """Per frame and bone the rotation error of ``obj`` against ``ghost``; None when they have no
    frame or bone in common (the row is then drawn in one colour)."""
    try:
        return geometry.bone_errors(read_motion(ghost), read_motion(obj))
    except ValueError:
        return None


class _SheetScene:
    """A temporary Workbench scene: stick figures of the sources, the frozen poses, the texts,
    materials and a camera; everything in it is removed on exit."""

    def __init__(self, group_name: str):
        self.group_name = group_name
        self.objects, self.data = [], []  # removed on exit, objects first
        self.labels, self.numbers, self.titles = [], [], []  # text objects, in row and column order
        self.legend = []  # (swatch object, label text object) per error class
        self.figures = {}  # armature name -> (figure object, (n_triangles,) bone name of each triangle)

    def __enter__(self):
        self.fonts = set(bpy.data.fonts)  # the first text curve loads Blender's built-in font
        self.render_results = {image for image in bpy.data.images if image.type == 'RENDER_RESULT'}
        self.scene = self._tag(bpy.data.scenes.new(f"Motion LDS sheet: {self.group_name}"))
        _workbench_settings(self.scene)
        self.sources = self._tag(bpy.data.collections.new(f"Motion LDS sheet sources: {self.group_name}"))
        self.sources.hide_render = True  # evaluated for the poses, never drawn themselves
        self.scene.collection.children.link(self.sources)
        camera = self._tag(bpy.data.cameras.new("Motion LDS sheet camera"))
        camera.type, camera.sensor_fit = 'ORTHO', 'AUTO'
        self.data.append(camera)
        self.scene.camera = self._object("Motion LDS sheet camera", camera)
        self.materials = {"figure": self._material("figure", geometry.FIGURE_COLOR),
                          "ghost": self._material("ghost", geometry.GHOST_COLOR),
                          "label": self._material("label", geometry.LABEL_COLOR)}
        self.error_materials = [self._material(f"error {label}", color) for label, color in
                                zip(geometry.error_legend(), geometry.error_colors())]
        return self

    def __exit__(self, *exc_info):
        for obj in self.objects:
            bpy.data.objects.remove(obj)
        for datablock in self.data:
            _datablocks_of(datablock).remove(datablock)
        bpy.data.collections.remove(self.sources)
        bpy.data.scenes.remove(self.scene)
        for font in set(bpy.data.fonts) - self.fonts:
            if font.users == 0:
                bpy.data.fonts.remove(font)
        for image in [i for i in bpy.data.images if i.type == 'RENDER_RESULT' and i not in self.render_results]:
            bpy.data.images.remove(image)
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

    def _material(self, name: str, color):
        material = self._tag(bpy.data.materials.new(f"Motion LDS sheet {name}"))
        material.diffuse_color = tuple(color)
        self.data.append(material)
        return material

    def figure(self, armature):
        """(stick-figure object, bone name per triangle) of ``armature``, made on first use in the sources."""
        if armature.name not in self.figures:
            bones = [bone for bone in armature.data.bones if bone.use_deform and bone.length > 0]
            if not bones:
                raise ValueError(f"Armature '{armature.name}' has no deforming bones to draw")
            figure, owners = _figure_object(armature, self.group_name, RADIUS_FRACTION * _rest_extent(bones),
                                            geometry.FIGURE_COLOR, bones)
            self._tag(figure)
            self._tag(figure.data)
            self.sources.objects.link(figure)
            self.objects.append(figure)
            self.data.append(figure.data)
            names = np.array([bone.name for bone in bones])
            self.figures[armature.name] = (figure, names[_triangle_owners(figure.data, owners)])
        return self.figures[armature.name]

    def sample(self, rows, errors, frames) -> list[list[_Pose]]:
        """Each row's figures (and ghost) evaluated at each frame: [row][column]; blank outside a row's frames."""
        armatures = dict.fromkeys(obj for row in rows for obj in (*row.objects, *([row.ghost] if row.ghost else [])))
        for armature in armatures:  # evaluated here, so the figures' Armature modifiers follow their poses
            self.sources.objects.link(armature)
            self.figure(armature)
        spans = [[_action_range(obj) for obj in row.objects] for row in rows]
        per_frame = []
        for frame in frames:
            self.scene.frame_set(frame)
            depsgraph = self.scene.view_layers[0].depsgraph
            per_frame.append([self._pose(row, row_errors, span, frame, depsgraph)
                              for row, row_errors, span in zip(rows, errors, spans)])
        return [[poses[r] for poses in per_frame] for r in range(len(rows))]

    def _pose(self, row: SheetRow, errors, spans, frame: int, depsgraph) -> _Pose:
        drawn = [(obj, None if errors is None else errors[i]) for i, (obj, span) in enumerate(zip(row.objects, spans))
                 if span is None or span[0] - 0.5 <= frame <= span[1] + 0.5]
        if not drawn:
            return _Pose(np.empty((0, 3)), ())
        corners, snapshots = [], []
        figures = [(obj, bone_errors, False) for obj, bone_errors in drawn]
        if row.ghost is not None:
            figures.append((row.ghost, None, True))
        # the ghost stands where the row's first armature stands: results are laid out in rows of their own
        to_row = _world(drawn[0][0], depsgraph) @ np.linalg.inv(_world(row.ghost, depsgraph)) \
            if row.ghost is not None else np.eye(4)
        for armature, bone_errors, behind in figures:
            figure, triangle_bones = self.figure(armature)
            evaluated = figure.evaluated_get(depsgraph)
            mesh = self._tag(bpy.data.meshes.new_from_object(evaluated, preserve_all_data_layers=False,
                                                             depsgraph=depsgraph))
            self.data.append(mesh)
            self._paint(mesh, "ghost" if behind else None if bone_errors is not None else "figure",
                        None if bone_errors is None else bone_errors.at(frame), triangle_bones)
            moved = to_row if behind else np.eye(4)
            box = _world_corners(evaluated) @ moved[:3, :3].T + moved[:3, 3]
            if behind or row.ghost is None:
                corners.append(box)
            snapshots.append((mesh, moved @ np.array(evaluated.matrix_world), behind, box.mean(axis=0)))
        return _Pose(np.concatenate(corners), tuple(snapshots))

    def _paint(self, mesh, plain: str | None, bone_errors: dict | None, triangle_bones) -> None:
        """One material for a plain figure or ghost, else each triangle the colour of its bone's error class."""
        if plain is not None or not bone_errors:
            mesh.materials.append(self.materials[plain or "figure"])
        else:
            for material in self.error_materials:
                mesh.materials.append(material)
            classes = geometry.error_classes([bone_errors.get(bone, np.nan) for bone in triangle_bones])
            mesh.polygons.foreach_set("material_index", classes.astype(np.int32))


    def place(self, poses, framing: Framing, layout: Layout, view: View) -> None:
        """A frozen copy of every pose, moved so its framing centre is drawn in its cell's centre;
        a ghost set back behind the figures of its cell."""
        behind = (framing.depth + 0.1 * framing.height) * view.forward
        half = 0.5 * np.array(layout.cell) * layout.units_per_px  # [world units] half a cell across and up
        for r, row in enumerate(poses):
            for c, pose in enumerate(row):
                target = layout.world(*layout.cell_centre(r, c), view)
                shift = target - framing.centres[r, c]
                for mesh, matrix, is_ghost, centre in pose.snapshots:
                    # a result far from its original is drawn at its cell's edge, not in another row's cell
                    offset = np.array([(centre + shift - target) @ axis for axis in (view.right, view.up)])
                    pulled = (np.clip(offset, -half, half) - offset) @ np.stack([view.right, view.up])
                    obj = self._object(mesh.name, mesh)
                    obj.matrix_world = _matrix(matrix[:3, :3], matrix[:3, 3] + shift + pulled
                                               + (behind if is_ghost else 0))
                    _sync_material_slots(obj)

    def add_texts(self, labels, numbers, cell, units_per_px: float, view: View) -> tuple[int, int]:
        """Text objects for the row labels and frame numbers, sized to fit their cells.

        Returns (label column width, frame-number strip height) [px]; :meth:`place_texts`
        puts them in place once the layout is known.
        """
        width, height = cell
        self.labels = [self._text(text, view) for text in labels]
        self.numbers = [self._text(text, view) for text in numbers]
        widest_label, widest_number, tallest = self._text_extents(view)
        tallest_label = self._extents(self.labels, view)[1]
        px_per_unit = min(0.9 * width / widest_label, 0.9 * width / widest_number, 0.1 * height / tallest,
                          0.5 * height / tallest_label)
        for obj in (*self.labels, *self.numbers):
            obj.data.size = px_per_unit * units_per_px
        return width, max(12, int(round(2.0 * px_per_unit * tallest)))

    def add_title(self, title: str, picture_width: int, cell, units_per_px: float, view: View) -> int:
        """The title and, below it, the error colours with their lower edges [deg]; returns the strip's height [px]."""
        line = max(16, int(round(0.14 * cell[1])))
        self.titles = [self._text(title, view), self._text("bone rotation error [deg]:", view)]
        self.legend = [(self._swatch(material, view), self._text(label, view))
                       for material, label in zip(self.error_materials, geometry.error_legend())]
        texts = [*self.titles, *(text for _, text in self.legend)]
        self.scene.view_layers[0].update()
        title_width, tallest = self._extents([self.titles[0]], view)[0], self._extents(texts, view)[1]
        px_per_unit = min(0.6 * line / tallest, 0.96 * picture_width / title_width)
        for obj in texts:
            obj.data.size = px_per_unit * units_per_px
        self.line = line
        return 2 * line

    def _swatch(self, material, view: View):
        mesh = self._tag(bpy.data.meshes.new("Motion LDS sheet swatch"))
        self.data.append(mesh)
        corners = np.array([(-0.5, -0.5, 0.0), (0.5, -0.5, 0.0), (0.5, 0.5, 0.0), (-0.5, 0.5, 0.0)])
        mesh.from_pydata(corners.tolist(), [], [(0, 1, 2, 3)])
        mesh.materials.append(material)
        obj = self._object("Motion LDS sheet swatch", mesh)
        obj.matrix_world = _matrix(view.basis(), np.zeros(3))
        return obj

    def _text(self, text: str, view: View):
        curve = self._tag(bpy.data.curves.new("Motion LDS sheet text", 'FONT'))
        self.data.append(curve)
        curve.body, curve.align_x, curve.align_y = text, 'CENTER', 'CENTER'
        curve.materials.append(self.materials["label"])
        obj = self._object("Motion LDS sheet text", curve)
        obj.matrix_world = _matrix(view.basis(), np.zeros(3))
        obj.color = LABEL_COLOR
        return obj

    def _extents(self, objects, view: View) -> tuple[float, float]:
        """(widest, tallest) of text objects as they are now [world units]; tiny for empty texts."""
        self.scene.view_layers[0].update()
        depsgraph = self.scene.view_layers[0].depsgraph
        axes = np.stack([view.right, view.up], axis=1)
        extents = np.array([np.ptp(_world_corners(obj.evaluated_get(depsgraph)) @ axes, axis=0) for obj in objects])
        tiny = 1e-6  # an empty label has no extent
        return max(float(extents[:, 0].max()), tiny), max(float(extents[:, 1].max()), tiny)

    def _text_extents(self, view: View) -> tuple[float, float, float]:
        """(widest label, widest frame number, tallest text) at size 1 [world units]."""
        widest_label, tallest_label = self._extents(self.labels, view)
        widest_number, tallest_number = self._extents(self.numbers, view)
        return widest_label, widest_number, max(tallest_label / max(_lines(self.labels), 1), tallest_number)

    def place_texts(self, layout: Layout, view: View) -> None:
        """Labels centred in the left column, frame numbers centred in the top strip, the title and the
        error legend centred in the title strip."""
        targets = [layout.world(0.5 * layout.label_width, layout.cell_centre(r, 0)[1], view)
                   for r in range(len(self.labels))]
        targets += [layout.world(layout.cell_centre(0, c)[0], layout.title + 0.5 * layout.strip, view)
                    for c in range(len(self.numbers))]
        self.scene.view_layers[0].update()
        depsgraph = self.scene.view_layers[0].depsgraph
        for obj, target in zip((*self.labels, *self.numbers), targets):
            _centre_on(obj, target, view, depsgraph)
        if self.titles:
            self._place_title(layout, view, depsgraph)

    def _place_title(self, layout: Layout, view: View, depsgraph) -> None:
        width = layout.size[0]
        _centre_on(self.titles[0], layout.world(0.5 * width, 0.5 * self.line, view), view, depsgraph)
        # the legend: caption, then a swatch and its label per class, centred on the second line
        unit = layout.units_per_px
        swatch = 0.5 * self.line * unit
        gap = 0.25 * self.line * unit
        axes = np.stack([view.right, view.up], axis=1)
        widths = [np.ptp(_world_corners(obj.evaluated_get(depsgraph)) @ axes, axis=0)[0]
                  for obj in (self.titles[1], *(text for _, text in self.legend))]
        total = widths[0] + sum(gap + swatch + 0.5 * gap + w for w in widths[1:])
        x = 0.5 * width * unit - 0.5 * total  # [world units] from the picture's left edge
        y = 1.5 * self.line
        _centre_on(self.titles[1], layout.world((x + 0.5 * widths[0]) / unit, y, view), view, depsgraph)
        x += widths[0]
        for (square, text), text_width in zip(self.legend, widths[1:]):
            x += gap
            square.matrix_world = _matrix(view.basis() * swatch, layout.world((x + 0.5 * swatch) / unit, y, view))
            x += swatch + 0.5 * gap
            _centre_on(text, layout.world((x + 0.5 * text_width) / unit, y, view), view, depsgraph)
            x += text_width

    def render(self, layout: Layout, view: View, distance: float, path: str) -> np.ndarray:
        """One render of the whole sheet; the picture over white, (height, width, 3) top-down."""
        width, height = layout.size
        camera = self.scene.camera
        camera.data.ortho_scale = max(width, height) * layout.units_per_px
        camera.data.clip_start, camera.data.clip_end = 1e-3 * distance, 3.0 * distance
        camera.matrix_world = _matrix(view.basis(), -distance * view.forward)
        self.scene.render.resolution_x, self.scene.render.resolution_y = width, height
        self.scene.render.filepath = path
        bpy.ops.render.render(write_still=True, scene=self.scene.name)
        return _read_png(path)


def _sync_material_slots(obj) -> None:
    """Make the object take up its mesh's materials now: an object made from a mesh copied out of an
    evaluated one (``new_from_object``) otherwise renders without them in Workbench's material colours,
    that is not at all. Reading ``material_slots`` brings the object's slots in line with its mesh."""
    if len(obj.material_slots) != len(obj.data.materials):
        raise RuntimeError(f"'{obj.name}' has {len(obj.material_slots)} material slots for "
                           f"{len(obj.data.materials)} materials")


def _world(obj, depsgraph) -> np.ndarray:
    """(4, 4) world matrix of an object as evaluated in ``depsgraph``."""
    return np.array(obj.evaluated_get(depsgraph).matrix_world)


def _lines(texts) -> int:
    """The most lines any of the text objects has."""
    return max((obj.data.body.count("\n") + 1 for obj in texts), default=1)


def _centre_on(obj, target: np.ndarray, view: View, depsgraph) -> None:
    """Move a text object so the centre of its bounding box is at world point ``target``."""
    corners = _world_corners(obj.evaluated_get(depsgraph))
    obj.matrix_world = _matrix(view.basis(), np.array(obj.matrix_world)[:3, 3] + target
                               - 0.5 * (corners.min(axis=0) + corners.max(axis=0)))


def _triangle_owners(mesh, owners: np.ndarray) -> np.ndarray:
    """(n_triangles,) index into the figure's bones of each triangle, from its first vertex."""
    loops = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", loops)
    vertices = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", vertices)
    return owners[vertices[loops]]


def _workbench_settings(scene) -> None:
    render = scene.render
    render.engine = 'BLENDER_WORKBENCH'
    render.resolution_percentage = 100
    render.film_transparent = True  # the alpha is the figure mask: composited over white exactly
    render.dither_intensity = 0.0
    render.use_file_extension = False
    render.image_settings.file_format = 'PNG'
    render.image_settings.color_mode = 'RGBA'
    scene.view_settings.view_transform = 'Standard'  # material colours as given, white stays white
    shading = scene.display.shading
    shading.light, shading.color_type = 'STUDIO', 'MATERIAL'  # per-triangle colours: bones by their error
    scene.display.render_aa = '5'  # smooth edges at about half the time of the default 8 samples


def _datablocks_of(datablock):
    """The ``bpy.data`` collection a temporary mesh, curve, camera or material lives in."""
    for kind, datablocks in ((bpy.types.Mesh, bpy.data.meshes), (bpy.types.Curve, bpy.data.curves),
                             (bpy.types.Material, bpy.data.materials)):
        if isinstance(datablock, kind):
            return datablocks
    return bpy.data.cameras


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


EVALUATION_WORDS = {"reconstruction": "in-sample", "generation": "held-out"}


def row_label(kind: str, evaluation: str, rotation_rmse_deg: float) -> str:
    """A result row's label: its input kind, then its evaluation and mean rotation RMSE [deg]."""
    return f"{kind.replace('_', ' ')}\n{EVALUATION_WORDS[evaluation]} {rotation_rmse_deg:.2f}°"


def generated_label(mode: str) -> str:
    return f"Generate\n{mode}"


def comparison_rows(settings, clip: str) -> list[SheetRow]:
    """The sheet's rows of one clip in the results table: its original, then each input
    (reconstructions, then generations) over a ghost of the original, then Generate's clips of it."""
    cells = [row for row in settings.results if row.clip == clip]
    originals = [row.original for row in cells if row.original is not None]
    original = originals[0] if originals else None
    rows = [SheetRow("original", (original,))] if original is not None else []
    rows += [SheetRow(row_label(row.kind, row.evaluation, row.rotation_rmse_deg), (row.object,), original)
             for row in cells if row.object is not None]
    rows += [SheetRow(generated_label(obj[mode_key]), (obj,)) for obj, mode_key in _generated(settings, clip)]
    return rows


def _generated(settings, clip: str) -> list:
    """[(object, its mode property)] of Generate's clips of ``clip`` under the results' tag, by name."""
    objects = [obj for obj in bpy.data.objects if obj.get(OWNER_KEY) == settings.results_owner
               and obj.get(GENERATED_FROM_PROPERTY) == clip and obj.type == 'ARMATURE']
    return [(obj, GENERATED_PROPERTY) for obj in sorted(objects, key=lambda o: o.name)]


def result_frames(settings, clip: str) -> tuple[int, int] | None:
    """(first, last) scene frames the clip's results and Generate's clips cover, None when none is animated.

    A run on a frame range reconstructs only those frames, while the original row keeps the
    whole clip: the sheet shows the frames that can be compared, and as far as a generated
    clip goes on.
    """
    objects = [row.object for row in settings.results if row.clip == clip and row.object is not None]
    objects += [obj for obj, _ in _generated(settings, clip)]
    ranges = [r for r in (_action_range(obj) for obj in objects) if r is not None]
    if not ranges:
        return None
    return int(round(min(r[0] for r in ranges))), int(round(max(r[1] for r in ranges)))


def sheet_title(settings, clip: str) -> str:
    """The title of a clip's sheet: group, clip and the evaluations its rows show."""
    return geometry.title(settings.group_name, clip, [row.evaluation for row in settings.results if row.clip == clip])
