"""adapters.action_io of the installed extension against real Blender: BVH in, Motions out and back."""

import numpy as np
import pytest

import bpy

N_FRAMES = 40
# (name, parent, offset, BVH rotation channels) -> Blender rotation mode of the imported pose bone.
JOINTS = (
    ("Hips", None, (0.0, 0.0, 0.0), "Zrotation Xrotation Yrotation"),
    ("Spine", "Hips", (0.0, 10.0, 0.0), "Zrotation Yrotation Xrotation"),
    ("Head", "Spine", (0.0, 10.0, 0.0), "Xrotation Yrotation Zrotation"),
    ("LeftLeg", "Hips", (3.0, -2.0, 0.0), "Yrotation Xrotation Zrotation"),
    ("LeftShin", "LeftLeg", (0.0, -9.0, 0.0), "Zrotation Xrotation Yrotation"),
    ("RightLeg", "Hips", (-3.0, -2.0, 0.0), "Xrotation Zrotation Yrotation"),
)
BONES = tuple(joint[0] for joint in JOINTS)


def bvh_text(n_frames=N_FRAMES):
    """A small branching skeleton with smooth, large rotations in several channel orders."""
    lines = ["HIERARCHY"]

    def joint(index, depth):
        name, _, offset, channels = JOINTS[index]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if index == 0 else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        position = "Xposition Yposition Zposition " if index == 0 else ""
        lines.append(f"{pad}  CHANNELS {6 if index == 0 else 3} {position}{channels}")
        children = [i for i, j in enumerate(JOINTS) if j[1] == name]
        for child in children:
            joint(child, depth + 1)
        if not children:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0.000000 3.000000 0.000000",
                          f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    t = np.arange(n_frames)[:, None]
    columns = 3 + 3 * len(JOINTS)
    phase = np.arange(columns)[None, :]
    values = 40.0 * np.sin(2 * np.pi * t / 25.0 + 0.7 * phase) + 5.0 * phase % 17
    values[:, :3] = np.hstack([0.5 * t, 90.0 + 2.0 * np.sin(t / 4.0), -0.3 * t])
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.033333"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


@pytest.fixture
def armature(empty_scene, tmp_path):
    path = tmp_path / "clip.bvh"
    path.write_text(bvh_text())
    assert bpy.ops.import_anim.bvh(filepath=str(path)) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    assert obj.type == 'ARMATURE'
    return obj


def fcurve_map(action_io, obj):
    return {(f.data_path, f.array_index): f for f in action_io.fcurve_owner(obj).fcurves}


def keys(fcurve):
    flat = np.empty(2 * len(fcurve.keyframe_points), dtype=np.float32)
    fcurve.keyframe_points.foreach_get("co", flat)
    return flat.reshape(-1, 2)


def snapshot(action_io, obj):
    """Every stored key attribute of every F-Curve, as raw buffers."""
    out = {}
    for key, fcurve in sorted(fcurve_map(action_io, obj).items()):
        points = fcurve.keyframe_points
        for attribute, size, dtype in (("co", 2, np.float32), ("handle_left", 2, np.float32),
                                       ("handle_right", 2, np.float32), ("interpolation", 1, np.int32)):
            buffer = np.empty(size * len(points), dtype=dtype)
            points.foreach_get(attribute, buffer)
            out[key + (attribute,)] = buffer.tobytes()
    return out


def duplicate(obj, name):
    copy = obj.copy()
    copy.name = name
    bpy.context.scene.collection.objects.link(copy)
    return copy


def path(bone, prop):
    return f'pose.bones["{bone}"].{prop}'


