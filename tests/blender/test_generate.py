"""Generate, Save Model and Load Model in real Blender: BVH import -> identify -> generate -> new armatures.

Expected numbers come from the installed extension's own core on the clips read back from the
imported armatures.
"""

import importlib
import json
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import bpy
from bpy_extras.io_utils import axis_conversion

GROUP = "Generate Walk"
INPUTS = {"pose_distance", "sine"}
# Order-4 models of these 100-frame synthetic walks swing lShin past the clips' range and the guard
# refuses them (tested with scale 40 below); the tests that pass this are about what gets written.
OUTSIDE_OK = True


def _generate(**options):
    """The Generate operator, keeping a clip outside the envelope (see OUTSIDE_OK)."""
    return bpy.ops.motion_lds.generate(allow_outside_envelope=OUTSIDE_OK, **options)


@pytest.fixture(scope="module")
def modules(extension):
    return {name: importlib.import_module(f"{extension.module}.{package}.{name}")
            for package, name in (("adapters", "bridge"), ("operators", "generate"), ("operators", "models_io"))}


def _identify(scene, folder, import_walk_group, representation):
    objects = import_walk_group(folder, n_performers=3, n_frames=(100, 120), seed=7, update_scene_duration=True)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]
    settings = scene.motion_lds
    settings.group_name, settings.inputs, settings.use_blocks = GROUP, INPUTS, False
    settings.order_mode, settings.order, settings.representation = "value", 4, representation
    settings.reduce_keys = False  # a key on every frame: the written clips are compared with the core's exactly
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    return objects


@pytest.fixture
def identified(empty_scene, tmp_path, import_walk_group):
    return _identify(empty_scene, tmp_path, import_walk_group, "euler")


@pytest.fixture
def identified_rotation_vectors(empty_scene, tmp_path, import_walk_group):
    return _identify(empty_scene, tmp_path, import_walk_group, "rotation_vector")


def _owned(modules):
    owner = modules["bridge"].owner_tag(bpy.context.scene, GROUP)
    return {d.name for d in modules["bridge"].owned_ids(owner)}


def _core_generation(modules, core, action_io, objects, clip, kind, text):
    """What the core generates from the same clips: the model of this run, the mode as text."""
    owner = modules["models_io"].owner(bpy.context)
    source, own = modules["models_io"].find(owner, clip, kind, "reconstruction")
    gathered = modules["bridge"].gather_group(bpy.context.scene.motion_lds)
    return core.generate.generate(source, core.generate.build_input(text, source, gathered.motions, own_input=own),
                                  gathered.motions, allow_outside_envelope=OUTSIDE_OK)


def test_extend_writes_a_new_tagged_armature_equal_to_the_core_and_leaves_originals(identified, modules, core,
                                                                                    action_io):
    clip = identified[0]
    originals = {obj.name: obj.animation_data.action for obj in identified}
    before = _owned(modules)
    assert _generate(clip=clip.name, kind="sine", mode="extend", extend_cycles=3) == {'FINISHED'}
    expected = _core_generation(modules, core, action_io, identified, clip.name, "sine", "extend:3")
    name = f"{expected.name} (generated)"
    assert _owned(modules) - before == {name, f"{name} (Motion LDS)"}
    obj = bpy.data.objects[name]
    owner = modules["bridge"].owner_tag(bpy.context.scene, GROUP)
    assert obj[modules["bridge"].OWNER_KEY] == owner and obj.animation_data.action[modules["bridge"].OWNER_KEY] == owner
    written = action_io.read_motion(obj)
    assert written.n_frames == expected.n_frames > action_io.read_motion(clip).n_frames
    np.testing.assert_allclose(written.values, expected.values, atol=1e-4)
    for original in identified:
        assert original.animation_data.action == originals[original.name]
        assert modules["bridge"].OWNER_KEY not in original.animation_data.action


def test_generating_again_replaces_only_that_clip_and_clear_removes_all(identified, modules):
    clip = identified[1].name
    assert _generate(clip=clip, kind="pose_distance", mode="time", factor=2.0) == {'FINISHED'}
    first = _owned(modules)
    assert _generate(clip=clip, kind="pose_distance", mode="time", factor=2.0) == {'FINISHED'}
    assert _owned(modules) == first
    assert _generate(clip=clip, kind="pose_distance", mode="transfer",
                                       transfer_clip=identified[2].name) == {'FINISHED'}
    assert len(_owned(modules) - first) == 2  # one object and its action
    assert bpy.ops.motion_lds.clear_results() == {'FINISHED'}
    assert not _owned(modules)
    assert all(obj.name in bpy.data.objects for obj in identified)


