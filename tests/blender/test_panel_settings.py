"""The panel's DTW band, horizon and frame range in real Blender: properties -> Identify -> results.

The settings are set through the scene's properties, the run goes through
``bpy.ops.motion_lds.identify`` (or the modal run's ticks, which a headless Blender cannot
deliver as timer events) of the installed extension, and the expected numbers come from
the installed core run on the same clips cut to the same frames.
"""

import importlib

import numpy as np
import pytest

import bpy

GROUP = "Range Walk"
INPUTS = ("median", "pose_distance")
FRAMES = (5, 58)  # within every clip of the group (64, 69 and 74 frames from frame 1)
ORDER = 3


@pytest.fixture
def group(empty_scene, tmp_path, import_walk_group):
    """Three synthetic walks of 64-74 frames, in the motion group with a fixed order and two inputs."""
    objects = import_walk_group(tmp_path, n_performers=3, n_frames=(60, 80), seed=3, update_scene_duration=True)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]
    settings = empty_scene.motion_lds
    settings.group_name = GROUP
    settings.inputs = set(INPUTS)
    settings.order_mode, settings.order = "value", ORDER
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    return sorted(objects, key=lambda obj: obj.name)


@pytest.fixture(scope="module")
def modules(extension):
    class Modules:
        identify = importlib.import_module(f"{extension.module}.operators.identify")
        bridge = importlib.import_module(f"{extension.module}.adapters.bridge")
        sheet = importlib.import_module(f"{extension.module}.adapters.sheet")
    return Modules


def use_frames(settings, first: int, last: int) -> None:
    settings.use_frame_range = True
    settings.frame_start, settings.frame_end = first, last


def result_collections() -> list:
    return [c.name for c in bpy.data.collections if c.name.startswith("Motion LDS")]


def owned(bridge) -> list:
    return sorted(d.name for d in bridge.owned_ids(bridge.owner_tag(bpy.context.scene, GROUP)))


def test_the_defaults_are_the_cores(group, modules, core):
    job = modules.identify.IdentificationJob(bpy.context)
    assert (job.gathered.settings.band, job.gathered.settings.horizon) == ("auto", "auto")
    assert (core.experiment.Settings().band, core.experiment.Settings().horizon) == ("auto", "auto")
    assert job.frame_range is None
    assert [m.n_frames for m in job.experiment.group] == [64, 69, 74]


@pytest.mark.parametrize("mode, radius, band", [("auto", 9, "auto"), ("none", 9, None), ("value", 9, 9),
                                                ("value", 0, 0)])
@pytest.mark.parametrize("horizon_mode, horizon", [("auto", "auto"), ("value", 4)])
def test_band_and_horizon_reach_the_core_settings(group, modules, mode, radius, band, horizon_mode, horizon):
    settings = bpy.context.scene.motion_lds
    settings.band_mode, settings.band = mode, radius
    settings.horizon_mode, settings.horizon = horizon_mode, 4
    job = modules.identify.IdentificationJob(bpy.context)
    for chosen in (job.gathered.settings, job.experiment.settings):
        assert (chosen.band, chosen.horizon) == (band, horizon)
    assert job.experiment.settings.as_dict()["band"] == band  # what a saved report states
    assert job.experiment.settings.as_dict()["horizon"] == horizon


def test_switching_the_range_on_starts_from_the_scene_range_once(group):
    scene = bpy.context.scene
    settings = scene.motion_lds
    assert (settings.use_frame_range, settings.frame_start, settings.frame_end) == (False, 0, 0)
    scene.frame_start, scene.frame_end = 3, 40
    settings.use_frame_range = True
    assert (settings.frame_start, settings.frame_end) == (3, 40)
    settings.frame_start, settings.frame_end = 10, 30
    settings.use_frame_range = False
    scene.frame_start, scene.frame_end = 1, 250
    settings.use_frame_range = True
    assert (settings.frame_start, settings.frame_end) == (10, 30)  # the user's range is kept


def test_start_and_end_push_each_other_as_the_scene_range_does(group):
    settings = bpy.context.scene.motion_lds
    use_frames(settings, 10, 30)
    settings.frame_start = 50
    assert (settings.frame_start, settings.frame_end) == (50, 50)
    settings.frame_end = 20
    assert (settings.frame_start, settings.frame_end) == (20, 20)


