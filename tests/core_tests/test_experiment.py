"""core.experiment: the paper's pipeline on a synthetic group, end to end on real numbers."""

import numpy as np
import pytest

from core import experiment, metrics, rotations, signals, synthetic, sysid
from core.motion import ROTATION

KINDS = ("median", "average", "pose_distance", "sine", "zero")


@pytest.fixture(scope="module")
def group():
    return synthetic.make_group("walk", 3, n_frames=(50, 64), seed=11)


@pytest.fixture(scope="module")
def result(group):
    return experiment.run(group, inputs=KINDS)


def test_every_clip_and_input_is_reconstructed_and_scored(group, result):
    assert result.clips == tuple(clip.name for clip in group)
    assert set(result.results) == {(clip.name, kind) for clip in group for kind in KINDS}
    for clip in group:
        for kind in KINDS:
            item = result.get(clip.name, kind)
            assert item.reconstruction.channels == clip.channels
            assert item.reconstruction.n_frames == clip.n_frames
            expected = metrics.rotation_rmse_per_frame(clip, item.reconstruction)
            np.testing.assert_allclose(item.per_frame_rotation_rmse_deg, expected)
            assert item.rotation_rmse_deg == pytest.approx(expected.mean())
            assert item.order == sum(item.block_orders.values()) and item.order >= 1
            assert set(item.block_orders) == {"Torso", "Left Arm", "Right Arm", "Left Leg", "Right Leg"}
            assert item.seconds > 0 and item.stable


def test_input_shapes_and_names(group, result):
    n_channels = group[0].n_channels
    median = result.get(group[1].name, "median")
    assert median.input.shape == (group[1].n_frames, n_channels)
    assert len(median.input_names) == n_channels and median.input_names[0].startswith("hip.")
    for kind in ("pose_distance", "sine"):
        item = result.get(group[0].name, kind)
        assert item.input.shape == (group[0].n_frames, 1) and item.input_names == (kind,)
    assert result.get(group[0].name, "zero").input.shape == (group[0].n_frames, 0)


def test_recombined_model_reproduces_the_reconstruction(group, result):
    clip = group[2]
    item = result.get(clip.name, "median")
    simulated = item.model.simulate(item.input)  # identification units: rotation vectors [deg], as identified
    mask = clip.rotation_mask
    layout = rotations.EulerLayout.of(clip)  # reconstruction's chart: the whole group's mean orientation
    chart = rotations.RotationVectorChart(layout, signals.group_orientation(group, layout))
    euler = experiment._from_identification_units(clip, simulated, chart)
    # the same systems summed in another order: agreement to rounding amplified by near-defective A's
    np.testing.assert_allclose(euler[:, mask], item.reconstruction.values[:, mask], atol=1e-6)
    np.testing.assert_allclose(simulated[:, ~mask], item.reconstruction.values[:, ~mask], atol=1e-4)


def test_group_inputs_beat_the_baselines_and_the_medoid_reproduces_itself(group, result):
    mean = {kind: np.mean([result.get(c.name, kind).rotation_rmse_deg for c in group]) for kind in KINDS}
    assert mean["median"] < mean["sine"] and mean["average"] < mean["zero"]
    assert result.medoid in result.clips
    # the paper: input = the clip itself (up to the rotation-vector round trip)
    assert result.get(result.medoid, "median").rotation_rmse_deg < 1e-4


def test_references_exclude_clip_takes_the_clip_out_of_its_own_input(group, result):
    left_out = experiment.run(group, inputs=("median",), references_exclude_clip=True)
    assert left_out.get(result.medoid, "median").rotation_rmse_deg > 1e-3
    with pytest.raises(ValueError, match="at least 3"):
        experiment.run(group[:2], inputs=("median",), references_exclude_clip=True)


