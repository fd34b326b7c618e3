"""Rotations through gimbal lock in real Blender: the demo's push group through Blender's BVH importer.

Blender's importer expresses the BVH rotations in each bone's rest frame (the forearm's order
becomes ZXY, X in the middle) and keeps each frame's Euler triple compatible with the previous
one; where the elbow flexes past -90 deg about X some performers end on the other Euler branch
(-170, 180, -180) and others on (-10, 0, 0): the same pose. Inputs, averages and errors must
not depend on that; written-back actions must not jump between branches.
"""

import numpy as np
import pytest

import bpy

ELBOW = "lForeArm"
REST_DEG = (-10.0, 0.0, 0.0)  # the push ends with the elbow at rest, X = -10 deg


@pytest.fixture(scope="module")
def push_group(extension, core, action_io, tmp_path_factory):
    """The four push performers imported with ``bpy.ops.import_anim.bvh``, read back as Motions."""
    bpy.ops.wm.read_homefile(use_empty=True)
    folder = tmp_path_factory.mktemp("push")
    motions = []
    for path in core.synthetic.write_sample_group(folder, actions=("push",), n_performers=4):
        assert bpy.ops.import_anim.bvh(filepath=path) == {'FINISHED'}
        obj = bpy.context.view_layer.objects.active
        motions.append(action_io.read_motion(obj, name=obj.name))
    yield tuple(motions)
    bpy.ops.wm.read_homefile(use_empty=True)


def elbow_columns(motion):
    return [i for i, c in enumerate(motion.channels) if c.bone == ELBOW and c.property == "rotation_euler"]


def elbow_order(motion):
    return motion.skeleton.rotation_orders[motion.skeleton.bone_index(ELBOW)]


def angle_from_rest_deg(core, degrees, motion):
    """(n_frames,) geodesic angle [deg] of (n_frames, n_channels) Euler values [deg] from the elbow's rest."""
    order = elbow_order(motion)
    q = core.rotations.euler_to_quaternion(np.deg2rad(degrees[:, elbow_columns(motion)]), order)
    rest = core.rotations.euler_to_quaternion(np.deg2rad(REST_DEG), order)
    return np.rad2deg(core.rotations.geodesic_angle(q, rest))


def test_the_importer_leaves_performers_on_both_branches(push_group):
    """The premise: the same end pose on two Euler branches, and a jump at the lock."""
    end = np.array([np.rad2deg(m.values[-1, elbow_columns(m)]) for m in push_group])
    assert elbow_order(push_group[0])[1] == "X"
    other_branch = np.abs(end[:, 1]) > 90.0
    assert other_branch.any() and not other_branch.all(), end
    steps = max(np.abs(np.diff(m.values[:, elbow_columns(m)], axis=0)).max() for m in push_group)
    assert np.rad2deg(steps) > 45.0


def test_average_median_and_dba_return_to_rest_for_every_target(push_group, core):
    alignment = core.signals.GroupAlignment(push_group)
    for target, motion in enumerate(push_group):
        own = np.rad2deg(motion.unwrapped().values[-5:, elbow_columns(motion)])
        for kind in ("median", "average", "dba"):
            u = alignment.input_for(kind, target)
            assert angle_from_rest_deg(core, u, motion)[-5:].max() < 6.0, (kind, motion.name)
            assert np.abs(u[-5:, elbow_columns(motion)] - own).max() < 15.0, (kind, motion.name)  # target's branch
    euler_average = core.signals.GroupAlignment(push_group, features="standard").input_for("average", 2)
    assert angle_from_rest_deg(core, euler_average, push_group[2])[-5:].max() > 30.0  # what was fixed


def other_branch(core, motion, bone, frames):
    """``motion`` with ``bone`` on the other Euler solution (and a whole turn) over ``frames``."""
    columns = [i for i, c in enumerate(motion.channels) if c.bone == bone and c.property == "rotation_euler"]
    order = motion.skeleton.rotation_orders[motion.skeleton.bone_index(bone)]
    first, middle, last = ("XYZ".index(axis) for axis in order)
    values = motion.values.copy()
    angles = values[frames][:, columns]
    angles[:, first] += np.pi
    angles[:, middle] = np.pi - angles[:, middle]
    angles[:, last] -= 3 * np.pi
    values[np.ix_(frames, columns)] = angles
    return motion.with_values(values)


def test_equivalent_euler_triples_give_equal_inputs_and_geodesic_errors(push_group, core):
    frames = np.arange(20, push_group[0].n_frames)
    flipped = (other_branch(core, push_group[0], ELBOW, frames),) + push_group[1:]
    plain, other = core.signals.GroupAlignment(push_group), core.signals.GroupAlignment(flipped)
    for kind in ("median", "average"):
        for target in (1, 2, 3):
            np.testing.assert_allclose(other.input_for(kind, target), plain.input_for(kind, target), atol=1e-6)
    # one reconstruction scored against the clip on either branch: the same geodesic error
    result = core.experiment.run(push_group[:3], inputs=("median",), representation="rotation_vector",
                                 blocks="none", order=6)
    reconstruction = result.get(push_group[0].name, "median").reconstruction
    np.testing.assert_allclose(core.metrics.geodesic_rmse_per_frame(flipped[0], reconstruction),
                               core.metrics.geodesic_rmse_per_frame(push_group[0], reconstruction), atol=1e-9)
    euler = core.metrics.rotation_rmse_per_frame(flipped[0], reconstruction)
    assert euler[frames].min() > euler[:20].max() + 10.0  # the paper's Euler RMSE counts the other branch
    np.testing.assert_allclose(core.metrics.geodesic_rmse_per_frame(push_group[0], flipped[0]), 0.0, atol=1e-6)


def test_written_actions_keep_rotation_modes_and_stay_on_one_branch(push_group, core, action_io):
    source = bpy.data.objects[push_group[2].name]
    frames = np.arange(40, 60)
    jumping = other_branch(core, push_group[2], ELBOW, frames)  # a branch flip there and back
    copy = source.copy()
    copy.name = "written"
    bpy.context.scene.collection.objects.link(copy)
    copy.pose.bones["lHand"].rotation_mode = 'QUATERNION'
    action_io.write_action(copy, jumping, action_name="written")
    assert copy.pose.bones[ELBOW].rotation_mode == source.pose.bones[ELBOW].rotation_mode
    assert copy.pose.bones["lHand"].rotation_mode == 'QUATERNION'
    written = action_io.read_motion(copy, name="written")
    columns = elbow_columns(written)
    steps = np.rad2deg(np.abs(np.diff(written.values[:, columns], axis=0)))
    original_steps = np.rad2deg(np.abs(np.diff(push_group[2].values[:, columns], axis=0)))
    assert steps.max() <= original_steps.max() + 1e-3  # no jump beyond the importer's own (the lock)
    assert np.rad2deg(np.abs(np.diff(jumping.values[:, columns], axis=0))).max() > 170.0
    order = elbow_order(written)
    same = core.rotations.geodesic_angle(core.rotations.euler_to_quaternion(written.values[:, columns], order),
                                         core.rotations.euler_to_quaternion(jumping.values[:, columns], order))
    assert np.rad2deg(same).max() < 1e-3
    # frame by frame the written triple is the equivalent one nearest the previous frame
    matrices = core.kinematics.euler_to_matrix(written.values[1:, columns], order)
    nearest = core.rotations.euler_nearest(matrices, written.values[:-1, columns], order)
    np.testing.assert_allclose(nearest, written.values[1:, columns], atol=1e-4)
