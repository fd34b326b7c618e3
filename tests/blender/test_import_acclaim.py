"""File > Import > Acclaim of the installed extension in real Blender: the armature reproduces the ASF/AMC FK."""

import importlib

import numpy as np
import pytest

import bpy
from bpy_extras.io_utils import axis_conversion

# Six bones: no dof (hip), 1-dof (shin, hand), 2-dof in a non-XYZ order (chest), axes with several
# orders, directions along an ASF axis (thigh, arm) and not (shin, neck); the root winds past 360 deg.
ASF = """:version 1.10
:name Tester
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 10 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name hip
     direction 0.6 -0.8 0
     length 2
     axis 0 0 0  XYZ
  end
  begin
     id 2
     name thigh
     direction 0 -1 0
     length 6
     axis 0 0 0  XYZ
    dof rx ry rz
  end
  begin
     id 3
     name shin
     direction 0.342020 -0.939693 0
     length 5
     axis 0 0 25  XYZ
    dof rx
    limits (-10.0 170.0)
  end
  begin
     id 4
     name chest
     direction 0 1 0
     length 4
     axis 10 -20 30 ZYX
    dof rz rx
  end
  begin
     id 5
     name arm
     direction 1 0 0
     length 4
     axis 180 -30 -90 XYZ
    dof rx ry rz
  end
  begin
     id 6
     name hand
     direction 1 0 0
     length 1.5
     axis 0 90 90 XYZ
    dof ry
  end
  begin
     id 7
     name neck
     direction 0.1 0.9 0.3
     length 1.5
     axis 5 0 -5 XYZ
    dof rx ry rz
  end
:hierarchy
  begin
    root hip chest
    hip thigh
    thigh shin
    chest arm neck
    arm hand
  end
"""
DOF = {"root": 6, "thigh": 3, "shin": 1, "chest": 2, "arm": 3, "hand": 1, "neck": 3}


def amc_text(n_frames, seed):
    rng = np.random.default_rng(seed)
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for frame in range(n_frames):
        lines.append(str(frame + 1))
        for name, width in DOF.items():
            values = rng.uniform(-70, 70, width)
            if name == "root":
                values[:3] = rng.uniform(-5, 5, 3)
                values[4] = 70.0 * frame  # heading winds past 360 degrees
            lines.append(" ".join([name] + [f"{v:.6f}" for v in values]))
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def importer(extension):
    """The installed extension's operators.import_acclaim, registered (also when the add-on does not yet)."""
    module = importlib.import_module(f"{extension.module}.operators.import_acclaim")
    registered_here = not module.IMPORT_ANIM_OT_motion_lds_acclaim.is_registered
    if registered_here:
        module.register()
    yield module
    if registered_here:
        module.unregister()


@pytest.fixture(scope="module")
def core_acclaim(extension):
    return importlib.import_module(f"{extension.module}.core.acclaim")


@pytest.fixture
def files(tmp_path):
    (tmp_path / "tester.asf").write_text(ASF)
    (tmp_path / "tester_walk.amc").write_text(amc_text(12, seed=1))
    (tmp_path / "tester_run.amc").write_text(amc_text(7, seed=2))
    return tmp_path


def run_import(directory, names, **options):
    return bpy.ops.import_anim.motion_lds_acclaim(
        filepath=str(directory / names[0]), directory=str(directory),
        files=[{"name": name} for name in names], **options)


def assign(obj, action, action_io):
    obj.animation_data.action = action
    if bpy.app.version >= (4, 4, 0) and obj.animation_data.action_slot is None:
        obj.animation_data.action_slot = action.slots[0]
    assert action_io.fcurve_owner(obj) is not None


def blender_joints(obj, scene, frames):
    """(n_frames, n_bones, 3) heads and tails of the pose bones in world space, bone order of the armature."""
    names = [bone.name for bone in obj.data.bones]
    heads = np.empty((len(frames), len(names), 3))
    tails = np.empty_like(heads)
    world = obj.matrix_world
    for i, frame in enumerate(frames):
        scene.frame_set(frame)
        for j, name in enumerate(names):
            pose_bone = obj.pose.bones[name]
            heads[i, j] = world @ pose_bone.head
            tails[i, j] = world @ pose_bone.tail
    return names, heads, tails


def expected_joints(core_acclaim, directory, amc_name, scale, turn):
    skeleton = core_acclaim.parse_asf(directory / "tester.asf")
    motion = core_acclaim.parse_amc(directory / amc_name, skeleton)
    pose = core_acclaim.forward_kinematics(skeleton, motion, scale=scale)
    return skeleton.joint_names, pose.starts @ turn.T, pose.ends @ turn.T


def check_clip(obj, scene, core_acclaim, directory, amc_name, *, scale, turn, frame_start):
    joint_names, starts, ends = expected_joints(core_acclaim, directory, amc_name, scale, turn)
    frames = frame_start + np.arange(starts.shape[0])
    names, heads, tails = blender_joints(obj, scene, frames.tolist())
    order = [names.index(name) for name in joint_names]
    size = np.ptp(starts.reshape(-1, 3), axis=0).max()
    np.testing.assert_allclose(heads[:, order], starts, rtol=0, atol=1e-5 * size)
    np.testing.assert_allclose(tails[:, order[1:]], ends[:, 1:], rtol=0, atol=1e-5 * size)


