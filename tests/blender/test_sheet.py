"""Stick figures and the contact sheet (Figs. 3-4) in real Blender, on a synthetic walk group.

The figures must follow the pose (checked on evaluated vertices against the bones' posed
head and tail), and the sheet must be a picture of the expected size with a figure in
every cell, none cut off by its cell's edge, result rows over a ghost of the original,
Generate's clips as rows, and the file exactly as it was after rendering.
"""

import importlib

import numpy as np
import pytest

import bpy

GROUP = "Sheet Walk"
INPUTS = {"median", "pose_distance"}
CELL = (96, 144)  # [px] small cells keep the test fast
EVERY = 20
INK = 0.85  # a pixel darker than this (any channel) is not background


@pytest.fixture(scope="module")
def modules(extension):
    class Modules:
        bridge = importlib.import_module(f"{extension.module}.adapters.bridge")
        sheet = importlib.import_module(f"{extension.module}.adapters.sheet")
    return Modules


@pytest.fixture
def import_walkers(import_walk_group):
    """``import_walkers(folder, n_performers)``: this module's sample, walks of 60-70 frames (seed 5)."""
    def import_walkers(folder, n_performers):
        return import_walk_group(folder, n_performers=n_performers, n_frames=(60, 70), seed=5,
                                 update_scene_duration=True)
    return import_walkers


@pytest.fixture
def identified(empty_scene, tmp_path, modules, import_walkers):
    """Two walkers identified with two inputs; returns the rows of the first clip."""
    objects = import_walkers(tmp_path, n_performers=2)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]
    settings = empty_scene.motion_lds
    settings.group_name = GROUP
    settings.inputs = INPUTS
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    clip = settings.members[0].object.name
    kinds = sorted({row.kind for row in settings.results})
    return [("original", [bpy.data.objects[f"{clip} original"]]),
            *((kind, [bpy.data.objects[f"{clip} {kind}"]]) for kind in kinds)]


def tagged(owner_key):
    return sorted((type(d).__name__, d.name) for attr in dir(bpy.data)
                  if isinstance(getattr(bpy.data, attr, None), bpy.types.bpy_prop_collection)
                  for d in getattr(bpy.data, attr) if isinstance(d, bpy.types.ID) and d.get(owner_key) == GROUP)


def evaluated_world_vertices(obj) -> np.ndarray:
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        co = np.empty(3 * len(mesh.vertices))
        mesh.vertices.foreach_get("co", co)
    finally:
        evaluated.to_mesh_clear()
    matrix = np.array(evaluated.matrix_world)
    return co.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]


def group_vertices(obj, group_name) -> np.ndarray:
    index = obj.vertex_groups[group_name].index
    return np.array([v.index for v in obj.data.vertices if any(g.group == index for g in v.groups)])


def test_stick_figure_follows_the_forearm(empty_scene, tmp_path, modules, import_walkers):
    armature = import_walkers(tmp_path, n_performers=1)[0]
    armature.location = (1.0, 2.0, 0.5)  # the figure moves with its armature object
    figure, = modules.sheet.add_stick_figures([armature], group_name=GROUP)
    assert figure.parent == armature and figure[modules.bridge.OWNER_KEY] == GROUP
    assert figure.data[modules.bridge.OWNER_KEY] == GROUP
    assert figure.users_collection[0].get(modules.bridge.OWNER_KEY) == GROUP
    assert {g.name for g in figure.vertex_groups} == {b.name for b in armature.data.bones}
    forearm = group_vertices(figure, "lForeArm")
    rest = np.array([tuple(figure.data.vertices[i].co) for i in forearm])
    bone = armature.data.bones["lForeArm"]
    size = np.ptp([tuple(b.head_local) for b in armature.data.bones], axis=0).max()
    centres = []
    for frame in (empty_scene.frame_start, empty_scene.frame_start + 15):
        empty_scene.frame_set(frame)
        posed = armature.pose.bones["lForeArm"]
        world = np.array(armature.matrix_world)
        head, tail = (world[:3, :3] @ np.array(p) + world[:3, 3] for p in (posed.head, posed.tail))
        vertices = evaluated_world_vertices(figure)[forearm]
        # a stick and two spheres centred on the bone: their vertices average to the bone's midpoint
        np.testing.assert_allclose(vertices.mean(axis=0), 0.5 * (head + tail), atol=1e-4 * size)
        deform = world @ np.array(posed.matrix) @ np.linalg.inv(np.array(bone.matrix_local))
        expected = rest[0] @ deform[:3, :3].T + deform[:3, 3]
        np.testing.assert_allclose(vertices[0], expected, atol=1e-4 * size)
        centres.append(vertices.mean(axis=0))
    assert np.linalg.norm(centres[1] - centres[0]) > 0.02 * size  # the forearm did move

    again, = modules.sheet.add_stick_figures([armature], group_name=GROUP, radius=0.5)
    assert [c for c in armature.children if c.get(modules.sheet.FIGURE_KEY)] == [again]  # replaced, not added