def test_read_motion_gives_channels_and_the_fcurve_keys(action_io, armature):
    motion = action_io.read_motion(armature)
    skeleton = motion.skeleton
    assert skeleton.bone_names == tuple(bone.name for bone in armature.pose.bones)  # already parents first
    assert set(skeleton.bone_names) == set(BONES)
    parents = {joint[0]: joint[1] for joint in JOINTS}
    for name, parent in zip(skeleton.bone_names, skeleton.parents):
        assert parents[name] == (None if parent < 0 else skeleton.bone_names[parent])
    # Blender's importer names the pose bone's mode after the channel letters ("Zrotation Xrotation
    # Yrotation" -> 'ZXY') and re-expresses the rotations in that mode about the bone's rest axes.
    bvh_orders = {name: "".join(word[0] for word in channels.split()) for name, _, _, channels in JOINTS}
    assert skeleton.rotation_orders == tuple(bvh_orders[name] for name in skeleton.bone_names)
    assert skeleton.rotation_orders == tuple(armature.pose.bones[b].rotation_mode for b in skeleton.bone_names)
    rest = np.array([np.array(armature.data.bones[b].matrix_local) for b in skeleton.bone_names])
    np.testing.assert_allclose(skeleton.rest_matrices, rest, atol=1e-6)
    expected = [("Hips", "location", i) for i in range(3)]
    expected += [(bone, "rotation_euler", i) for bone in skeleton.bone_names for i in range(3)]
    assert [(c.bone, c.property, c.index) for c in motion.channels] == expected
    assert (motion.n_frames, motion.frame_start) == (N_FRAMES, 1)
    assert motion.fps == pytest.approx(bpy.context.scene.render.fps / bpy.context.scene.render.fps_base)
    assert motion.metadata["sampled_fcurves"] == 0
    curves = fcurve_map(action_io, armature)
    for column, channel in enumerate(motion.channels):
        frames_values = keys(curves[(path(channel.bone, channel.property), channel.index)])
        np.testing.assert_array_equal(frames_values[:, 0], np.arange(1, N_FRAMES + 1))
        np.testing.assert_array_equal(motion.values[:, column], frames_values[:, 1].astype(np.float64))
    assert action_io.channel_count(armature) == motion.n_channels


def test_frame_range_and_name_options(action_io, armature):
    motion = action_io.read_motion(armature, frame_range=(5, 14), name="part")
    full = action_io.read_motion(armature)
    assert (motion.name, motion.n_frames, motion.frame_start) == ("part", 10, 5)
    np.testing.assert_array_equal(motion.values, full.values[4:14])
    moved = action_io.read_motion(armature, location_bones=("Hips", "Spine"))
    assert [c.bone for c in moved.channels if c.property == "location"] == ["Hips"] * 3 + ["Spine"] * 3


def test_write_action_round_trip_leaves_the_original_untouched(action_io, armature):
    original_action = armature.animation_data.action
    before = snapshot(action_io, armature)
    motion = action_io.read_motion(armature)
    copy = duplicate(armature, "copy")
    action = action_io.write_action(copy, motion.with_values(motion.values * 0.5), action_name="half", tag="t1")
    assert action is not original_action and action.name == "half"
    assert copy.animation_data.action == action and armature.animation_data.action == original_action
    assert action[action_io.OWNER_PROPERTY] == "t1" and not action.use_fake_user
    again = action_io.read_motion(copy)
    assert again.channels == motion.channels
    np.testing.assert_allclose(again.values, motion.values * 0.5, atol=1e-6)
    assert snapshot(action_io, armature) == before
    curves = action_io.fcurve_owner(copy).fcurves
    assert {f.group.name for f in curves} == set(BONES)
    linear = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value
    interpolation = np.empty(N_FRAMES, dtype=np.int32)
    curves[0].keyframe_points.foreach_get("interpolation", interpolation)
    assert (interpolation == linear).all()
    exact = action_io.write_action(duplicate(armature, "exact"), motion, action_name="exact")
    assert exact.name == "exact"
    np.testing.assert_allclose(action_io.read_motion(bpy.data.objects["exact"]).values, motion.values, atol=1e-6)


def test_sparse_keys_are_sampled_with_evaluate(action_io, armature):
    armature.animation_data.action = None
    bone = armature.pose.bones["Spine"]
    for frame, angle in ((1, 0.0), (11, 1.0), (30, -0.5)):
        bone.rotation_euler = (angle, 0.5 * angle, 0.0)
        bone.keyframe_insert("rotation_euler", frame=frame)
    motion = action_io.read_motion(armature)
    assert (motion.frame_start, motion.n_frames) == (1, 30)
    assert motion.metadata["sampled_fcurves"] == 3
    curves = fcurve_map(action_io, armature)
    columns = motion.channel_indices([c for c in motion.channels if c.bone == "Spine"])
    for index, column in enumerate(columns):
        fcurve = curves[(path("Spine", "rotation_euler"), index)]
        expected = [fcurve.evaluate(frame) for frame in range(1, 31)]
        np.testing.assert_allclose(motion.values[:, column], expected, atol=1e-7)
    assert 0.0 < motion.values[5, columns[0]] < 1.0  # between keys: interpolated, not a key value
    hips = motion.channel_indices([c for c in motion.channels if c.bone == "Hips"])
    np.testing.assert_array_equal(motion.values[:, hips], 0.0)  # no curves: rest pose