def test_blocks_none_and_a_mapping(group):
    whole = experiment.run(group[:2], inputs=("pose_distance",), blocks="none")
    assert set(whole.get(group[0].name, "pose_distance").block_orders) == {"Body"}
    bones = [c.bone for c in group[0].channels]
    half = len(set(bones)) // 2
    names = list(dict.fromkeys(bones))
    mapping = {"Upper": tuple(names[:half]), "Lower": tuple(names[half:])}
    split = experiment.run(group[:2], inputs=("pose_distance",), blocks=mapping)
    assert set(split.get(group[0].name, "pose_distance").block_orders) == {"Upper", "Lower"}
    with pytest.raises(ValueError, match=r"channel rShldr\.rotation_euler\[0\] belongs to no block"):
        experiment.run(group[:2], inputs=("pose_distance",), blocks={"Upper": tuple(names[:half])})


def test_fixed_order_and_options_reach_identification(group):
    result = experiment.run(group[:2], inputs=("sine",), order=3, blocks="none", feedthrough=False,
                            method="n4sid", horizon=5)
    item = result.get(group[0].name, "sine")
    assert item.order == 3
    assert np.all(item.model.D == 0)


def test_progress_and_cancel(group):
    calls = []
    experiment.run(group[:2], inputs=("sine", "zero"), progress=lambda done, total, message: calls.append(done))
    assert calls[-1] == 4 and calls == sorted(calls)
    with pytest.raises(experiment.ExperimentCancelled):
        experiment.run(group[:2], inputs=("sine",), should_cancel=lambda: True)


def test_format_table_lists_every_clip_and_a_mean(result):
    table = result.format_table()
    for clip in result.clips:
        assert clip in table
    assert table.splitlines()[-1].startswith("mean")


@pytest.mark.parametrize("options, words", [
    ({"inputs": ("median", "bogus")}, "unknown input kind 'bogus'"),
    ({"inputs": ()}, "no input kinds"),
    ({"method": "pca"}, "unknown method 'pca'"),
    ({"normalize": "minmax"}, "unknown normalisation"),
    ({"order": 0}, r"order must be 'auto', 'in-sample', 'hankel' or an integer from 1 to 64, got 0"),
    ({"evaluate": ("generation", "forecast")}, "unknown evaluation 'forecast'"),
    ({"model": "shared"}, "unknown model 'shared'"),
    ({"warm_frames": 0}, "warm_frames must be an integer from 1 to 1000"),
    ({"blocks": "legs"}, "blocks must be"),
    ({"max_order": 0}, "max_order"),
])
def test_bad_settings_name_the_problem(group, options, words):
    with pytest.raises(ValueError, match=words):
        experiment.run(group[:2], **options)


def test_bad_groups_name_the_clip(group):
    with pytest.raises(ValueError, match="at least 2"):
        experiment.run(group[:1], inputs=("median",))
    other = group[1].select(np.arange(group[1].n_channels - 1))
    with pytest.raises(ValueError, match=f"clip '{other.name}' lacks channel"):
        experiment.run([group[0], other], inputs=("sine",))
    short = group[0].with_values(group[0].values[:3], name="short")
    with pytest.raises(ValueError, match="clip 'short' has 3 frames; identification needs at least 5 frames"):
        experiment.run([short, group[1]], inputs=("sine",))
    short = group[0].with_values(group[0].values[:6], name="short")  # enough for no input, not for one
    with pytest.raises(ValueError, match="clip 'short'.*, block '.+'.*: the clip has 6 frames; .* at least 7 frames"):
        experiment.run([short, group[1]], inputs=("sine",))
    assert all(c.property in ("location", ROTATION) for c in group[0].channels)


def test_geodesic_error_is_reported_beside_the_euler_rmse(group, result):
    for clip in group:
        item = result.get(clip.name, "median")
        expected = metrics.geodesic_rmse_per_frame(clip, item.reconstruction)
        np.testing.assert_allclose(item.per_frame_geodesic_rmse_deg, expected)
        assert item.geodesic_rmse_deg == pytest.approx(expected.mean())


