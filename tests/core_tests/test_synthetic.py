"""core.synthetic: deterministic sample groups with plausible, varied, periodic / non-periodic motion."""

import os

import numpy as np
import pytest

from core import synthetic
from core.bvh import read_bvh
from core.kinematics import joint_positions
from core.motion import Channel, check_group

FEET = ("lFoot", "rFoot", "lToe", "rToe")
HIP_FLEXION = Channel("lThigh", "rotation_euler", 0)


def _autocorrelation(x):
    """Biased normalised autocorrelation r[lag], r[0] = 1."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    full = np.correlate(x, x, mode="full")[x.size - 1:]
    return full / full[0]


def _local_maxima(r):
    return np.flatnonzero((r[1:-1] > r[:-2]) & (r[1:-1] >= r[2:])) + 1


def _positions(motion):
    """Heads (n_frames, n_bones, 3) by the core's forward kinematics."""
    return joint_positions(motion)


@pytest.fixture(scope="module")
def groups():
    return {action: synthetic.make_group(action, 4, seed=7) for action in synthetic.ACTIONS}


def test_skeleton_layout_and_units():
    skeleton = synthetic.make_skeleton()
    assert 28 <= skeleton.n_bones <= 32
    for name in ("hip", "abdomen", "chest", "neck", "head", "lCollar", "lShldr", "lForeArm", "lHand", "lThumb1",
                 "rIndex1", "lButtock", "lThigh", "lShin", "lFoot", "rToe"):
        skeleton.bone_index(name)
    heads = skeleton.rest_matrices[:, :3, 3]
    assert heads[skeleton.bone_index("hip"), 1] == pytest.approx(90.0)
    assert heads[skeleton.bone_index("lFoot"), 1] == pytest.approx(6.0)
    assert heads[:, 1].min() == pytest.approx(2.0)  # toe joints; nothing below the floor
    assert 150 < heads[skeleton.bone_index("head"), 1] + 20 < 185
    assert heads[skeleton.bone_index("lShldr"), 0] > 0 > heads[skeleton.bone_index("rShldr"), 0]  # left on +X
    np.testing.assert_array_equal(skeleton.rest_matrices[:, :3, :3],
                                  np.broadcast_to(np.eye(3), (skeleton.n_bones, 3, 3)))
    assert skeleton.rotation_orders[0] == "XYZ" and set(skeleton.rotation_orders[1:]) == {"YXZ"}


def test_skeleton_proportions():
    tall = synthetic.make_skeleton(1.1)
    np.testing.assert_allclose(tall.rest_matrices[:, :3, 3], 1.1 * synthetic.make_skeleton().rest_matrices[:, :3, 3])
    long_shins = synthetic.make_skeleton({"shin": 1.1}, rotation_order="ZXY")
    assert long_shins.rest_matrices[0, 1, 3] == pytest.approx(94.0)
    assert set(long_shins.rotation_orders[1:]) == {"ZXY"}
    with pytest.raises(ValueError, match="unknown body segment"):
        synthetic.make_skeleton({"tail": 1.0})
    with pytest.raises(ValueError, match="must be a positive number"):
        synthetic.make_skeleton({"thigh": -1.0})


def test_deterministic_for_a_seed():
    first = synthetic.make_group("push", 3, seed=11)
    again = synthetic.make_group("push", 3, seed=11)
    other = synthetic.make_group("push", 3, seed=12)
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a.values, b.values)
        np.testing.assert_array_equal(a.skeleton.rest_matrices, b.skeleton.rest_matrices)
    assert any(a.n_frames != c.n_frames or not np.array_equal(a.values, c.values) for a, c in zip(first, other))
    # Members do not depend on the group size.
    np.testing.assert_array_equal(synthetic.make_group("push", 1, seed=11)[0].values, first[0].values)