@pytest.mark.parametrize("options, words", [
    ({"kind": "sine", "mode": "scale", "factor": 5.0}, "outside the source's envelope"),
    ({"kind": "sine", "mode": "scale", "factor": 40.0, "allow_outside_envelope": True},
     "far outside its source clips' range"),  # core.guard: never kept
    ({"kind": "median", "mode": "extend"}, "No reconstruction model of clip"),
    ({"kind": "sine", "mode": "transfer", "transfer_clip": "nobody"}, "no clip 'nobody' in the group"),
    ({"kind": "sine", "mode": "sine", "period": 3.0, "cycles": 2.0}, "needs more than the 10 warm frames"),
])
def test_bad_requests_report_one_error_and_write_nothing(identified, modules, options, words):
    before = _owned(modules)
    with pytest.raises(RuntimeError, match=re.escape(words)):
        bpy.ops.motion_lds.generate(clip=identified[0].name, **options)
    assert _owned(modules) == before


def test_a_push_is_not_extended(empty_scene, tmp_path, core, modules):
    paths = core.synthetic.write_sample_group(tmp_path, actions=("push",), n_performers=3, n_frames=(90, 100), seed=2)
    objects = []
    for path in paths:
        assert bpy.ops.import_anim.bvh(filepath=str(path), update_scene_duration=True) == {'FINISHED'}
        objects.append(bpy.context.view_layer.objects.active)
    for obj in objects:
        obj.select_set(True)
    settings = empty_scene.motion_lds
    settings.group_name, settings.inputs, settings.use_blocks = GROUP, {"pose_distance"}, False
    settings.order_mode = "value"
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    before = _owned(modules)
    with pytest.raises(RuntimeError, match="shows no repeated cycle"):
        bpy.ops.motion_lds.generate(clip=objects[0].name, kind="pose_distance", mode="extend")
    assert _owned(modules) == before


def test_saved_model_loads_onto_a_group_armature_and_generates_the_same(identified, modules, tmp_path, action_io):
    path = tmp_path / "model.json"
    clip, other = identified[0], identified[2]
    assert bpy.ops.motion_lds.save_model(filepath=str(path), clip=clip.name, kind="sine") == {'FINISHED'}
    assert json.loads(path.read_text())["format"] == "motion_lds.models"
    bpy.context.view_layer.objects.active = other
    assert bpy.ops.motion_lds.load_model(filepath=str(path)) == {'FINISHED'}
    owner = modules["models_io"].owner(bpy.context)
    loaded, own = modules["models_io"].find(owner, other.name, "sine", "reconstruction")
    saved, _ = modules["models_io"].find(owner, clip.name, "sine", "reconstruction")
    assert own is None and np.array_equal(loaded.model.A, saved.model.A)
    assert _generate(clip=other.name, kind="sine", mode="scale", factor=1.5) == {'FINISHED'}
    assert any(name.startswith(f"{other.name} scale 1.5") for name in _owned(modules))


def test_generate_from_a_rotation_vector_result_equals_the_core(identified_rotation_vectors, modules, core,
                                                               action_io):
    clip = identified_rotation_vectors[0]
    owner = modules["models_io"].owner(bpy.context)
    source, _ = modules["models_io"].find(owner, clip.name, "sine", "reconstruction")
    assert source.representation == "rotation_vector" and source.chart_reference.shape[1] == 4
    for options, text in (({"mode": "extend", "extend_cycles": 3}, "extend:3"),
                          ({"mode": "transfer", "transfer_clip": identified_rotation_vectors[2].name},
                           f"transfer:{identified_rotation_vectors[2].name}")):
        assert _generate(clip=clip.name, kind="sine", **options) == {'FINISHED'}
        expected = _core_generation(modules, core, action_io, identified_rotation_vectors, clip.name, "sine", text)
        written = action_io.read_motion(bpy.data.objects[f"{expected.name} (generated)"])
        assert written.n_frames == expected.n_frames
        np.testing.assert_allclose(written.values, expected.values, atol=1e-4)


