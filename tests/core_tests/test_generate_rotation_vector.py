"""core.generate with rotation-vector models and with priors, on synthetic walks read back from BVH."""

import numpy as np
import pytest

from core import bvh, dtw, experiment, rotations, signals, synthetic
from core import generate as gen

KINDS = ("pose_distance", "sine")
# Models of these short synthetic clips generate poses outside the group's envelope (core.envelope);
# the tests that pass this are about timing, charts and priors, and test_envelope.py about the guard.
OUTSIDE_OK = True


def _modelled(source, driving, group, **options):
    """:func:`core.generate.generate` without Keep Feet Planted: these tests are of the modes' own output
    (periods, timing, bounds, Euler branches); the planting is test_envelope.py's."""
    return gen.generate(source, driving, group, keep_feet_planted=False, **options)


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    paths = synthetic.write_sample_group(tmp_path_factory.mktemp("walk"), ("walk",), n_performers=3,
                                         n_frames=(110, 140), seed=7)
    return [bvh.read_bvh(path) for path in paths]


@pytest.fixture(scope="module")
def result(walk):
    return experiment.run(walk, inputs=KINDS + ("average",), order="auto", max_order=8,
                          representation="rotation_vector")


@pytest.fixture(scope="module")
def prior_result(walk):
    return experiment.run(walk, inputs=("sine", "average"), order=4, representation="rotation_vector", prior="median",
                          evaluate=("reconstruction", "generation"))


def _rotation_vectors_deg(source, motion):
    """(n_frames, n_rotation_channels) the clip's rotations in the model's chart [deg]: branch-free."""
    chart = source.chart_for(motion)
    return np.rad2deg(chart.to_rotation_vectors(motion.values)[:, motion.rotation_mask])


def test_a_rotation_vector_model_carries_the_chart_of_its_fold_and_an_euler_model_none(walk, result,
                                                                                       prior_result):
    source = gen.source_model(result, walk[0].name, "sine")
    layout = rotations.EulerLayout.of(walk[0])
    assert source.representation == "rotation_vector" and source.chart_reference.shape == (layout.n_bones, 4)
    unwrapped = [clip.unwrapped() for clip in walk]
    np.testing.assert_array_equal(source.chart_reference, signals.group_orientation(unwrapped, layout))
    assert not source.chart_reference.flags.writeable
    for k, clip in enumerate(walk):  # generation: the chart of the other clips, the held-out one never moves it
        held_out = gen.source_model(prior_result, clip.name, "sine", "generation")
        others = unwrapped[:k] + unwrapped[k + 1:]
        np.testing.assert_array_equal(held_out.chart_reference, signals.group_orientation(others, layout))
    euler = gen.source_model(experiment.run(walk, inputs=("sine",), order=2, representation="euler"), walk[0].name,
                             "sine")
    assert euler.representation == "euler" and euler.chart_reference is None and euler.chart_for(walk[0]) is None


def test_own_inputs_are_rebuilt_in_the_models_chart(walk, result):
    for kind in result.settings.inputs:
        for clip in walk:
            source = gen.source_model(result, clip.name, kind)
            np.testing.assert_allclose(gen.clip_input(source, walk, clip.name), result.get(clip.name, kind).input,
                                       atol=1e-12)


@pytest.mark.parametrize("evaluation", ["reconstruction", "generation"])
def test_own_input_and_prior_reproduce_the_experiment_with_a_median_prior(walk, prior_result, evaluation):
    for kind in prior_result.settings.inputs:
        for clip in walk:
            source = gen.source_model(prior_result, clip.name, kind, evaluation)
            item = prior_result.get(clip.name, kind, evaluation)
            assert source.prior == "median"
            np.testing.assert_allclose(gen.clip_input(source, walk, clip.name), item.input, atol=1e-12)
            driving = gen.DrivingInput(item.input, gen._start(source, walk, clip.name), "own",
                                       gen.clip_prior(source, walk, clip.name))
            # reconstruction simulates from the identified x0, generation from the warm frames
            generated = _modelled(source, driving, walk, use_model_x0=evaluation == "reconstruction",
                                     allow_outside_envelope=OUTSIDE_OK)
            np.testing.assert_allclose(generated.values, item.reconstruction.values, atol=1e-9)


