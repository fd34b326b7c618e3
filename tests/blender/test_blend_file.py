"""Results and models live with the .blend: a reopened file generates, saves models and selects results, and
what each result adds to the file stays below what its original action takes (real bpy, synthetic walks)."""

import importlib
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import bpy

GROUP = "Blend Walk"
INPUTS = {"pose_distance", "median"}


@pytest.fixture(scope="module")
def modules(extension):
    return {name: importlib.import_module(f"{extension.module}.{package}.{name}")
            for package, name in (("adapters", "action_io"), ("adapters", "bridge"), ("operators", "models_io"))}


def identify_walkers(scene, folder, import_walk_group, *, n_performers=3, n_frames=(140, 150), inputs=INPUTS,
                     use_blocks=False, **settings):
    """Synthetic walkers imported as BVH and identified at order 4 with the scene settings given; the armatures."""
    objects = import_walk_group(folder, n_performers=n_performers, n_frames=n_frames, seed=11,
                                update_scene_duration=True)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]
    options = scene.motion_lds
    options.group_name, options.inputs, options.use_blocks = GROUP, inputs, use_blocks
    options.order_mode, options.order = "value", 4
    for name, value in settings.items():
        setattr(options, name, value)
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    return objects


@pytest.fixture
def identified(empty_scene, tmp_path, import_walk_group):
    # enough frames for a whole-body median input (60 input channels); a key on every frame, so that clips
    # generated in two sessions compare key by key
    return identify_walkers(empty_scene, tmp_path, import_walk_group, reduce_keys=False)


def keys_of(action_io, obj) -> dict:
    """{(data path, index): (n_keys, 2) float32 keys} of an object's action."""
    out = {}
    for fcurve in action_io.fcurve_owner(obj).fcurves:
        buffer = np.empty(2 * len(fcurve.keyframe_points), dtype=np.float32)
        fcurve.keyframe_points.foreach_get("co", buffer)
        out[(fcurve.data_path, fcurve.array_index)] = buffer.reshape(-1, 2)
    return out


def test_every_model_is_a_tagged_text_of_its_model_file(identified, modules, core):
    owner = modules["bridge"].owner_tag(bpy.context.scene, GROUP)
    stored = modules["models_io"].stored(owner)
    assert set(stored) == {(obj.name, kind, "reconstruction") for obj in identified for kind in INPUTS}
    for (clip, kind, evaluation), text in stored.items():
        source = core.model_file.from_text(text.as_string(), text.name)
        assert (source.clip, source.kind, source.evaluation) == (clip, kind, evaluation)
        assert json.loads(text.as_string())["format"] == core.model_file.FORMAT
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}  # a re-run replaces them
    assert len([t for t in bpy.data.texts if t.get(modules["bridge"].OWNER_KEY) == owner]) == len(stored)
    assert bpy.ops.motion_lds.clear_results() == {'FINISHED'}
    assert modules["models_io"].stored(owner) == {}


REOPEN_SCRIPT = textwrap.dedent("""
    import sys
    import bpy
    if sys.argv[5] not in bpy.context.preferences.addons:
        bpy.ops.preferences.addon_enable(module=sys.argv[5])
    bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
    clip = sys.argv[2]
    assert bpy.ops.motion_lds.generate(clip=clip, kind="pose_distance", mode="extend", extend_cycles=2,
                                       allow_outside_envelope=True) == {'FINISHED'}
    assert bpy.ops.motion_lds.generate(clip=clip, kind="pose_distance", mode="time", factor=1.5,
                                       allow_outside_envelope=True) == {'FINISHED'}
    assert bpy.ops.motion_lds.save_model(filepath=sys.argv[3], clip=clip, kind="median") == {'FINISHED'}
    settings = bpy.context.scene.motion_lds
    assert bpy.ops.motion_lds.select_result(index=len(settings.results) - 1) == {'FINISHED'}
    assert bpy.context.view_layer.objects.active == settings.results[-1].object
    bpy.ops.wm.save_as_mainfile(filepath=sys.argv[4])
    sys.stdout.flush()
    import os
    os._exit(0)  # the bpy module may crash in Python's teardown
""")


def test_a_reopened_blend_generates_the_same_saves_models_and_selects_results(identified, modules, tmp_path,
                                                                            extension, core):
    clip = identified[1].name
    # (the median model of these short clips runs away on any new timeline, which core.guard refuses)
    assert bpy.ops.motion_lds.generate(clip=clip, kind="pose_distance", mode="extend", extend_cycles=2,
                                       allow_outside_envelope=True) == {'FINISHED'}
    assert bpy.ops.motion_lds.generate(clip=clip, kind="pose_distance", mode="time", factor=1.5,
                                       allow_outside_envelope=True) == {'FINISHED'}
    generated = sorted(obj.name for obj in bpy.data.objects if "(generated)" in obj.name)
    assert len(generated) == 2
    before = {name: keys_of(modules["action_io"], bpy.data.objects[name]) for name in generated}
    saved = tmp_path / "session.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))

    # a new Blender process: nothing of this session's memory, only the file
    again, model = tmp_path / "again.blend", tmp_path / "median.json"
    script = tmp_path / "reopen.py"
    script.write_text(REOPEN_SCRIPT)
    completed = subprocess.run([sys.executable, str(script), str(saved), clip, str(model), str(again),
                                extension.module],
                               capture_output=True, text=True, timeout=300,
                               env=dict(os.environ, BLENDER_USER_RESOURCES=str(extension.profile)))
    assert completed.returncode == 0, completed.stderr[-2000:]
    assert "run Identify & Reconstruct" not in completed.stdout + completed.stderr

    bpy.ops.wm.open_mainfile(filepath=str(again))
    assert sorted(obj.name for obj in bpy.data.objects if "(generated)" in obj.name) == generated  # replaced
    for name in generated:
        after = keys_of(modules["action_io"], bpy.data.objects[name])
        assert after.keys() == before[name].keys()
        for curve, keys in after.items():
            np.testing.assert_allclose(keys, before[name][curve], atol=1e-5, err_msg=f"{name} {curve}")
    source = modules["models_io"].find(modules["models_io"].owner(bpy.context), clip, "median", "reconstruction")[0]
    np.testing.assert_array_equal(core.model_file.load(model).model.A, source.model.A)