def test_a_saved_rotation_vector_model_loads_back_and_generates_the_same(identified_rotation_vectors, modules,
                                                                        tmp_path, action_io):
    clip = identified_rotation_vectors[1]
    assert _generate(clip=clip.name, kind="pose_distance", mode="time", factor=1.5) == {'FINISHED'}
    name = next(obj.name for obj in bpy.data.objects if obj.name.startswith(f"{clip.name} time 1.5"))
    before = action_io.read_motion(bpy.data.objects[name])
    path = tmp_path / "rotation_vectors.json"
    assert bpy.ops.motion_lds.save_model(filepath=str(path), clip=clip.name, kind="pose_distance") == {'FINISHED'}
    document = json.loads(path.read_text())
    schema = json.loads((Path(__file__).resolve().parents[2] / "docs" / "model.schema.json").read_text())
    jsonschema.validate(document, schema)
    assert document["schema"] == 3 and document["representation"] == "rotation_vector"
    owner = modules["models_io"].owner(bpy.context)
    saved, _ = modules["models_io"].find(owner, clip.name, "pose_distance", "reconstruction")
    bpy.context.view_layer.objects.active = clip
    assert bpy.ops.motion_lds.load_model(filepath=str(path)) == {'FINISHED'}
    loaded, own = modules["models_io"].find(owner, clip.name, "pose_distance", "reconstruction")
    assert own is None and loaded is not saved
    np.testing.assert_array_equal(loaded.chart_reference, saved.chart_reference)
    assert _generate(clip=clip.name, kind="pose_distance", mode="time", factor=1.5) == {'FINISHED'}
    after = action_io.read_motion(bpy.data.objects[name])  # the same object, generated again from the file
    np.testing.assert_allclose(after.values, before.values, atol=1e-5)


def test_load_refuses_another_skeleton_and_corrupt_files(identified, modules, tmp_path):
    path = tmp_path / "model.json"
    assert bpy.ops.motion_lds.save_model(filepath=str(path), clip=identified[0].name, kind="sine") == {'FINISHED'}
    renamed = identified[1]
    renamed.data.bones["rToe"].name = "rToeRenamed"
    bpy.context.view_layer.objects.active = renamed
    with pytest.raises(RuntimeError, match=re.escape("it has no channel rToe.rotation_euler[0]")):
        bpy.ops.motion_lds.load_model(filepath=str(path))
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text(path.read_text()[:200])
    bpy.context.view_layer.objects.active = identified[2]
    with pytest.raises(RuntimeError, match="'corrupt.json' is not a Motion LDS model file"):
        bpy.ops.motion_lds.load_model(filepath=str(corrupt))


def test_the_generate_panel_is_registered_with_the_scene_choices(identified):
    assert "MOTION_LDS_PT_generate" in dir(bpy.types)
    choices = bpy.context.scene.motion_lds_generate
    assert choices.mode == "extend" and choices.extend_cycles == 3


def test_a_clip_read_from_an_imported_armature_is_written_back_as_the_same_bvh(empty_scene, tmp_path, core,
                                                                               action_io):
    path = core.synthetic.write_sample_group(tmp_path, actions=("walk",), n_performers=1, n_frames=(40, 41))[0]
    assert bpy.ops.import_anim.bvh(filepath=str(path)) == {'FINISHED'}
    motion = action_io.read_motion(bpy.context.view_layer.objects.active)
    written = tmp_path / "written.bvh"
    to_file = np.array(axis_conversion(from_forward='-Z', from_up='Y').to_3x3().transposed())
    core.bvh.write_bvh(core.bvh.with_identity_rest(motion, axes=to_file), written)
    back, original = core.bvh.read_bvh(written), core.bvh.read_bvh(path)
    assert back.channels == original.channels
    np.testing.assert_allclose(back.skeleton.rest_matrices, original.skeleton.rest_matrices, atol=1e-4)
    # joint positions, not angles: the importer re-rolls some bones when it applies its axis conversion, so a
    # bone's twist about its own axis may be keyed differently from the file, the joints' places are not
    np.testing.assert_allclose(core.kinematics.joint_positions(back), core.kinematics.joint_positions(original),
                               atol=1e-3)  # [cm] float32 keys