def test_extending_a_rotation_vector_walk_by_three_cycles_stays_bounded_and_periodic(walk, result):
    for clip in walk:
        for kind in KINDS:
            source = gen.source_model(result, clip.name, kind)
            own = result.get(clip.name, kind).input
            # the clip's cycle repeats; a sine input goes on as its own sine
            period = gen.measure_period(own).period if kind == "sine" else gen.source_period(source, walk)
            generated = _modelled(source, gen.extended(source, walk, 3, own_input=own), walk,
                                  allow_outside_envelope=OUTSIDE_OK)
            n, p = clip.n_frames, int(round(period))
            assert generated.n_frames == n + 3 * gen.source_period(source, walk)
            values = _rotation_vectors_deg(source, generated)
            extension = values[n:]
            assert np.abs(extension).max() <= np.abs(_rotation_vectors_deg(source, clip)).max()
            measured = gen.measure_period(extension)
            assert measured.periodic and measured.period == pytest.approx(period, rel=0.03)
            assert np.sqrt(np.mean((values[-p:] - values[-2 * p:-p]) ** 2)) < 1.0  # [deg] the last two cycles repeat
            # the Euler angles written out are continuous over frames: no branch jumps
            steps = np.abs(np.diff(np.rad2deg(generated.values[:, generated.rotation_mask]), axis=0))
            assert steps.max() < 2.0 * np.abs(np.diff(np.rad2deg(clip.unwrapped().values[:, clip.rotation_mask]),
                                                      axis=0)).max()


def test_rotation_vector_transfer_keeps_the_targets_timing_on_its_euler_branch(walk, result):
    periods = [gen.measure_period(_rotation_vectors_deg(gen.source_model(result, clip.name, "sine"), clip)).period
               for clip in walk]
    model_clip, target = int(np.argmin(periods)), int(np.argmax(periods))
    assert periods[target] > 1.1 * periods[model_clip]
    for kind in KINDS + ("average",):
        source = gen.source_model(result, walk[model_clip].name, kind)
        # the Euler branch as the model writes it
        generated = _modelled(source, gen.transfer(source, walk, walk[target].name), walk)
        assert generated.n_frames == walk[target].n_frames
        measured = gen.measure_period(_rotation_vectors_deg(source, generated)).period
        assert abs(measured - periods[target]) < 0.5 * abs(periods[target] - periods[model_clip])
        # on the target's timeline: every frame's Euler triple is the one nearest the target's own
        own, chart = walk[target].unwrapped(), source.chart_for(walk[target])
        nearest = chart.to_euler(chart.to_rotation_vectors(generated.values), own.values)
        np.testing.assert_allclose(generated.values, nearest, atol=1e-9)


def test_time_and_scale_carry_the_prior_with_the_clip(walk, prior_result):
    clip = walk[0]
    source = gen.source_model(prior_result, clip.name, "sine")
    own = prior_result.get(clip.name, "sine").input
    prior = gen.clip_prior(source, walk, clip.name)
    assert np.abs(prior).max() > 1.0  # a real reference, not zeros
    slow = gen.retimed(source, walk, 2.0, own_input=own)
    np.testing.assert_allclose(slow.prior, gen.sample(prior, np.arange(2 * clip.n_frames) / 2.0))
    np.testing.assert_array_equal(gen.scaled(source, walk, 1.5, own_input=own).prior, prior)
    same = _modelled(source, gen.retimed(source, walk, 1.0, own_input=own), walk, allow_outside_envelope=OUTSIDE_OK)
    own_driving = gen.DrivingInput(own, gen._start(source, walk, clip.name), "own", prior)
    own_generated = _modelled(source, own_driving, walk, allow_outside_envelope=OUTSIDE_OK)
    np.testing.assert_allclose(same.values, own_generated.values, atol=1e-12)
    generated = _modelled(source, slow, walk, allow_outside_envelope=OUTSIDE_OK)
    assert generated.n_frames == 2 * clip.n_frames and np.isfinite(generated.values).all()
    slow_deg, original = _rotation_vectors_deg(source, generated), _rotation_vectors_deg(source, clip)
    _, path = dtw.dtw(slow_deg, original)
    aligned = np.sqrt(np.mean((slow_deg[path[:, 0]] - original[path[:, 1]]) ** 2, axis=1)).mean()
    assert aligned < 15.0  # [deg] the slowed walk stays a walk near the clip (the model's in-sample error is ~1.7)


