"""Input signals: medoid choice, warps, averages, normalisation, sine fitting and bad input."""

import numpy as np
import pytest

from core import dtw, signals
from core.kinematics import pose_distance as fk_pose_distance
from core.motion import Channel, Motion, Skeleton

CHANNELS = tuple([Channel("hip", "location", i) for i in range(3)]
                 + [Channel(bone, "rotation_euler", i) for bone in ("hip", "knee") for i in range(3)])
ROOT_COLUMNS = [0, 1, 2, 3, 4, 5]


def skeleton():
    rest = np.tile(np.eye(4), (2, 1, 1))
    rest[1, :3, 3] = [0.0, 0.0, -1.0]
    return Skeleton(("hip", "knee"), np.array([-1, 0]), rest, ("XYZ", "XYZ"))


def base_values(n_frames=60):
    """(n, 9) a smooth, non-repeating pose trajectory (locations [units], rotations [rad])."""
    t = np.linspace(0.0, 1.0, n_frames)
    return np.column_stack([t, 0.2 * np.sin(3 * t), 1.0 + 0.1 * t ** 2,
                            0.3 * t, 0.2 * np.sin(4 * t), -0.1 * t,
                            0.8 * np.sin(2.5 * t), 0.4 * t ** 2, 0.5 * np.cos(3 * t)])


def clip(name, values):
    return Motion(name, values, CHANNELS, skeleton=skeleton())


def in_input_units(values):
    out = np.array(values, dtype=float)
    out[:, 3:] = np.rad2deg(out[:, 3:])
    return out


def offset_group():
    """Five clips: the base pattern shifted by constant offsets; the unshifted one (index 2) is the medoid."""
    offsets = (0.5, -0.7, 0.0, 1.5, -1.8)
    return tuple(clip(f"take{i}", base_values() + 0.1 * offset) for i, offset in enumerate(offsets))


def test_median_picks_the_medoid_of_a_constructed_group():
    group = offset_group()
    alignment = signals.GroupAlignment(group)
    assert alignment.medoid == 2
    np.testing.assert_allclose(signals.median(group, 2), in_input_units(group[2].values), atol=1e-9)


def test_warping_onto_a_time_warped_copy_recovers_the_target():
    base = base_values(50)
    index = np.sort(np.concatenate([np.arange(50), [5, 5, 17, 30, 30, 30, 44]]))  # slowed in places
    group = (clip("fast", base + 0.06), clip("base", base), clip("slow", base[index]), clip("low", base - 0.07))
    alignment = signals.GroupAlignment(group)
    assert alignment.medoid == 1
    u = alignment.median(2)
    assert u.shape == (index.size, len(CHANNELS))
    np.testing.assert_allclose(u, in_input_units(base[index]), atol=1e-9)
    path = alignment.path_to(2)
    np.testing.assert_array_equal(path[:, 0], index)


def test_identical_members_give_the_member_as_average_and_dba():
    values = base_values(40)
    group = tuple(clip(f"same{i}", values) for i in range(3))
    expected = in_input_units(values)
    for kind in ("median", "average", "dba"):
        np.testing.assert_allclose(signals.make_input(kind, group, 1), expected, atol=1e-9, err_msg=kind)


def test_average_and_dba_shapes_follow_the_target():
    group = (clip("a", base_values(40)), clip("b", base_values(55) * 1.1), clip("c", base_values(47) * 0.9))
    alignment = signals.GroupAlignment(group)
    for target, n_frames in enumerate((40, 55, 47)):
        for kind in ("median", "average", "dba"):
            u = alignment.input_for(kind, target)
            assert u.shape == (n_frames, len(CHANNELS)) and u.dtype == np.float64
    medoid_frames = group[alignment.medoid].n_frames
    for kind in ("median", "average", "dba"):
        assert alignment.reference(kind).shape == (medoid_frames, len(CHANNELS))