def test_identify_uses_only_the_chosen_frames_with_the_chosen_band_and_horizon(group, modules, action_io, core):
    settings = bpy.context.scene.motion_lds
    use_frames(settings, *FRAMES)
    settings.band_mode, settings.band = "value", 4
    settings.horizon_mode, settings.horizon = "value", 2
    settings.use_blocks = True  # no bone collections: the automatic blocks
    originals = {obj.name: tuple(obj.animation_data.action.frame_range) for obj in group}
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}

    for obj in group:
        assert tuple(obj.animation_data.action.frame_range) == originals[obj.name]  # untouched
        for kind in INPUTS:
            result = bpy.data.objects[f"{obj.name} {kind}"]
            assert tuple(result.animation_data.action.frame_range) == FRAMES
            written = action_io.read_motion(result)
            assert (written.frame_start, written.n_frames) == (FRAMES[0], FRAMES[1] - FRAMES[0] + 1)
    assert settings.results_scope == f"frames {FRAMES[0]}-{FRAMES[1]}, DTW band 4 frames, horizon 2 block rows"

    motions = [action_io.read_motion(obj, name=obj.name).frames(*FRAMES) for obj in group]
    expected = core.experiment.run(motions, inputs=INPUTS, order=ORDER, band=4, horizon=2)
    other = core.experiment.run(motions, inputs=INPUTS, order=ORDER, band=None, horizon="auto")
    table = {(row.clip, row.kind): row.rotation_rmse_deg for row in settings.results}
    assert table.keys() == expected.results.keys()
    for key, value in table.items():
        assert value == pytest.approx(expected.results[key].rotation_rmse_deg, rel=1e-5, abs=1e-9)
    changed = [key for key in table if not np.isclose(other.results[key].rotation_rmse_deg, table[key])]
    assert changed, "band 4 and horizon 2 gave the same errors as full DTW and the automatic horizon"


def test_without_a_range_the_results_cover_whole_clips(group):
    settings = bpy.context.scene.motion_lds
    settings.inputs = {"pose_distance"}
    settings.frame_start, settings.frame_end = FRAMES  # set, but not switched on
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    for obj in group:
        result = bpy.data.objects[f"{obj.name} pose_distance"]
        assert tuple(result.animation_data.action.frame_range) == tuple(obj.animation_data.action.frame_range)
    assert settings.results_scope == "whole clips, full DTW (auto), horizon auto"
    assert bpy.ops.motion_lds.clear_results() == {'FINISHED'}
    assert settings.results_scope == ""


@pytest.mark.parametrize("first, last, message", [
    (5, 70, r"clip 'walk_performer1': frame range 5\.\.70 is not within its frames 1\.\.64"),
    (80, 90, r"clip 'walk_performer1': frame range 80\.\.90 is not within its frames 1\.\.64"),
    (10, 12, r"clip 'walk_performer1' has 3 frames; identification needs at least \d+ frames"),
])
def test_a_bad_range_cancels_naming_the_clip_and_keeps_the_last_results(group, modules, first, last, message):
    settings = bpy.context.scene.motion_lds
    settings.inputs = {"pose_distance"}
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    before = {(row.clip, row.kind): (row.rotation_rmse_deg, row.object) for row in settings.results}
    datablocks, scope = owned(modules.bridge), settings.results_scope

    use_frames(settings, first, last)
    for call in (bpy.ops.motion_lds.identify, lambda: bpy.ops.motion_lds.identify('INVOKE_DEFAULT')):
        with pytest.raises(RuntimeError, match=message):
            call()
        assert modules.identify.ModalRun.active is None
        assert bpy.ops.motion_lds.identify.poll() is True
        assert owned(modules.bridge) == datablocks
        assert {(row.clip, row.kind): (row.rotation_rmse_deg, row.object) for row in settings.results} == before
        assert settings.results_scope == scope
    with pytest.raises(ValueError, match=message):
        modules.identify.IdentificationJob(bpy.context)


def test_a_range_too_short_for_a_block_ends_the_modal_run_with_nothing_written(group, modules):
    """Long enough for the whole-pose check, too short for the Torso's 18-channel median input
    at horizon 3: the failure comes from a step, while the run is modal."""
    settings = bpy.context.scene.motion_lds
    use_frames(settings, *FRAMES)
    settings.horizon_mode, settings.horizon = "value", 3
    context, reports = bpy.context, []
    job = modules.identify.IdentificationJob(context)
    run = modules.identify.ModalRun(context, job, lambda kind, text: reports.append((kind, text)))
    outcomes = []
    while not outcomes or outcomes[-1] == {'RUNNING_MODAL'}:
        outcomes.append(run.tick(context))
        assert len(outcomes) <= job.n_steps + 1
    assert outcomes[-1] == {'CANCELLED'}
    (kind, text), = reports
    assert kind == {'ERROR'}
    assert "clip 'walk_performer1', block 'Torso'" in text and "has 54 frames" in text
    assert modules.identify.ModalRun.active is None and bpy.ops.motion_lds.identify.poll() is True
    assert result_collections() == [] and len(settings.results) == 0 and settings.results_scope == ""


def test_the_comparison_sheet_shows_the_frames_the_results_cover(group, modules, tmp_path):
    settings = bpy.context.scene.motion_lds
    settings.inputs = {"pose_distance"}
    use_frames(settings, *FRAMES)
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    clip = settings.medoid or settings.results[0].clip  # the sheet's clip when no result is active
    assert modules.sheet.result_frames(settings, clip) == FRAMES
    settings.sheet_path, settings.sheet_every = str(tmp_path / "sheet.png"), 20
    bpy.context.view_layer.objects.active = None
    assert bpy.ops.motion_lds.render_sheet() == {'FINISHED'}
    image = bpy.data.images.load(str(tmp_path / "sheet.png"), check_existing=False)
    width = image.size[0]
    bpy.data.images.remove(image)
    columns = len(range(FRAMES[0], FRAMES[1] + 1, 20))  # 3; the whole clip from frame 1 would give 4
    assert width == modules.sheet.DEFAULT_CELL[0] * (1 + columns)