def test_transfer_and_reference_carry_the_prior_of_their_timeline(walk, prior_result):
    source = gen.source_model(prior_result, walk[0].name, "average")
    driving = gen.transfer(source, walk, walk[1].name)
    np.testing.assert_array_equal(driving.prior, gen.clip_prior(source, walk, walk[1].name))
    reference = gen.reference(source, walk, "average", 250)
    assert reference.values.shape[0] == reference.prior.shape[0] == 250
    alignment = signals.GroupAlignment([clip.unwrapped() for clip in walk], orientation=source.chart_reference)
    medoid = walk[alignment.medoid]
    expected = gen.model_units(source, medoid, gen.resample(alignment.reference("median"), 250))
    np.testing.assert_allclose(reference.prior, expected, atol=1e-9)
    for signal in (driving, reference):
        assert np.isfinite(_modelled(source, signal, walk, allow_outside_envelope=OUTSIDE_OK).values).all()


@pytest.mark.parametrize("text", ["extend:2", "sine:period=30,cycles=4", "pose_distance:cycles=4"])
def test_looping_modes_carry_a_prior_model_past_the_clip(walk, prior_result, text):
    source = gen.source_model(prior_result, walk[0].name, "sine")
    own = prior_result.get(walk[0].name, "sine").input
    driving = gen.build_input(text, source, walk, own_input=own)
    assert driving.prior.shape == (driving.values.shape[0], len(source.channels))
    prior = gen.clip_prior(source, walk, walk[0].name)
    assert np.abs(driving.prior).max() <= np.abs(prior).max() * 1.5  # the prior continued, never grown
    generated = _modelled(source, driving, walk, allow_outside_envelope=OUTSIDE_OK)
    assert generated.n_frames == driving.values.shape[0] and np.isfinite(generated.values).all()


def test_a_prior_model_needs_a_prior_of_the_inputs_length(walk, prior_result):
    source = gen.source_model(prior_result, walk[0].name, "sine")
    own = prior_result.get(walk[0].name, "sine").input
    start = gen._start(source, walk, walk[0].name)
    with pytest.raises(ValueError, match="relative to the median prior; the driving input \\(own\\) brings no prior"):
        _modelled(source, gen.DrivingInput(own, start, "own"), walk)
    short = gen.clip_prior(source, walk, walk[0].name)[:-1]
    with pytest.raises(ValueError, match="the prior for clip 'walk_performer1' \\(own\\) has shape"):
        _modelled(source, gen.DrivingInput(own, start, "own", short), walk)


def test_a_source_model_refuses_a_chart_that_does_not_fit(walk, result):
    source = gen.source_model(result, walk[0].name, "sine")
    fields = dict(source.__dict__)
    with pytest.raises(ValueError, match="chart reference has shape \\(3, 4\\), expected"):
        gen.SourceModel(**{**fields, "chart_reference": source.chart_reference[:3]})
    stretched = source.chart_reference.copy()
    stretched[2] *= 1.001
    bone = gen.rotated_bones(source.channels)[2]
    with pytest.raises(ValueError, match=f"chart reference of bone '{bone}' is not a unit quaternion"):
        gen.SourceModel(**{**fields, "chart_reference": stretched})
    with pytest.raises(ValueError, match="unknown representation 'quaternion'"):
        gen.SourceModel(**{**fields, "representation": "quaternion"})
    with pytest.raises(ValueError, match="an euler model has no chart reference"):
        gen.SourceModel(**{**fields, "representation": "euler"})
    with pytest.raises(ValueError, match="unknown prior 'mean'"):
        gen.SourceModel(**{**fields, "prior": "mean"})


def test_a_clip_on_another_euler_branch_is_generated_on_its_own_branch(walk):
    """A whole turn added to one bone's channel: the same rotations, other Euler numbers. Rotation vectors
    do not see it; the generated Euler angles of a clip-length generation are written on the clip's branch."""
    turned = list(walk)
    column = next(k for k, c in enumerate(walk[1].channels) if str(c) == "lShldr.rotation_euler[1]")
    values = walk[1].values.copy()
    values[:, column] += 2.0 * np.pi
    turned[1] = walk[1].with_values(values)
    result = experiment.run(turned, inputs=("sine",), order=2, representation="rotation_vector")
    for source_clip in (turned[0], turned[1]):
        source = gen.source_model(result, source_clip.name, "sine")
        text = "scale:1.2" if source_clip is turned[1] else f"transfer:{turned[1].name}"
        own = result.get(source_clip.name, "sine").input
        generated = _modelled(source, gen.build_input(text, source, turned, own_input=own), turned,
                                 allow_outside_envelope=OUTSIDE_OK)
        chart = source.chart_for(turned[1])
        nearest = chart.to_euler(chart.to_rotation_vectors(generated.values), turned[1].values)
        np.testing.assert_allclose(generated.values, nearest, atol=1e-9, err_msg=text)
        # [rad] the turned channel is a turn up, as the clip's (a model from another clip may still swing otherwise)
        assert abs(generated.values[:, column].mean() - values[:, column].mean()) < np.pi / 2, text