def test_load_model_says_which_kind_with_its_article(identified, tmp_path, capfd):
    path = tmp_path / "median.json"
    clip = identified[0]
    assert bpy.ops.motion_lds.save_model(filepath=str(path), clip=clip.name, kind="median") == {'FINISHED'}
    bpy.context.view_layer.objects.active = clip
    capfd.readouterr()
    assert bpy.ops.motion_lds.load_model(filepath=str(path)) == {'FINISHED'}
    out, err = capfd.readouterr()
    assert f"Loaded a median model (reconstruction) for '{clip.name}'" in out + err
    text = path.read_text().replace('"kind": "median"', '"kind": "average"')
    path.write_text(text)
    assert bpy.ops.motion_lds.load_model(filepath=str(path)) == {'FINISHED'}
    out, err = capfd.readouterr()
    assert f"Loaded an average model (reconstruction) for '{clip.name}'" in out + err


# ---------------------------------------------------------------------------------------------
# What results add to the file


def saved_size(folder, name) -> int:
    path = folder / name
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True, compress=False)
    return path.stat().st_size


def blend_sizes(modules, folder) -> dict:
    """Bytes of the file as it is, without the extension's datablocks, and without any action; and counts."""
    owner = modules["bridge"].owner_tag(bpy.context.scene, GROUP)
    results = [d for d in modules["bridge"].owned_ids(owner) if isinstance(d, bpy.types.Action)]
    originals = [a for a in bpy.data.actions if modules["bridge"].OWNER_KEY not in a]
    sizes = {"results": len(results), "originals": len(originals), "all": saved_size(folder, "all.blend")}
    modules["bridge"].clear_results(owner)
    sizes["without_results"] = saved_size(folder, "without_results.blend")
    for obj in bpy.data.objects:
        if obj.animation_data is not None:
            obj.animation_data.action = None
    for action in list(bpy.data.actions):
        bpy.data.actions.remove(action)
    sizes["without_actions"] = saved_size(folder, "without_actions.blend")
    sizes["per_result"] = (sizes["all"] - sizes["without_results"]) / sizes["results"]
    sizes["per_original"] = (sizes["without_results"] - sizes["without_actions"]) / sizes["originals"]
    return sizes


@pytest.mark.parametrize("reduce_keys", [True, False])
def test_a_result_adds_less_to_the_blend_than_its_original_action(empty_scene, tmp_path, import_walk_group,
                                                                  modules, reduce_keys, capfd):
    capfd.readouterr()
    objects = identify_walkers(empty_scene, tmp_path, import_walk_group, n_frames=(100, 120), use_blocks=True,
                               reduce_keys=reduce_keys)
    out, err = capfd.readouterr()
    assert ("keys reduced to" in out + err) == reduce_keys  # the report says what the tolerance cost
    assert bpy.ops.motion_lds.generate(clip=objects[0].name, kind="pose_distance", mode="extend",
                                       extend_cycles=3, allow_outside_envelope=True) == {'FINISHED'}
    sizes = blend_sizes(modules, tmp_path)
    assert sizes["results"] == 3 * len(INPUTS) + 1
    print(f"reduce_keys={reduce_keys}: {sizes}")
    if reduce_keys:
        # the goal: a result (with its diagnostic curves and its model's text) adds no more than its original action
        assert sizes["per_result"] <= 0.75 * sizes["per_original"]  # measured: 0.5 (CMU walks at 120 fps: 0.1)
    else:
        assert sizes["per_result"] > sizes["per_original"]  # every frame keyed, and the clip extended 3 cycles


def test_reduced_results_stay_within_the_tolerance_of_the_exact_ones(empty_scene, tmp_path, import_walk_group,
                                                                    modules, core):
    objects = identify_walkers(empty_scene, tmp_path, import_walk_group, n_performers=2, n_frames=(100, 110),
                               inputs={"pose_distance"}, reduce_keys=False, key_tolerance=0.25)
    settings = empty_scene.motion_lds
    action_io = modules["action_io"]
    result = bpy.data.objects[f"{objects[0].name} pose_distance"]
    exact = action_io.read_motion(result)
    assert action_io.key_report(result.animation_data.action) is None
    settings.reduce_keys = True
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    result = bpy.data.objects[f"{objects[0].name} pose_distance"]
    action = result.animation_data.action
    reduced = action_io.read_motion(result)
    report = action_io.key_report(action)
    assert tuple(action.frame_range) == tuple(objects[0].animation_data.action.frame_range)
    assert report.tolerance_deg == pytest.approx(0.25) and report.kept_share < 0.5
    rotations = [i for i, c in enumerate(exact.channels) if c.property == "rotation_euler"]
    change = np.degrees(np.abs(reduced.values[:, rotations] - exact.values[:, rotations]))
    assert change.max() <= 0.25 + 1e-3  # float32 keys
    assert report.largest_rotation_change_deg == pytest.approx(change.max(), abs=1e-3)
    rmse_change = np.abs(core.metrics.rotation_rmse_per_frame(exact, reduced))
    assert rmse_change.mean() == pytest.approx(report.rotation_rms_change_deg, abs=0.01)