@pytest.mark.parametrize("action", synthetic.ACTIONS)
def test_group_members_differ_but_share_channels(groups, action):
    group = groups[action]
    check_group(group, minimum=4)
    assert [m.name for m in group] == [f"{action}_performer{k}" for k in range(1, 5)]
    lengths = [m.n_frames for m in group]
    assert len(set(lengths)) == 4 and all(150 <= n <= 260 for n in lengths)
    hip_heights = [m.skeleton.rest_matrices[0, 1, 3] for m in group]
    assert len(set(np.round(hip_heights, 6))) == 4
    assert max(hip_heights) / min(hip_heights) > 1.03
    shins = [np.linalg.norm(m.skeleton.rest_matrices[m.skeleton.bone_index("lFoot"), :3, 3]
                            - m.skeleton.rest_matrices[m.skeleton.bone_index("lShin"), :3, 3]) for m in group]
    assert 0.8 < min(shins) / 40.0 and max(shins) / 40.0 < 1.2
    first = group[0]
    assert first.channels[:3] == tuple(Channel("hip", "location", i) for i in range(3))
    assert first.n_channels == 3 + 3 * first.skeleton.n_bones
    assert all(m.fps == 30.0 for m in group)


def test_constant_and_moving_channels(groups):
    walk = groups["walk"][0]
    spread = np.ptp(walk.values, axis=0)
    constant = {walk.channels[i].bone for i in np.flatnonzero(spread == 0)}
    assert constant == set(synthetic.CONSTANT_BONES)
    assert np.all(spread[[walk.channels.index(Channel(b, "rotation_euler", 0)) for b in ("lThigh", "rShin")]]
                  > np.radians(30))
    assert np.abs(np.degrees(walk.values[:, 3:])).max() < 180


def test_walk_is_periodic_at_the_set_cycle(groups):
    for motion in groups["walk"]:
        cycle = motion.metadata["gait_cycle_frames"]
        assert motion.metadata["step_frames"] == pytest.approx(cycle / 2)
        r = _autocorrelation(motion.values[:, motion.channel_indices([HIP_FLEXION])[0]])
        peaks = [lag for lag in _local_maxima(r) if r[lag] > 0.3]
        assert peaks and abs(peaks[0] - cycle) <= 0.1 * cycle, (motion.name, peaks[:3], cycle)
        assert r[peaks[0]] > 0.7
        assert r[int(round(cycle / 2))] < -0.5  # the legs are half a cycle apart, so is each leg's own swing


def test_right_leg_is_half_a_cycle_behind(groups):
    motion = groups["walk"][0]
    left, right = (motion.values[:, motion.channel_indices([Channel(b, "rotation_euler", 0)])[0]]
                   for b in ("lThigh", "rThigh"))
    assert np.corrcoef(left, right)[0, 1] < -0.8
    arm = motion.values[:, motion.channel_indices([Channel("lShldr", "rotation_euler", 0)])[0]]
    assert np.corrcoef(left, arm)[0, 1] < -0.8  # -X is forward for both: the left arm swings against the left leg


@pytest.mark.parametrize("action", ("push", "lift"))
def test_non_periodic_actions_have_no_repeat(groups, action):
    for motion in groups[action]:
        # (not the stepping leg nor the elbow: they move twice, out and back)
        for channel in (HIP_FLEXION, Channel("lShldr", "rotation_euler", 0), Channel("abdomen", "rotation_euler", 0),
                        Channel("hip", "location", 2)):
            r = _autocorrelation(motion.values[:, motion.channel_indices([channel])[0]])
            assert all(r[lag] < 0.3 for lag in _local_maxima(r)), (motion.name, str(channel))
        # Still at the start and the end (bell-shaped profiles).
        rotations = np.degrees(motion.values[:, 3:])
        assert np.abs(rotations[1] - rotations[0]).max() < 0.5
        assert np.abs(rotations[-1] - rotations[-2]).max() < 0.5