def _elbow_on_the_other_branch(motion):
    """``motion`` with lForeArm (order YXZ) on the other Euler solution from its first frame past -90 deg."""
    columns = [i for i, c in enumerate(motion.channels) if c.bone == "lForeArm" and c.property == ROTATION]
    values = motion.values.copy()
    crossing = int(np.argmax(values[:, columns[0]] < -np.pi / 2))
    assert crossing > 0
    x, y, z = values[crossing:, columns].T
    values[crossing:, columns] = np.stack([np.pi - x, y - np.pi, z + np.pi], axis=1)
    return motion.with_values(values)


@pytest.fixture(scope="module")
def push_pair():
    """A push group and the same group with one clip's elbow on the other branch past gimbal lock."""
    from core import synthetic
    plain = synthetic.make_group("push", 3, n_frames=(90, 110), seed=3)
    return plain, [_elbow_on_the_other_branch(plain[0])] + plain[1:]


def test_rotation_vector_representation_is_branch_independent(push_pair):
    plain, flipped = push_pair
    options = dict(inputs=("median", "pose_distance"), representation="rotation_vector", order="in-sample",
                   max_order=12)
    first, second = experiment.run(plain, **options), experiment.run(flipped, **options)
    assert first.settings.as_dict()["representation"] == "rotation_vector"
    for kind in options["inputs"]:
        a, b = first.get(plain[0].name, kind), second.get(plain[0].name, kind)
        np.testing.assert_allclose(b.per_frame_geodesic_rmse_deg, a.per_frame_geodesic_rmse_deg, atol=1e-5)
        # the reconstruction follows the clip's own branch frame by frame: Euler RMSE as small as before
        assert b.rotation_rmse_deg == pytest.approx(a.rotation_rmse_deg, rel=0.05, abs=0.05)
        assert b.rotation_rmse_deg < 2 * b.geodesic_rmse_deg + 1.0
    medoid = first.get(first.medoid, "median")
    assert medoid.geodesic_rmse_deg < 1e-3 and medoid.rotation_rmse_deg < 1e-3  # the input is the clip itself


def test_euler_representation_counts_the_other_branch_as_an_error(push_pair):
    """The paper's representation identifies the branch jump itself: a worse fit on the same poses."""
    plain, flipped = push_pair
    options = dict(inputs=("pose_distance",), order="in-sample", max_order=12, representation="euler")
    a = experiment.run(plain, **options).get(plain[0].name, "pose_distance")
    b = experiment.run(flipped, **options).get(plain[0].name, "pose_distance")
    assert b.geodesic_rmse_deg > a.geodesic_rmse_deg + 0.5


def test_rotation_vector_representation_needs_full_euler_triples(group):
    partial = [clip.select(np.arange(clip.n_channels - 1)) for clip in group[:2]]
    with pytest.raises(ValueError, match="bone '.*' has fewer than 3 rotation_euler channels"):
        experiment.run(partial, inputs=("sine",), representation="rotation_vector")
    with pytest.raises(ValueError, match="unknown representation 'quaternion'"):
        experiment.run(group[:2], inputs=("sine",), representation="quaternion")


def test_rotation_vector_generation_charts_each_fold_on_its_training_clips(push_pair):
    plain, _ = push_pair
    settings = experiment.Settings(inputs=("median",), evaluate=("generation",), representation="rotation_vector",
                                   prior="average", order=4, warm_frames=5)
    run = experiment.Experiment(plain, settings)
    for _ in run.steps():
        pass
    layout = rotations.EulerLayout.of(plain[0])
    for target in range(len(plain)):
        others = [clip for k, clip in enumerate(plain) if k != target]
        chart, _ = run._fold("held-out", target)
        np.testing.assert_allclose(chart.reference, signals.group_orientation(others, layout), atol=1e-12)
        np.testing.assert_array_equal(run._training_alignment(target).orientation, chart.reference)
    for clip in run.result.clips:
        item = run.result.get(clip, "median", "generation")
        assert np.isfinite(item.per_frame_geodesic_rmse_deg).all()
        assert item.geodesic_rmse_deg == pytest.approx(item.per_frame_geodesic_rmse_deg[5:].mean())
        for baseline in run.result.baselines[clip].values():
            assert baseline.geodesic_rmse_deg == pytest.approx(baseline.per_frame_geodesic_rmse_deg[5:].mean())