@pytest.mark.parametrize("mode", ["QUATERNION", "AXIS_ANGLE"])
def test_quaternion_and_axis_angle_bones_round_trip(action_io, armature, mode, core):
    kinematics = __import__(action_io.__package__.rpartition(".")[0] + ".core.kinematics", fromlist=["x"])
    armature.animation_data.action = None
    bone = armature.pose.bones["Spine"]
    bone.rotation_mode = mode
    frames = np.arange(1, N_FRAMES + 1)
    # A turn of 300 degrees about a tilted axis: principal Euler angles would jump.
    axis = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    angles = np.radians(300.0) * (frames - 1) / (N_FRAMES - 1)
    quaternions = np.column_stack([np.cos(angles / 2), np.sin(angles / 2)[:, None] * axis])
    prop = "rotation_quaternion" if mode == "QUATERNION" else "rotation_axis_angle"
    for frame, q, angle in zip(frames, quaternions, angles):
        if mode == "QUATERNION":
            bone.rotation_quaternion = q
        else:
            bone.rotation_axis_angle = (angle, *axis)
        bone.keyframe_insert(prop, frame=int(frame))
    motion = action_io.read_motion(armature)
    assert motion.metadata["rotation_modes"]["Spine"] == mode
    assert motion.skeleton.rotation_orders[1] == "XYZ"
    spine = motion.channel_indices([c for c in motion.channels if c.bone == "Spine"])
    euler = motion.values[:, spine]
    assert np.abs(np.diff(euler, axis=0)).max() < 0.5  # continuous over time
    expected = core.rotations.quaternion_to_matrix(quaternions)
    np.testing.assert_allclose(kinematics.euler_to_matrix(euler, "XYZ"), expected, atol=1e-5)

    copy = duplicate(armature, "copy")
    action_io.write_action(copy, motion, action_name="back")
    curves = fcurve_map(action_io, copy)
    assert (path("Spine", "rotation_euler"), 0) not in curves
    written = np.column_stack([keys(curves[(path("Spine", prop), i)])[:, 1] for i in range(4)])
    written_q = written if mode == "QUATERNION" else core.rotations.axis_angle_to_quaternion(written)
    np.testing.assert_allclose(core.rotations.quaternion_to_matrix(written_q), expected, atol=1e-5)
    if mode == "QUATERNION":
        assert (np.einsum("ij,ij->i", written[1:], written[:-1]) > 0).all()  # no sign flips
    np.testing.assert_allclose(action_io.read_motion(copy).values, motion.values, atol=1e-5)


def test_key_custom_property_animates_in_the_same_action(action_io, armature):
    motion = action_io.read_motion(armature)
    copy = duplicate(armature, "copy")
    action = action_io.write_action(copy, motion, action_name="rmse")
    values = np.linspace(0.0, 3.0, N_FRAMES) ** 2
    action_io.key_custom_property(copy, "motion_lds_rmse_deg", values + 1.0, motion.frame_start)
    fcurve = action_io.key_custom_property(copy, "motion_lds_rmse_deg", values, motion.frame_start)
    assert copy.animation_data.action == action
    same = [f for f in action_io.fcurve_owner(copy).fcurves if f.data_path == '["motion_lds_rmse_deg"]']
    assert same == [fcurve] and fcurve.group.name == "Motion LDS"
    np.testing.assert_allclose([fcurve.evaluate(f) for f in range(1, N_FRAMES + 1)], values, rtol=1e-6)
    assert "motion_lds_rmse_deg" in copy.keys()
    bpy.context.scene.frame_set(7)
    assert copy["motion_lds_rmse_deg"] == pytest.approx(values[6], rel=1e-6)
    with pytest.raises(ValueError, match="not created by Motion LDS"):
        action_io.key_custom_property(armature, "motion_lds_rmse_deg", values, 1)