@pytest.mark.parametrize("action", synthetic.ACTIONS)
def test_feet_stay_on_the_floor(groups, action):
    for motion in groups[action]:
        positions = _positions(motion)
        names = motion.skeleton.bone_names
        feet = positions[:, [names.index(b) for b in FEET], 1]
        assert feet.min() >= -2.0, motion.name
        assert feet.min(axis=1).max() < 8.0, motion.name  # some foot joint near the floor in every frame
        standing = motion.skeleton.rest_matrices[0, 1, 3]
        hip = positions[:, 0]
        if action == "walk":
            assert 0.95 * standing < hip[:, 1].mean() < 1.02 * standing
            assert 75 < hip[:, 1].mean() < 105
            assert 0.3 < np.ptp(hip[:, 1]) < 8.0  # vertical bobbing [cm]
            speed = (hip[-1, 2] - hip[0, 2]) / (motion.n_frames - 1) * motion.fps / 100.0  # [m/s]
            assert 0.6 < speed < 2.0, motion.name
            assert np.abs(hip[:, 0]).max() < 30
        else:
            assert abs(hip[-1, 2] - hip[0, 2]) < 5.0  # back where it started
        if action == "push":
            assert 15 < np.ptp(hip[:, 2]) < 50
            hands = positions[:, [names.index("lHand"), names.index("rHand")]]
            assert (hands[:, :, 2] - hip[:, None, 2]).max() > 35  # arms reach forward
        if action == "lift":
            assert standing - hip[:, 1].min() > 10  # squats down


def test_write_sample_group_round_trips(tmp_path):
    paths = synthetic.write_sample_group(tmp_path / "samples", actions=("walk", "lift"), n_performers=2,
                                         n_frames=(40, 60), fps=60, seed=3)
    names = [os.path.basename(p) for p in paths]
    assert names == ["walk_performer1.bvh", "walk_performer2.bvh", "lift_performer1.bvh", "lift_performer2.bvh"]
    expected = synthetic.make_group("lift", 2, n_frames=(40, 60), fps=60, seed=3)
    for path, motion in zip(paths[2:], expected):
        back = read_bvh(path)
        assert back.channels == motion.channels and back.fps == 60.0 and back.n_frames == motion.n_frames
        assert back.skeleton.bone_names == motion.skeleton.bone_names
        np.testing.assert_allclose(back.skeleton.rest_matrices, motion.skeleton.rest_matrices, atol=1e-7)
        np.testing.assert_allclose(back.values[:, :3], motion.values[:, :3], atol=1e-6)
        np.testing.assert_allclose(np.degrees(back.values[:, 3:]), np.degrees(motion.values[:, 3:]), atol=1e-6)
        assert back.metadata["end_sites"].keys() == motion.metadata["end_sites"].keys()


def test_walk_at_60_fps():
    for motion in synthetic.make_group("walk", 2, fps=60, seed=7):
        assert motion.fps == 60.0 and 300 <= motion.n_frames <= 520
        cycle = motion.metadata["gait_cycle_frames"]
        assert 55 < cycle < 77
        r = _autocorrelation(motion.values[:, motion.channel_indices([HIP_FLEXION])[0]])
        assert r[int(round(cycle))] > 0.7 and r[int(round(cycle / 2))] < -0.5


def test_fixed_length_and_bad_arguments():
    assert {m.n_frames for m in synthetic.make_group("walk", 2, n_frames=90)} == {90}
    with pytest.raises(ValueError, match="unknown action 'run'"):
        synthetic.make_group("run")
    with pytest.raises(ValueError, match="fps must be positive"):
        synthetic.make_group("walk", fps=0)
    with pytest.raises(ValueError, match="n_frames"):
        synthetic.make_group("walk", n_frames=1)
    with pytest.raises(ValueError, match="n_performers"):
        synthetic.make_group("walk", 0)
    with pytest.raises(ValueError, match="unknown action"):
        synthetic.write_sample_group("/nonexistent-never-created", actions=("jump",))