@pytest.mark.parametrize("representation", ["euler", "rotation_vector"])
def test_the_held_out_clip_never_moves_its_own_model(representation):
    """Generation of clip 0 identifies on the other clips only: re-posing clip 0 (a constant 25 deg
    on every rotation channel) must leave its generation model bit for bit unchanged, while the
    reconstruction model, fitted to clip 0 itself, changes."""
    from core import synthetic
    group = synthetic.make_group("walk", 4, n_frames=(150, 170), seed=5)
    values = group[0].values.copy()
    values[:, group[0].rotation_mask] += np.deg2rad(25.0)
    moved = [group[0].with_values(values)] + list(group[1:])
    settings = experiment.Settings(inputs=("average",), evaluate=("reconstruction", "generation"), order=3,
                                   representation=representation, prior="median", warm_frames=5)
    first, second = experiment.run_settings(group, settings), experiment.run_settings(moved, settings)
    name = group[0].name
    a, b = first.get(name, "average", "generation").model, second.get(name, "average", "generation").model
    for matrix in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(a, matrix), getattr(b, matrix))
    assert not np.array_equal(first.get(name, "average", "reconstruction").model.C,
                              second.get(name, "average", "reconstruction").model.C)


def test_a_one_frame_clip_in_a_good_group_is_refused_before_any_work(group):
    tiny = group[0].with_values(group[0].values[:1], name="tiny")
    with pytest.raises(ValueError, match=r"clip 'tiny' has 1 frame; identification needs at least 5 frames"):
        experiment.Experiment([*group, tiny], experiment.Settings(inputs=("pose_distance", "median")))


def test_identification_warnings_reach_the_model_diagnostics(group):
    with pytest.warns(sysid.IdentificationWarning, match="ill-posed data matrix"):
        result = experiment.run(group[:2], inputs=("sine",), blocks="none")
    warnings = result.get(group[0].name, "sine").model.diagnostics["blocks"][0]["warnings"]
    assert any(text.startswith("ill-posed data matrix: horizon 2") for text in warnings)


def test_band_auto_is_the_default_and_resolved_per_group(group, monkeypatch):
    assert experiment.Settings().band == "auto"
    bands = []
    original = experiment.signals.GroupAlignment
    monkeypatch.setattr(experiment.signals, "GroupAlignment",
                        lambda clips, band, **options: bands.append(band) or original(clips, band=band, **options))
    monkeypatch.setattr(experiment.limits, "AUTO_BAND_FRAMES", 40)  # the group's clips are 50-64 frames
    experiment.run(group, inputs=("median",))
    assert bands == [experiment.limits.auto_band(max(c.n_frames for c in group))] and bands[0] >= 1
    experiment.run(group, inputs=("median",), band=None)
    assert bands[-1] is None
    with pytest.raises(ValueError, match="band must be 'auto', None or a non-negative integer"):
        experiment.Settings(band=-1)


def test_a_finished_clip_leaves_no_fold_or_warped_reference_behind(group):
    # long groups: the run holds one generation fold at a time and drops references once used
    settings = experiment.Settings(inputs=("median", "average"), evaluate=("reconstruction", "generation"),
                                   order=2, warm_frames=5)
    run = experiment.Experiment(group, settings)
    folds_held = []
    for _, message in run.steps():
        if message.startswith("generation"):
            folds_held.append(len(run._training_alignments))
    assert max(folds_held) == 1
    assert run._training_alignments == {} and run._folds == {}
    assert not [key for key in run._get_alignment()._cache if key[0] == "warped"]
    again = experiment.run_settings(group, settings)
    for key, item in run.result.results.items():
        np.testing.assert_array_equal(item.reconstruction.values, again.results[key].reconstruction.values)
    for key, item in run.result.generated.items():
        np.testing.assert_array_equal(item.reconstruction.values, again.generated[key].reconstruction.values)