def test_sheet_has_a_figure_in_every_cell(identified, tmp_path, modules):
    scene = bpy.context.scene
    render_before = (scene.render.engine, scene.render.resolution_x, scene.render.filepath, scene.frame_current)
    scenes = set(bpy.data.scenes)
    original = identified[0][1][0]
    pose_before = np.array(original.pose.bones["lForeArm"].matrix)
    path = modules.sheet.render_sheet(bpy.context, identified, every=EVERY, filepath=tmp_path / "out" / "sheet.png",
                                      group_name=GROUP, resolution=CELL)
    assert path.is_file() and not any(p.name.startswith(".") for p in path.parent.iterdir())
    assert set(bpy.data.scenes) == scenes
    assert (scene.render.engine, scene.render.resolution_x, scene.render.filepath, scene.frame_current) == render_before
    np.testing.assert_array_equal(np.array(original.pose.bones["lForeArm"].matrix), pose_before)

    action = identified[0][1][0].animation_data.action
    n_columns = len(range(int(action.frame_range[0]), int(action.frame_range[1]) + 1, EVERY))
    picture = read_png(path)
    width, height = CELL
    label_width = width
    strip = picture.shape[0] - len(identified) * height
    assert picture.shape[1] == label_width + n_columns * width and 12 <= strip < height // 2
    assert picture.std() > 0.05
    ink = picture.min(axis=2) < INK
    for r in range(len(identified)):
        rows = slice(strip + r * height, strip + (r + 1) * height)
        assert ink[rows, :label_width].any(), f"no label in row {r}"
        for c in range(n_columns):
            cell = ink[rows, label_width + c * width:label_width + (c + 1) * width]
            assert cell.mean() > 0.01, f"cell ({r}, {c}) is nearly blank"
            edges = np.concatenate([cell[0], cell[-1], cell[:, 0], cell[:, -1]])
            assert not edges.any(), f"the figure in cell ({r}, {c}) touches the cell's edge"
            figure_rows = np.flatnonzero(cell.any(axis=1))
            assert np.ptp(figure_rows) > 0.5 * height, f"the figure in cell ({r}, {c}) is not upright"
    for c in range(n_columns):
        assert ink[:strip, label_width + c * width:label_width + (c + 1) * width].any(), f"no frame number {c}"

    bare = modules.sheet.render_sheet(bpy.context, identified[:2], every=EVERY, filepath=tmp_path / "bare.png",
                                      group_name=GROUP, resolution=CELL, labels=False, frames=(1, 2 * EVERY))
    assert read_png(bare).shape == (2 * height, 2 * width, 3)


def read_png(path) -> np.ndarray:
    """(height, width, 3) floats, top row first."""
    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        width, height = image.size
        pixels = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    return pixels.reshape(height, width, 4)[::-1, :, :3]


def test_clear_results_and_remove_sheet_data_leave_nothing_tagged(identified, tmp_path, modules):
    armature = identified[0][1][0]
    modules.sheet.add_stick_figures([armature], group_name=GROUP)  # figures the user keeps
    owner = modules.bridge.OWNER_KEY
    assert any(kind == "Mesh" for kind, _ in tagged(owner))
    modules.bridge.clear_results(GROUP)
    modules.sheet.remove_sheet_data(GROUP)
    assert tagged(owner) == []


def everything():
    """Every datablock of the file by type and name, every object's parent and collections, and the scene's frame."""
    blocks = sorted((type(d).__name__, d.name) for attr in dir(bpy.data)
                    if isinstance(getattr(bpy.data, attr, None), bpy.types.bpy_prop_collection)
                    for d in getattr(bpy.data, attr) if isinstance(d, bpy.types.ID))
    relations = sorted((o.name, o.parent.name if o.parent else "", tuple(sorted(c.name for c in o.users_collection)))
                       for o in bpy.data.objects)
    return blocks, relations, bpy.context.scene.frame_current


def test_the_operator_leaves_the_file_as_it_was(identified, tmp_path, modules):
    settings = bpy.context.scene.motion_lds
    settings.sheet_path, settings.sheet_every = str(tmp_path / "sheet.png"), EVERY
    bpy.context.view_layer.objects.active = None
    before = everything()
    assert bpy.ops.motion_lds.render_sheet() == {'FINISHED'}
    assert everything() == before  # no stick figure, material, font, camera, image or scene left behind
    assert bpy.ops.motion_lds.render_sheet() == {'FINISHED'}  # and again: nothing piles up
    assert everything() == before