def test_inputs_on_another_group_stay_in_the_models_chart(walk):
    """The medoid's median input is the medoid itself, as rotation vectors in the model's chart, whatever the
    other clips are (their mean orientation would be another chart)."""
    result = experiment.run(walk, inputs=("median",), order=2, representation="rotation_vector")
    medoid = walk[[clip.name for clip in walk].index(result.medoid)]
    others = [clip for clip in walk if clip is not medoid]
    changed = [medoid, others[0], others[1].frames(others[1].frame_start, others[1].frame_start + 90)]
    assert signals.GroupAlignment(changed).medoid == 0  # the premise: still the medoid
    source = gen.source_model(result, medoid.name, "median")
    assert not np.allclose(signals.group_orientation(changed, rotations.EulerLayout.of(medoid)),
                           source.chart_reference, atol=1e-3)
    columns = [[str(c) for c in medoid.channels].index(name) for name in source.input_names]
    expected = gen.model_units(source, medoid, gen._start(source, changed, medoid.name))[:, columns]
    np.testing.assert_allclose(gen.clip_input(source, changed, medoid.name), expected, atol=1e-9)


def test_the_models_prior_and_offset_are_those_of_its_evaluation(walk, prior_result):
    automatic = experiment.run(walk, inputs=("sine",), order=2, evaluate=("reconstruction", "generation"))
    reconstruction = gen.source_model(automatic, walk[0].name, "sine")
    generation = gen.source_model(automatic, walk[0].name, "sine", "generation")
    assert (reconstruction.prior, reconstruction.offset_shrink) == ("none", None)  # prior "auto": the paper's
    assert generation.prior == experiment.GENERATION_PRIOR and generation.offset_shrink is not None
    offset = gen.source_model(prior_result, walk[0].name, "sine", "generation").offset_shrink
    assert offset.shape == (walk[0].n_channels,) and np.all((offset >= 0) & (offset <= 1))


def _prior_plus_offset(source):
    """``source`` with every block's model replaced by no model (the prior and the performer offset alone)."""
    from core import lds, validation

    diagnostics = source.model.diagnostics
    blocks = [validation.null_model(len(outputs), len(inputs)) for outputs, inputs
              in zip(diagnostics["output_indices"], diagnostics["input_indices"])]
    model = lds.combine_blocks(blocks, diagnostics["output_indices"], diagnostics["input_indices"],
                               source.model.n_outputs, source.model.n_inputs)
    return gen.SourceModel(**{**source.__dict__, "model": model})


@pytest.mark.parametrize("kind", ["average", "sine"])
def test_a_prior_plus_offset_model_drives_every_mode_of_its_input(walk, prior_result, kind):
    source = _prior_plus_offset(gen.source_model(prior_result, walk[0].name, kind, "generation"))
    assert source.model.n_states == 0
    own = prior_result.get(walk[0].name, kind, "generation").input
    shapes = ["sine:cycles=2", "pose_distance:period=30,cycles=2"] if kind == "sine" else []
    for text in ["transfer:" + walk[1].name, "reference:average:150", "scale:1.5", "time:2", "extend:2"] + shapes:
        driving = gen.build_input(text, source, walk, own_input=own)
        generated = _modelled(source, driving, walk)
        assert generated.n_frames == driving.values.shape[0]
        # no states: the generated clip is the prior on the new timeline plus the warm offset
        start, warm = gen.model_units(source, walk[0], driving.start), source.warm_frames
        offset = (0.0 if source.offset_shrink is None
                  else source.offset_shrink * (start[:warm] - driving.prior[:warm]).mean(0))
        written = gen.model_units(source, walk[0], experiment._identification_units(generated))
        np.testing.assert_allclose(written, driving.prior + offset, atol=1e-6, err_msg=text)