def test_average_in_degree_features_is_the_plain_average_on_the_medoid():
    group = (clip("a", base_values(40)), clip("b", base_values(55) * 1.1), clip("c", base_values(47) * 0.9))
    alignment = signals.GroupAlignment(group, features="degrees")
    sequences = [in_input_units(c.values) for c in group]
    expected = dtw.average_on_medoid(sequences, medoid_index=alignment.medoid)
    np.testing.assert_allclose(alignment.reference("average"), expected, atol=1e-9)
    np.testing.assert_allclose(alignment.average(0), dtw.warp(expected, sequences[0]), atol=1e-9)


def test_a_member_on_another_2pi_branch_changes_nothing():
    group = offset_group()
    values = group[3].values.copy()
    values[:, 7] += 2 * np.pi  # the same knee angle, one turn up
    turned = group[:3] + (clip("take3", values),) + group[4:]
    for kind in ("median", "average"):
        np.testing.assert_allclose(signals.make_input(kind, turned, 0), signals.make_input(kind, group, 0),
                                   atol=1e-9, err_msg=kind)
    # and the target's own branch is kept: the input for the turned clip sits near its own angles
    u = signals.median(turned, 3)
    assert abs(u[:, 7].mean() - np.rad2deg(values[:, 7]).mean()) < 180.0


def test_channels_and_exclude_root_select_columns():
    group = offset_group()
    alignment = signals.GroupAlignment(group)
    full = alignment.median(0)
    np.testing.assert_array_equal(alignment.median(0, channels=np.array([7, 3])), full[:, [7, 3]])
    no_root = alignment.median(0, exclude_root=True)
    assert no_root.shape == (60, len(CHANNELS) - len(ROOT_COLUMNS))
    np.testing.assert_array_equal(no_root, full[:, 6:])
    np.testing.assert_array_equal(alignment.median(0, channels=[0, 6, 8], exclude_root=True), full[:, [6, 8]])
    mask = np.zeros(len(CHANNELS), dtype=bool)
    mask[[1, 4]] = True
    np.testing.assert_array_equal(alignment.average(0, channels=mask), alignment.average(0)[:, [1, 4]])


def test_dtw_work_is_done_once_per_group(monkeypatch):
    calls = {"distance_matrix": 0, "warp": 0}
    for name in calls:
        original = getattr(dtw, name)

        def counted(*args, _original=original, _name=name, **kwargs):
            calls[_name] += 1
            return _original(*args, **kwargs)

        monkeypatch.setattr(dtw, name, counted)
    alignment = signals.GroupAlignment(offset_group())
    for block in ([0, 1, 2, 3, 4, 5], [6, 7, 8]):
        for normalize in signals.NORMALIZATIONS:
            alignment.input_for("median", 1, channels=block, normalize=normalize)
            alignment.input_for("average", 1, channels=block, normalize=normalize)
    assert calls == {"distance_matrix": 1, "warp": 2}