def test_result_rows_show_their_error_over_a_ghost_of_the_original(identified, tmp_path, modules):
    settings = bpy.context.scene.motion_lds
    clip = settings.members[0].object.name
    rows = modules.sheet.comparison_rows(settings, clip)
    results = [row for row in settings.results if row.clip == clip]
    assert [row.label for row in rows] == ["original"] + [
        f"{row.kind.replace('_', ' ')}\nin-sample {row.rotation_rmse_deg:.2f}°" for row in results]
    original = bpy.data.objects[f"{clip} original"]
    assert rows[0].ghost is None and all(row.ghost == original for row in rows[1:])
    assert modules.sheet.sheet_title(settings, clip) == f"{GROUP}: clip {clip} · reconstruction (in-sample)"

    # a ghost drawn alone in its row: its grey is the only ink besides the labels
    path = modules.sheet.render_sheet(bpy.context, [modules.sheet.SheetRow("ghost", (original,), original)],
                                      every=EVERY, filepath=tmp_path / "ghost.png", group_name=GROUP,
                                      resolution=CELL, labels=False)
    picture = read_png(path)
    ink = picture.min(axis=2) < INK
    assert ink.any()
    colours = picture[ink]
    # the result is drawn in the colour of no error over its ghost: dark, and the ghost's light grey peeks out
    # nowhere, since a clip equals itself
    assert np.median(colours.max(axis=1)) < 0.5


def test_generated_clips_are_rows_of_their_clips_sheet(identified, tmp_path, modules):
    settings = bpy.context.scene.motion_lds
    clip = settings.members[0].object.name
    assert bpy.ops.motion_lds.generate(clip=clip, kind="pose_distance", mode="extend", extend_cycles=1,
                                       allow_outside_envelope=True) == {'FINISHED'}
    rows = modules.sheet.comparison_rows(settings, clip)
    assert rows[-1].label.startswith("Generate\nextend") and rows[-1].ghost is None
    generated = rows[-1].objects[0]
    assert modules.sheet.result_frames(settings, clip)[1] == int(generated.animation_data.action.frame_range[1])
    settings.sheet_path, settings.sheet_every = str(tmp_path / "sheet.png"), EVERY
    bpy.context.view_layer.objects.active = None
    assert bpy.ops.motion_lds.render_sheet() == {'FINISHED'}
    picture = read_png(tmp_path / "sheet.png")
    width, height = modules.sheet.DEFAULT_CELL
    first, last = modules.sheet.result_frames(settings, clip)
    n_columns = len(range(first, last + 1, EVERY))
    assert picture.shape[1] == width * (1 + n_columns)
    ink = picture.min(axis=2) < INK
    bottom = ink[-height:, width:]  # the generated row
    assert all(bottom[:, c * width:(c + 1) * width].mean() > 0.01 for c in range(n_columns))
    original_row = ink[-len(rows) * height:-(len(rows) - 1) * height, width:]
    action = bpy.data.objects[f"{clip} original"].animation_data.action
    past_the_clip = [c for c, frame in enumerate(range(first, last + 1, EVERY)) if frame > action.frame_range[1]]
    assert past_the_clip and all(not original_row[:, c * width:(c + 1) * width].any() for c in past_the_clip)


def test_bad_arguments_are_refused(empty_scene, tmp_path, modules, import_walkers):
    mesh_object = bpy.data.objects.new("not an armature", bpy.data.meshes.new("m"))
    with pytest.raises(ValueError, match="not an armature"):
        modules.sheet.add_stick_figures([mesh_object], group_name=GROUP)
    armature = import_walkers(tmp_path, n_performers=1)[0]
    with pytest.raises(ValueError, match="every"):
        modules.sheet.render_sheet(bpy.context, [("a", [armature])], every=0, filepath=tmp_path / "x.png",
                                   group_name=GROUP)
    with pytest.raises(ValueError, match="vertical"):
        modules.sheet.render_sheet(bpy.context, [("a", [armature])], every=5, filepath=tmp_path / "x.png",
                                   group_name=GROUP, view_direction=(0, 0, -1))
    assert not (tmp_path / "x.png").exists()


def test_render_comparison_sheet_operator(identified, tmp_path, modules):
    settings = bpy.context.scene.motion_lds
    assert settings.sheet_path.startswith("//")  # next to the .blend file by default
    with pytest.raises(RuntimeError, match="Save the .blend file first"):
        bpy.ops.motion_lds.render_sheet()  # an unsaved file has no folder
    settings.sheet_path = str(tmp_path / "operator" / "sheet.png")
    settings.sheet_every = EVERY
    clip = settings.results[-1].clip
    bpy.context.view_layer.objects.active = settings.results[-1].object  # the active result's clip is drawn
    assert bpy.ops.motion_lds.render_sheet() == {'FINISHED'}
    picture = read_png(tmp_path / "operator" / "sheet.png")
    action = bpy.data.objects[f"{clip} original"].animation_data.action
    n_columns = len(range(int(action.frame_range[0]), int(action.frame_range[1]) + 1, EVERY))
    width, height = modules.sheet.DEFAULT_CELL
    rows = 1 + len(INPUTS)  # original, then each input
    assert picture.shape[1] == width * (1 + n_columns)
    assert 12 <= picture.shape[0] - rows * height < height // 2

    settings.sheet_every = 10 ** 6  # one column: the operator passes the setting through
    settings.sheet_path = str(tmp_path / "one column.png")
    assert bpy.ops.motion_lds.render_sheet() == {'FINISHED'}
    assert read_png(tmp_path / "one column.png").shape[1] == 2 * width

    assert bpy.ops.motion_lds.clear_results() == {'FINISHED'}
    assert bpy.ops.motion_lds.render_sheet.poll() is False