def test_errors_name_the_object(action_io, armature):
    motion = action_io.read_motion(armature)
    mesh = bpy.data.objects.new("JustAMesh", bpy.data.meshes.new("mesh"))
    with pytest.raises(ValueError, match="JustAMesh"):
        action_io.read_motion(mesh)
    with pytest.raises(ValueError, match="JustAMesh"):
        action_io.write_action(mesh, motion, action_name="x")
    bare = bpy.data.objects.new("BareRig", bpy.data.armatures.new("rig"))
    with pytest.raises(ValueError, match="BareRig"):
        action_io.read_motion(bare)
    with pytest.raises(ValueError, match="armature 'BareRig'"):
        action_io.write_action(bare, motion, action_name="x")
    bpy.context.scene.collection.objects.link(bare)
    bpy.context.view_layer.update()
    with pytest.raises(ValueError, match="armature 'BareRig' does not have"):
        action_io.write_action(bare, motion, action_name="x")
    armature.animation_data.action = None
    with pytest.raises(ValueError, match=f"armature '{armature.name}' has no action"):
        action_io.read_motion(armature)
    assert action_io.channel_count(armature) == 0
    armature["unrelated"] = 0.0
    armature.keyframe_insert('["unrelated"]', frame=1)
    with pytest.raises(ValueError, match=f"animates none of the bones of armature '{armature.name}'"):
        action_io.read_motion(armature)


def test_euler_helpers_agree_with_blender(action_io, core):
    from mathutils import Euler, Quaternion

    kinematics = __import__(action_io.__package__.rpartition(".")[0] + ".core.kinematics", fromlist=["x"])
    rng = np.random.default_rng(3)
    angles = rng.uniform(-np.pi, np.pi, (20, 3))
    for order in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        blender = np.array([np.array(Euler(a, order).to_matrix()) for a in angles])
        np.testing.assert_allclose(kinematics.euler_to_matrix(angles, order), blender, atol=1e-6)
        quaternions = core.rotations.matrix_to_quaternion(blender)
        reference = np.array([np.array(Euler(a, order).to_quaternion()) for a in angles])
        np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", quaternions, reference)), 1.0, atol=1e-6)
        # A smooth path whose middle angle passes pi/2: principal angles jump, continuous ones do not.
        path = np.zeros((50, 3))
        first, middle, last = ("XYZ".index(axis) for axis in order)
        path[:, first] = np.linspace(-0.5, 2.5, 50)
        path[:, middle] = np.linspace(1.0, 2.2, 50)
        path[:, last] = np.linspace(0.3, -3.5, 50)
        principal = kinematics.matrix_to_euler(kinematics.euler_to_matrix(path, order), order)
        assert np.abs(np.diff(principal, axis=0)).max() > 1.0
        smooth = kinematics.continuous_euler(principal, order)
        np.testing.assert_allclose(kinematics.euler_to_matrix(smooth, order),
                                   kinematics.euler_to_matrix(path, order), atol=1e-9)
        assert np.abs(np.diff(smooth, axis=0)).max() < 0.2
    q = np.array(Quaternion((0.3, -0.2, 0.9, 0.1)).normalized())
    np.testing.assert_allclose(core.rotations.quaternion_to_matrix(q), np.array(Quaternion(q).to_matrix()), atol=1e-6)


@pytest.mark.parametrize("mode", [None, 'QUATERNION'])
def test_core_forward_kinematics_matches_blender_pose_bones(action_io, armature, core, mode):
    """Pose distance rests on this: core FK of read_motion's channels and the bones' rest
    matrices puts every bone head where Blender's own pose evaluation does."""
    if mode is not None:  # a bone Blender animates by quaternions: read_motion converts to Euler
        bone = armature.pose.bones["Spine"]
        bone.rotation_mode = mode
        curves = action_io.fcurve_owner(armature).fcurves
        for fcurve in [f for f in curves if f.data_path == 'pose.bones["Spine"].rotation_euler']:
            curves.remove(fcurve)
        for frame in (1, 15, 30):
            bone.rotation_quaternion = (np.cos(0.02 * frame), np.sin(0.02 * frame), 0.3, -0.2)
            bone.rotation_quaternion.normalize()
            bone.keyframe_insert("rotation_quaternion", frame=frame)
    motion = action_io.read_motion(armature)
    heads = core.kinematics.joint_positions(motion)
    names = motion.skeleton.bone_names
    scene = bpy.context.scene
    size = np.ptp(heads.reshape(-1, 3), axis=0).max()
    for frame in (1, 7, 20, N_FRAMES - 1):
        scene.frame_set(motion.frame_start + frame)
        blender = np.array([armature.pose.bones[name].head for name in names])
        np.testing.assert_allclose(heads[frame], blender, atol=1e-5 * size)