def test_import_reproduces_forward_kinematics(empty_scene, importer, core_acclaim, action_io, files):
    scene = empty_scene
    result = run_import(files, ["tester.asf", "tester_walk.amc", "tester_run.amc"])
    assert result == {'FINISHED'}
    objects = [obj for obj in scene.objects if obj.type == 'ARMATURE']
    assert len(objects) == 1
    obj = objects[0]
    assert obj.name == "tester" and bpy.context.view_layer.objects.active == obj
    assert [bone.name for bone in obj.data.bones][:2] == ["root", "hip"]
    assert obj.pose.bones["shin"].rotation_mode == "XYZ"
    assert obj.pose.bones["chest"].rotation_mode == core_acclaim.armature_rest(
        core_acclaim.parse_asf(ASF)).skeleton.rotation_orders[4]
    actions = {action.name: action for action in bpy.data.actions}
    assert set(actions) == {"tester_walk", "tester_run"}
    assert obj.animation_data.action == actions["tester_walk"]
    assert not actions["tester_walk"].use_fake_user and actions["tester_run"].use_fake_user
    assert actions["tester_run"]["acclaim_amc"] == str(files / "tester_run.amc")
    metres = 0.0254 / 0.45
    turn = np.array(axis_conversion(from_forward='-Z', from_up='Y').to_3x3())
    check_clip(obj, scene, core_acclaim, files, "tester_walk.amc", scale=metres, turn=turn, frame_start=1)
    assign(obj, actions["tester_run"], action_io)
    check_clip(obj, scene, core_acclaim, files, "tester_run.amc", scale=metres, turn=turn, frame_start=1)
    # the 1-dof hand lies along an ASF axis: its dof is keyed in one channel, the others stay 0
    hand = [f for f in action_io.fcurve_owner(obj).fcurves if f.data_path == 'pose.bones["hand"].rotation_euler']
    assert len(hand) == 3
    assert sorted(max(abs(p.co[1]) for p in f.keyframe_points) > 1e-5 for f in hand) == [False, False, True]


def test_import_options(empty_scene, importer, core_acclaim, action_io, files):
    scene = empty_scene
    result = run_import(files, ["tester_walk.amc"], use_metres=False, global_scale=2.0, rotate_mode='ZXY',
                        frame_start=10, axis_forward='Y', axis_up='Z')
    assert result == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    assert {pose_bone.rotation_mode for pose_bone in obj.pose.bones} == {"ZXY"}
    assert [action.name for action in bpy.data.actions] == ["tester_walk"]
    check_clip(obj, scene, core_acclaim, files, "tester_walk.amc", scale=2.0, turn=np.eye(3), frame_start=10)


def test_fps_scale(empty_scene, importer, action_io, files):
    empty_scene.render.fps, empty_scene.render.fps_base = 30, 1.0
    assert run_import(files, ["tester.asf", "tester_run.amc"], use_fps_scale=True, amc_fps=120.0,
                      frame_start=5) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    fcurve = action_io.fcurve_owner(bpy.context.view_layer.objects.active).fcurves[0]
    times = np.array([p.co[0] for p in fcurve.keyframe_points])
    np.testing.assert_allclose(times, 5 + 0.25 * np.arange(7), atol=1e-5)
    assert obj.animation_data.action.name == "tester_run"


def test_skeleton_only(empty_scene, importer, files):
    assert run_import(files, ["tester.asf"]) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    assert len(obj.data.bones) == 8 and obj.animation_data is None
    assert not bpy.data.actions


def test_resolve_paths(importer, files):
    asf, amcs = importer.resolve_paths([str(files / "tester_walk.amc")])
    assert asf == str(files / "tester.asf") and amcs == [str(files / "tester_walk.amc")]
    with pytest.raises(ValueError, match="neither an .asf nor an .amc"):
        importer.resolve_paths([str(files / "x.bvh")])
    with pytest.raises(ValueError, match="2 .asf files"):
        importer.resolve_paths([str(files / "a.asf"), str(files / "b.asf")])


@pytest.mark.parametrize("name, text, words", [
    ("tester.asf", ASF.replace("    arm hand\n", "    arm hand foot\n"), "unknown bone 'foot'"),
    ("tester_walk.amc", amc_text(3, 0).replace("\nshin ", "\nshin 1 "), "'shin' has 2 values in frame 1"),
    ("tester_walk.amc", amc_text(3, 0).replace("\n2\n", "\n3\n", 1), "frame number 3 follows frame 1"),
    ("tester_walk.amc", None, "binary"),
])
def test_bad_files_cancel_and_leave_nothing(empty_scene, importer, files, name, text, words):
    path = files / name
    if text is None:
        path.write_bytes(b":FULLY-SPECIFIED\n1\nroot \x00\x00\x00")
    else:
        path.write_text(text)
    before = (len(bpy.data.objects), len(bpy.data.armatures), len(bpy.data.actions))
    # bpy.ops turns the operator's ERROR report (and its {'CANCELLED'}) into a RuntimeError
    with pytest.raises(RuntimeError, match=words):
        run_import(files, ["tester.asf", "tester_run.amc", "tester_walk.amc"])
    assert (len(bpy.data.objects), len(bpy.data.armatures), len(bpy.data.actions)) == before


def test_menu_entry(importer):
    assert importer.IMPORT_ANIM_OT_motion_lds_acclaim.is_registered
    assert importer.menu_func_import in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
