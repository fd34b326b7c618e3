"""The extension's operators end to end in real Blender: BVH import -> group -> identify -> results.

Everything goes through ``bpy.ops.motion_lds.*`` of the installed extension; expected
numbers come from the installed extension's own core run on the same data.
"""

import importlib

import numpy as np
import pytest

import bpy

INPUTS = {"median", "pose_distance"}
N_PERFORMERS = 3
GROUP = "Test Walk"


def select_only(objects):
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]


def key_snapshot(action_io, obj):
    """Every F-Curve's key data of the object's action, as bytes, keyed by (data path, index)."""
    snapshot = {}
    for fcurve in action_io.fcurve_owner(obj).fcurves:
        buffer = np.empty(2 * len(fcurve.keyframe_points), dtype=np.float32)
        fcurve.keyframe_points.foreach_get("co", buffer)
        snapshot[(fcurve.data_path, fcurve.array_index)] = buffer.tobytes()
    return snapshot


@pytest.fixture
def group(empty_scene, tmp_path, import_walk_group):
    objects = import_walk_group(tmp_path, n_performers=N_PERFORMERS, n_frames=(60, 80), seed=3,
                                update_scene_duration=True)
    select_only(objects)
    settings = empty_scene.motion_lds
    settings.group_name = GROUP
    settings.inputs = INPUTS
    settings.reduce_keys = False  # a key on every frame: the written results are compared with the core's exactly
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    return objects


def owned(module_bridge):
    owner = module_bridge.owner_tag(bpy.context.scene, GROUP)
    return sorted((type(d).__name__, d.name) for d in module_bridge.owned_ids(owner))


@pytest.fixture(scope="module")
def bridge(extension):
    return importlib.import_module(f"{extension.module}.adapters.bridge")


def test_add_selected_lists_every_armature_once(group):
    settings = bpy.context.scene.motion_lds
    assert [m.object for m in settings.members] == sorted(group, key=lambda o: o.name)
    assert bpy.ops.motion_lds.group_add_selected() == {'CANCELLED'}  # already there: nothing added
    assert len(settings.members) == N_PERFORMERS


def test_assign_body_parts_creates_the_five_collections_and_keeps_existing(group):
    custom = group[0].data.collections.new("Torso")  # the user's own Torso stays as it is
    custom.assign(group[0].data.bones["head"])
    assert bpy.ops.motion_lds.assign_body_parts() == {'FINISHED'}
    for obj in group:
        names = set(obj.data.collections_all.keys())
        assert {"Torso", "Left Arm", "Right Arm", "Left Leg", "Right Leg"} <= names
        arm = obj.data.collections_all["Left Arm"]
        assert "lForeArm" in {bone.name for bone in arm.bones}
        assert "rThigh" in {bone.name for bone in obj.data.collections_all["Right Leg"].bones}
    assert [b.name for b in group[0].data.collections_all["Torso"].bones] == ["head"]
    settings = bpy.context.scene.motion_lds
    assert {b.name for b in settings.blocks if b.use} >= {"Torso", "Left Arm", "Right Leg"}


def test_identify_writes_rows_of_results_and_leaves_originals_untouched(group, action_io, bridge, core):
    settings = bpy.context.scene.motion_lds
    assert bpy.ops.motion_lds.assign_body_parts() == {'FINISHED'}
    before = {obj.name: key_snapshot(action_io, obj) for obj in group}
    originals = {obj.name: obj.animation_data.action for obj in group}
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}

    collection = bpy.data.collections[f"Motion LDS: {GROUP}"]
    kinds = [k for k in core.experiment.signals.INPUT_KINDS if k in INPUTS]
    expected_names = {f"{obj.name} {kind}" for obj in group for kind in ["original", *kinds]}
    assert {obj.name for obj in collection.objects} == expected_names
    for obj in group:
        assert key_snapshot(action_io, obj) == before[obj.name]
        assert obj.animation_data.action == originals[obj.name]
        assert bpy.data.objects[f"{obj.name} original"].animation_data.action == originals[obj.name]
        source = action_io.read_motion(obj)
        for kind in kinds:
            result = bpy.data.objects[f"{obj.name} {kind}"]
            action = result.animation_data.action
            assert action != originals[obj.name]
            assert action.get(bridge.OWNER_KEY) == bridge.owner_tag(bpy.context.scene, GROUP)
            if bpy.app.version >= (4, 4, 0):  # slotted actions: each slot is named after its own action
                assert [slot.name_display for slot in action.slots] == [action.name]
            assert tuple(action.frame_range) == tuple(originals[obj.name].frame_range)
            written = action_io.read_motion(result)
            assert written.channels == source.channels and written.n_frames == source.n_frames
            rmse = core.metrics.rotation_rmse_per_frame(source, written)
            keyed = np.array([result.animation_data.action and
                              _property_curve(action_io, result).evaluate(source.frame_start + f)
                              for f in range(source.n_frames)])
            np.testing.assert_allclose(keyed, rmse, atol=2e-3)
    assert len(settings.results) == N_PERFORMERS * len(kinds)
    assert settings.medoid in {obj.name for obj in group}


def _property_curve(action_io, obj):
    for fcurve in action_io.fcurve_owner(obj).fcurves:
        if fcurve.data_path == '["motion_lds_rmse_deg"]':
            return fcurve
    raise AssertionError(f"{obj.name} has no RMSE curve")


# The automatic order (validated per block and input) is the slowest path: it runs once; the
# whole-body variant uses a fixed order, which also covers the panel's Order field, and only the
# pose distance: a 60-channel median input would need 125 frames (core.sysid.minimum_frames).
@pytest.mark.parametrize("use_blocks, blocks, order, inputs", [(True, "auto", "auto", INPUTS),
                                                               (False, "none", 6, {"pose_distance"})])