def test_normalisation_properties_and_constant_channels_stay_finite():
    group = tuple(clip(f"c{i}", np.column_stack([base_values() [:, :8] * (1 + 0.1 * i), np.full(60, 0.25)]))
                  for i in range(3))
    # Euler features: a rotation-vector average of the knee need not keep its Euler Z constant
    alignment = signals.GroupAlignment(group, features="standard")
    scaled = alignment.median(0, normalize="max")
    np.testing.assert_allclose(np.abs(scaled).max(axis=0), 1.0)
    standard = alignment.average(0, normalize="standard")
    assert np.isfinite(standard).all()
    np.testing.assert_allclose(standard.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(standard[:, :8].std(axis=0), 1.0)
    np.testing.assert_array_equal(standard[:, 8], 0.0)  # constant channel: zeros, not NaN
    zeros = group[0].with_values(np.zeros((60, 9)), name="flat")
    flat = signals.median((zeros, zeros.with_values(np.zeros((60, 9)), name="flat2")), 0, normalize="max")
    np.testing.assert_array_equal(flat, 0.0)


def test_exclude_target_uses_the_medoid_of_the_others():
    group = offset_group()
    alignment = signals.GroupAlignment(group, features="degrees")
    assert alignment.medoid_for(2, exclude_target=True) in (0, 1)
    own = alignment.median(2)
    left_out = alignment.median(2, exclude_target=True)
    assert not np.allclose(own, left_out)
    other = alignment.medoid_for(2, exclude_target=True)
    expected = dtw.warp(in_input_units(group[other].values), in_input_units(group[2].values))
    np.testing.assert_allclose(left_out, expected, atol=1e-9)
    with pytest.raises(ValueError, match="exclude_target needs at least 3 clips"):
        signals.median(group[:2], 0, exclude_target=True)


def test_pose_distance_input_is_the_targets_own_fk():
    group = offset_group()
    u = signals.pose_distance(group, 3)
    assert u.shape == (60, 1)
    np.testing.assert_allclose(u[:, 0], fk_pose_distance(group[3]))
    assert u.max() == pytest.approx(1.0)
    standard = signals.make_input("pose_distance", group, 3, normalize="standard", exclude_root=True, band=5)
    np.testing.assert_allclose([standard.mean(), standard.std()], [0.0, 1.0], atol=1e-12)


def test_fit_sine_recovers_period_and_phase():
    rng = np.random.default_rng(3)
    t = np.arange(300)
    for period in (37.3, 120.0, 11.0):
        signal = 2.0 * np.sin(2 * np.pi * t / period + 0.4) + 0.5 + 0.2 * rng.normal(size=t.size)
        fit = signals.fit_sine(signal)
        assert fit.period == pytest.approx(period, rel=0.02)
        assert fit.cycles == pytest.approx(300 / period, rel=0.02)
        assert fit.amplitude == pytest.approx(2.0, rel=0.05)
        assert np.angle(np.exp(1j * (fit.phase - 0.4))) == pytest.approx(0.0, abs=0.1)


def test_sine_input_follows_a_periodic_clip():
    t = np.arange(240)
    values = base_values(240) * 0.1
    values[:, 6] = 0.6 * np.sin(2 * np.pi * t / 41.0)
    values[:, 8] = 0.3 * np.sin(2 * np.pi * t / 41.0 + 1.0)
    values[:, 0] = 0.05 * t  # travel and heading: the root is left out of the fit
    values[:, 5] = 0.01 * t
    u = signals.sine((clip("walk", values),), 0)
    assert u.shape == (240, 1)
    np.testing.assert_allclose(np.abs(u).max(), 1.0, atol=1e-3)
    assert signals.fit_sine(u[:, 0]).period == pytest.approx(41.0, rel=0.02)
    assert abs(np.corrcoef(u[:, 0], values[:, 6])[0, 1]) > 0.95


def test_sine_of_a_non_periodic_clip_is_about_one_cycle():
    t = np.linspace(0.0, 1.0, 200)
    values = base_values(200) * 0.0
    values[:, 6] = np.tanh(6 * (t - 0.5))  # one push: rise and hold
    values[:, 7] = 0.5 * np.tanh(6 * (t - 0.5))
    fit = signals.fit_sine(values[:, 6])
    assert 0.4 <= fit.cycles <= 1.5
    u = signals.sine((clip("push", values),), 0)
    assert abs(np.corrcoef(u[:, 0], values[:, 6])[0, 1]) > 0.9
    still = signals.sine((clip("still", np.zeros((30, 9))),), 0)
    assert np.isfinite(still).all() and still.shape == (30, 1)


def test_zero_input_has_no_channels():
    u = signals.zero(offset_group(), 4)
    assert u.shape == (60, 0) and u.dtype == np.float64


def test_make_input_checks_kind_and_options():
    group = offset_group()
    with pytest.raises(ValueError, match=r"unknown input kind 'mean'; choose from \('median', 'average'"):
        signals.make_input("mean", group, 0)
    with pytest.raises(ValueError, match=r"unknown input option\(s\) \['windw'\]"):
        signals.make_input("median", group, 0, windw=3)
    with pytest.raises(ValueError, match="unknown normalization 'unit'; choose from"):
        signals.make_input("median", group, 0, normalize="unit")
    assert signals.make_input("sine", group, 0, band=4, channels=[1]).shape == (60, 1)
    assert signals.INPUT_KINDS == ("median", "average", "dba", "pose_distance", "sine", "zero")


def test_bad_groups_and_targets_are_errors_naming_clips():
    group = offset_group()
    with pytest.raises(ValueError, match="at least 2 clips; got only clip 'take0'"):
        signals.median(group[:1], 0)
    with pytest.raises(ValueError, match=r"target index 5 is out of range.*'take0'"):
        signals.average(group, 5)
    with pytest.raises(ValueError, match="target must be an integer"):
        signals.sine(group, 1.0)
    odd = Motion("odd", base_values(), CHANNELS[:8] + (Channel("ankle", "rotation_euler", 0),))
    with pytest.raises(ValueError, match=r"clip 'odd' lacks channel knee\.rotation_euler\[2\]"):
        signals.dba(group + (odd,), 0)
    no_skeleton = Motion("bare", base_values(), CHANNELS)
    with pytest.raises(ValueError, match="clip 'bare' has no skeleton"):
        signals.pose_distance((no_skeleton,), 0)
    with pytest.raises(ValueError, match=r"clip 'take0': channel index 9 out of range"):
        signals.median(group, 0, channels=[9])
    with pytest.raises(ValueError, match="unknown DTW features"):
        signals.GroupAlignment(group, features="radians")


# --- rotations through gimbal lock ---------------------------------------------------------------

def _bone_columns(motion, bone):
    return [i for i, c in enumerate(motion.channels) if c.bone == bone and c.property == "rotation_euler"]


def _on_the_other_branch_after_lock(motion, bone):
    """The clip as Blender's BVH importer leaves it: past the frame where ``bone`` flexes beyond
    -90 deg about its middle axis X (order YXZ), the other Euler solution (Y + 180, 180 - X, Z + 180),
    every angle wrapped to [-180, 180) -- the same poses on the other branch."""
    columns = _bone_columns(motion, bone)
    values = motion.values.copy()
    crossing = int(np.argmax(values[:, columns[0]] < -np.pi / 2))
    assert crossing > 0, "the generated clip must cross gimbal lock"
    x, y, z = values[crossing:, columns].T
    other = np.stack([np.pi - x, y + np.pi, z + np.pi], axis=1)
    values[crossing:, columns] = np.mod(other + np.pi, 2 * np.pi) - np.pi
    return motion.with_values(values)


@pytest.fixture(scope="module")
def push_through_bvh(tmp_path_factory):
    """The demo's push group, performers 1 and 2 on the other branch after the elbow's lock, via BVH."""
    from core import synthetic
    from core.bvh import read_bvh, write_bvh
    folder = tmp_path_factory.mktemp("push")
    group = []
    for index, motion in enumerate(synthetic.make_group("push", 4)):
        if index < 2:
            motion = _on_the_other_branch_after_lock(motion, "lForeArm")
        write_bvh(motion, folder / f"{motion.name}.bvh")
        group.append(read_bvh(folder / f"{motion.name}.bvh"))
    return tuple(group)


def _elbow_angle_from_rest_deg(u, motion):
    """(n_frames,) geodesic angle [deg] between the input's lForeArm rotation and the rest pose (-10, 0, 0)."""
    from core import rotations
    columns = _bone_columns(motion, "lForeArm")
    order = motion.skeleton.rotation_orders[motion.skeleton.bone_index("lForeArm")]
    q = rotations.euler_to_quaternion(np.deg2rad(u[:, columns]), order)
    rest = rotations.euler_to_quaternion(np.deg2rad([-10.0, 0.0, 0.0]), order)
    return np.rad2deg(rotations.geodesic_angle(q, rest))


def test_push_average_returns_to_the_rest_pose_on_every_branch(push_through_bvh):
    group = push_through_bvh
    alignment = signals.GroupAlignment(group)
    for target in range(len(group)):
        for kind in ("median", "average", "dba"):
            u = alignment.input_for(kind, target)
            assert _elbow_angle_from_rest_deg(u, group[target])[-5:].max() < 6.0, (kind, target)
            # and on the target's own (unwrapped) branch, frame by frame: its branch flips are kept
            columns = _bone_columns(group[target], "lForeArm")
            own = np.rad2deg(group[target].unwrapped().values[-5:, columns])
            assert np.abs(u[-5:, columns] - own).max() < 15.0, (kind, target)


def test_euler_features_mix_branches_in_the_push_average(push_through_bvh):
    """What the rotation-vector features fix: averaging Euler values of both branches."""
    alignment = signals.GroupAlignment(push_through_bvh, features="standard")
    u = alignment.input_for("average", 2)
    assert _elbow_angle_from_rest_deg(u, push_through_bvh[2])[-5:].max() > 30.0


def test_equivalent_euler_triples_give_equal_inputs():
    from core import synthetic
    group = tuple(synthetic.make_group("push", 3, n_frames=(90, 110)))
    flipped = (_on_the_other_branch_after_lock(group[0], "lForeArm"),) + group[1:]
    plain, other = signals.GroupAlignment(group), signals.GroupAlignment(flipped)
    assert plain.medoid == other.medoid
    for kind in ("median", "average", "dba"):
        for target in (1, 2):
            np.testing.assert_allclose(other.input_for(kind, target), plain.input_for(kind, target), atol=1e-7,
                                       err_msg=kind)
            np.testing.assert_allclose(other.input_for(kind, target, representation="rotation_vector"),
                                       plain.input_for(kind, target, representation="rotation_vector"), atol=1e-7)


def test_rotation_vector_inputs_are_relative_to_the_group_orientation():
    from core import rotations, synthetic
    group = tuple(synthetic.make_group("walk", 3, n_frames=(60, 70)))
    alignment = signals.GroupAlignment(group)
    u = alignment.input_for("median", alignment.medoid, representation="rotation_vector")
    clip_values = group[alignment.medoid].unwrapped().values
    expected = rotations.to_rotation_vector_values(clip_values, alignment.layout, alignment.orientation)
    expected[:, group[0].rotation_mask] = np.rad2deg(expected[:, group[0].rotation_mask])
    np.testing.assert_allclose(u, expected, atol=1e-9)
    with pytest.raises(ValueError, match="representation"):
        alignment.input_for("median", 0, representation="quaternion")


def test_forget_frees_a_targets_warped_references_and_they_come_back_equal():
    alignment = signals.GroupAlignment(offset_group())
    first = {kind: alignment.warped(kind, 1).copy() for kind in ("median", "average")}
    other = alignment.warped("average", 3)
    alignment.forget(1)
    assert not [key for key in alignment._cache if key[0] == "warped" and key[2] == 1]
    assert alignment.warped("average", 3) is other  # other clips keep theirs
    for kind, values in first.items():
        np.testing.assert_array_equal(alignment.warped(kind, 1), values)


def test_features_are_standardised_over_the_pooled_frames():
    group = offset_group()
    alignment = signals.GroupAlignment(group)
    pooled = np.concatenate([alignment._feature_values(c) for c in group])
    mean, spread = pooled.mean(axis=0), pooled.std(axis=0)
    np.testing.assert_allclose(alignment._offset, mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(alignment._scale, np.where(spread > 1e-9, spread, 1.0), rtol=1e-10)
    np.testing.assert_allclose(np.concatenate(alignment._features), (pooled - mean) / alignment._scale, atol=1e-12)