def test_rmse_equals_the_core_run_on_the_same_data(group, action_io, core, use_blocks, blocks, order, inputs):
    settings = bpy.context.scene.motion_lds
    settings.use_blocks = use_blocks  # no bone collections assigned: automatic blocks from bone names
    settings.inputs = inputs
    settings.order_mode = "auto" if order == "auto" else "value"
    if order != "auto":
        settings.order = order
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    motions = [action_io.read_motion(obj, name=obj.name) for obj in group]
    kinds = [k for k in core.experiment.signals.INPUT_KINDS if k in inputs]
    expected = core.experiment.run(motions, inputs=kinds, blocks=blocks, order=order)
    table = {(row.clip, row.kind): row for row in settings.results}
    assert table.keys() == expected.results.keys()
    for key, row in table.items():
        assert row.rotation_rmse_deg == pytest.approx(expected.results[key].rotation_rmse_deg, rel=1e-5)
        assert row.geodesic_rmse_deg == pytest.approx(expected.results[key].geodesic_rmse_deg, rel=1e-5)
        assert row.order == expected.results[key].order
        assert row.object.name == f"{key[0]} {key[1]}"


def test_rerun_replaces_and_clear_removes_only_what_was_created(group, bridge):
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    first = owned(bridge)
    users = {obj.name for obj in bpy.data.objects if bridge.OWNER_KEY not in obj}
    user_actions = {a.name for a in bpy.data.actions if bridge.OWNER_KEY not in a}
    bpy.context.scene.motion_lds.method = "n4sid"
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    assert owned(bridge) == first  # same objects, actions and collection names: replaced, not added
    assert bpy.ops.motion_lds.clear_results() == {'FINISHED'}
    assert owned(bridge) == []
    assert {obj.name for obj in bpy.data.objects} == users
    assert {a.name for a in bpy.data.actions} == user_actions
    assert len(bpy.context.scene.motion_lds.results) == 0


def _datablock_counts():
    return (len(bpy.data.objects), len(bpy.data.actions), len(bpy.data.collections))


def test_mismatched_bones_cancel_with_the_missing_bones_named(group):
    arm = group[1].data
    bpy.context.view_layer.objects.active = group[1]
    bpy.ops.object.mode_set(mode='EDIT')
    arm.edit_bones.remove(arm.edit_bones["lToe"])
    bpy.ops.object.mode_set(mode='OBJECT')
    counts = _datablock_counts()
    with pytest.raises(RuntimeError, match="lacks bones lToe"):
        bpy.ops.motion_lds.identify()
    assert _datablock_counts() == counts


def test_armature_without_action_cancels(group):
    group[2].animation_data.action = None
    counts = _datablock_counts()
    with pytest.raises(RuntimeError, match=group[2].name):
        bpy.ops.motion_lds.identify()
    assert _datablock_counts() == counts


def test_too_short_clip_cancels_with_the_minimum(empty_scene, tmp_path, import_walk_group):
    objects = import_walk_group(tmp_path, n_performers=2, n_frames=(3, 3), seed=3, update_scene_duration=True)
    select_only(objects)
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    counts = _datablock_counts()
    with pytest.raises(RuntimeError, match=r"at least \d+ frames"):
        bpy.ops.motion_lds.identify()
    assert _datablock_counts() == counts


def test_identify_is_disabled_for_an_empty_group(empty_scene):
    assert not bpy.ops.motion_lds.identify.poll()
    assert not bpy.ops.motion_lds.group_add_selected.poll()
    with pytest.raises(RuntimeError):
        bpy.ops.motion_lds.identify()


def test_results_are_not_clips(group, bridge):
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    results = [obj for obj in bpy.data.objects if bridge.OWNER_KEY in obj]
    select_only(results)
    assert bpy.ops.motion_lds.group_add_selected() == {'CANCELLED'}  # nothing added: all are results
    settings = bpy.context.scene.motion_lds
    settings.members.add().object = results[0]  # forced in from Python
    before = owned(bridge)
    with pytest.raises(RuntimeError, match="is a Motion LDS result"):
        bpy.ops.motion_lds.identify()
    assert owned(bridge) == before


def test_clear_finds_the_results_after_the_group_is_renamed(group, bridge):
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    assert owned(bridge)
    settings = bpy.context.scene.motion_lds
    settings.group_name = "Renamed"
    assert bpy.ops.motion_lds.clear_results() == {'FINISHED'}
    assert owned(bridge) == [] and not [d for d in bpy.data.objects if bridge.OWNER_KEY in d]


def test_parented_armature_results_sit_in_world_space_beside_it(group):
    parent = bpy.data.objects.new("Mover", None)
    bpy.context.scene.collection.objects.link(parent)
    parent.location = (10.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    group[0].parent = parent
    bpy.context.view_layer.update()
    expected = group[0].matrix_world.translation.copy()
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    bpy.context.view_layer.update()
    original = bpy.data.objects[f"{group[0].name} original"]
    assert (original.matrix_world.translation - expected).length < 1e-6


def test_nla_tweak_mode_is_refused_before_any_work(group):
    animation = group[0].animation_data
    track = animation.nla_tracks.new()
    track.strips.new("clip", 1, animation.action)
    animation.use_tweak_mode = True
    counts = _datablock_counts()
    with pytest.raises(RuntimeError, match="tweak mode"):
        bpy.ops.motion_lds.identify()
    assert _datablock_counts() == counts
