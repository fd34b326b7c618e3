"""core.generate: driving identified Euler models with new inputs, on synthetic walks and pushes read back from BVH.

Rotation-vector models and priors: test_generate_rotation_vector.py.
"""

import re

import numpy as np
import pytest

from core import bvh, dtw, experiment, signals, synthetic
from core import generate as gen
from core.metrics import wrap_degrees

KINDS = ("pose_distance", "sine")
# Models of these short synthetic clips generate poses outside the group's envelope (core.envelope);
# the tests that pass this are about timing, charts and priors, and test_envelope.py about the guard.
OUTSIDE_OK = True


def _modelled(source, driving, group, **options):
    """:func:`core.generate.generate` without Keep Feet Planted: these tests are of the modes' own output
    (periods, timing, bounds, Euler branches); the planting is test_envelope.py's."""
    return gen.generate(source, driving, group, keep_feet_planted=False, **options)


def _read_back(folder, action, seed):
    paths = synthetic.write_sample_group(folder, (action,), n_performers=3, n_frames=(110, 140), seed=seed)
    return [bvh.read_bvh(path) for path in paths]


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    return _read_back(tmp_path_factory.mktemp("walk"), "walk", seed=7)


@pytest.fixture(scope="module")
def walk_result(walk):
    # per-clip models, validated orders
    return experiment.run(walk, inputs=KINDS, order="auto", max_order=8, representation="euler")


@pytest.fixture(scope="module")
def push(tmp_path_factory):
    return _read_back(tmp_path_factory.mktemp("push"), "push", seed=7)


def _rotations_deg(motion):
    return np.rad2deg(motion.unwrapped().values[:, motion.rotation_mask])


def test_own_input_is_rebuilt_exactly_as_the_experiment_made_it(walk, walk_result):
    for kind in KINDS:
        for clip in walk:
            source = gen.source_model(walk_result, clip.name, kind)
            np.testing.assert_allclose(gen.clip_input(source, walk, clip.name),
                                       walk_result.get(clip.name, kind).input, atol=1e-12)


def test_own_input_with_a_warm_start_reproduces_the_experiments_generation(walk):
    result = experiment.run(walk, inputs=("sine",), order=2, model="group", evaluate=("generation",), warm_frames=8,
                            representation="euler")
    for clip in walk:
        source = gen.source_model(result, clip.name, "sine", "generation")
        item = result.get(clip.name, "sine", "generation")
        driving = gen.DrivingInput(item.input, gen._start(source, walk, clip.name), "own",
                                   gen.clip_prior(source, walk, clip.name))  # generation's default prior and offset
        generated = _modelled(source, driving, walk)  # as the experiment generated it
        np.testing.assert_allclose(generated.values, item.reconstruction.values, atol=1e-9)


def test_extending_a_walk_by_three_cycles_stays_bounded_and_periodic_without_drift(walk, walk_result):
    for clip in walk:
        source = gen.source_model(walk_result, clip.name, "sine")
        own = walk_result.get(clip.name, "sine").input
        period = gen.measure_period(own).period  # a sine input goes on as its own sine
        generated = _modelled(source, gen.extended(source, walk, 3, own_input=own), walk)
        n, p = clip.n_frames, int(round(period))
        assert generated.n_frames == n + 3 * gen.source_period(source, walk)
        values = _rotations_deg(generated)
        extension = values[n:]
        assert np.abs(extension).max() <= np.abs(_rotations_deg(clip)).max()  # bounded by the clip's own range
        measured = gen.measure_period(extension)
        assert measured.periodic and measured.period == pytest.approx(period, rel=0.03)
        last, before = values[-p:], values[-2 * p:-p]
        assert np.sqrt(np.mean((last - before) ** 2)) < 1.0  # [deg] the last two cycles repeat
        drift = np.abs(extension[:p].mean(axis=0) - last.mean(axis=0))
        assert drift.max() < 3.0  # [deg] per-channel mean of the first and third added cycle


def test_extension_continues_the_input_by_whole_cycles_without_a_seam(walk, walk_result):
    clip = walk[1]
    source = gen.source_model(walk_result, clip.name, "pose_distance")
    own = walk_result.get(clip.name, "pose_distance").input
    period = gen.source_period(source, walk)
    extended = gen.extended(source, walk, 2, own_input=own).values
    assert extended.shape[0] == clip.n_frames + 2 * period
    np.testing.assert_array_equal(extended[:clip.n_frames], own)
    # every added cycle repeats the clip's last one, the clip's miss of its own cycle faded out over it
    n, cycle = clip.n_frames, np.arange(period)
    miss = own[n - 1] - own[n - 1 - period]
    for copy in range(2):
        np.testing.assert_allclose(extended[n + copy * period + cycle],
                                   own[n - period + cycle] + np.outer(1.0 - (cycle + 1.0) / period, miss), atol=1e-12)
    steps = np.abs(np.diff(extended, axis=0))
    assert steps[n - 2:].max() <= np.abs(np.diff(own, axis=0)).max() + np.abs(miss).max() / period + 1e-12


def test_a_push_is_not_periodic_and_is_not_extended(push):
    result = experiment.run(push, inputs=("pose_distance",), order=2, representation="euler")
    source = gen.source_model(result, push[0].name, "pose_distance")
    assert not gen.measure_period(result.get(push[0].name, "pose_distance").input).periodic
    with pytest.raises(ValueError, match=f"^extend: clip '{push[0].name}' shows no repeated cycle.*use time or scale"):
        gen.extended(source, push, 1)


def test_twice_slower_input_gives_a_clip_twice_as_long_close_to_the_original_after_dtw(walk, walk_result):
    clip = walk[0]
    source = gen.source_model(walk_result, clip.name, "pose_distance")
    generated = _modelled(source, gen.retimed(source, walk, 2.0), walk, allow_outside_envelope=OUTSIDE_OK)
    assert generated.n_frames == 2 * clip.n_frames and generated.fps == clip.fps
    slow, original = _rotations_deg(generated), _rotations_deg(clip)
    _, path = dtw.dtw(slow, original)
    aligned = np.sqrt(np.mean(wrap_degrees(slow[path[:, 0]] - original[path[:, 1]]) ** 2, axis=1)).mean()
    reconstruction = walk_result.get(clip.name, "pose_distance").rotation_rmse_deg
    assert aligned < 1.5 * reconstruction + 0.5  # [deg] as close as the model's own fit
    slower = gen.measure_period(slow).period / gen.measure_period(original).period
    assert slower == pytest.approx(2.0, rel=0.05)  # the gait itself is twice as slow


def test_transfer_keeps_the_targets_timing(walk, walk_result):
    periods = [gen.measure_period(_rotations_deg(clip)).period for clip in walk]
    model_clip, target = int(np.argmin(periods)), int(np.argmax(periods))
    assert periods[target] > 1.1 * periods[model_clip]
    for kind in KINDS:
        source = gen.source_model(walk_result, walk[model_clip].name, kind)
        generated = _modelled(source, gen.transfer(source, walk, walk[target].name), walk)
        assert generated.n_frames == walk[target].n_frames
        measured = gen.measure_period(_rotations_deg(generated)).period
        # nearer the target's period than the model clip's own
        assert abs(measured - periods[target]) < 0.5 * abs(periods[target] - periods[model_clip])


def test_scaled_input_keeps_its_mean_and_scales_its_swing(walk, walk_result):
    clip = walk[2]
    source = gen.source_model(walk_result, clip.name, "pose_distance")
    own = walk_result.get(clip.name, "pose_distance").input
    scaled = gen.scaled(source, walk, 1.5, own_input=own).values
    np.testing.assert_allclose(scaled.mean(axis=0), own.mean(axis=0))
    np.testing.assert_allclose(scaled - scaled.mean(axis=0), 1.5 * (own - own.mean(axis=0)))
    softer = _modelled(source, gen.scaled(source, walk, 0.5, own_input=own), walk, allow_outside_envelope=OUTSIDE_OK)
    louder = _modelled(source, gen.scaled(source, walk, 1.5, own_input=own), walk, allow_outside_envelope=OUTSIDE_OK)
    assert np.ptp(_rotations_deg(softer), axis=0).mean() < np.ptp(_rotations_deg(louder), axis=0).mean()


def test_sine_and_pose_distance_shapes_have_the_chosen_period_cycles_and_amplitude(walk, walk_result):
    source = gen.source_model(walk_result, walk[0].name, "sine")
    sine = gen.periodic_shape(source, walk, "sine", period=40, cycles=5, amplitude=0.5)
    np.testing.assert_allclose(sine.values[:, 0], 0.5 * np.sin(2 * np.pi * np.arange(200) / 40), atol=1e-12)
    shaped = gen.periodic_shape(source, walk, "pose_distance", period=50, cycles=3, amplitude=2.0).values
    assert shaped.shape == (150, 1) and shaped.max() == pytest.approx(2.0, rel=0.05)
    found = gen.measure_period(shaped)
    assert found.periodic and found.period == pytest.approx(50, rel=0.03)
    generated = _modelled(source, sine, walk)
    assert generated.n_frames == 200 and np.isfinite(generated.values).all()


def test_group_reference_is_stretched_to_the_chosen_length(walk):
    # per-block inputs: short clips suffice
    result = experiment.run(walk, inputs=("average",), order=2, representation="euler")
    source = gen.source_model(result, walk[0].name, "average")
    driving = gen.reference(source, walk, "median", 300)
    alignment = signals.GroupAlignment([clip.unwrapped() for clip in walk])
    expected = gen.resample(alignment.reference("median"), 300)
    np.testing.assert_allclose(driving.values, expected, atol=1e-9)
    assert _modelled(source, driving, walk, allow_outside_envelope=OUTSIDE_OK).n_frames == 300


def test_bad_generation_requests_get_one_clear_error(walk, walk_result):
    source = gen.source_model(walk_result, walk[0].name, "sine")
    own = walk_result.get(walk[0].name, "sine").input
    with pytest.raises(ValueError, match="transfer needs at least 3"):
        gen.transfer(source, walk[:2], walk[1].name)
    with pytest.raises(ValueError, match="no clip 'nobody' in the group"):
        gen.transfer(source, walk, "nobody")
    assert gen.reference(source, walk, "average", 200).values.shape == (200, 1)  # a sine fitted to the reference
    with pytest.raises(ValueError, match="is nan at frame 3"):
        bad = own.copy()
        bad[3] = np.nan
        _modelled(source, gen.DrivingInput(bad, gen._start(source, walk, walk[0].name), "nan"), walk)
    with pytest.raises(ValueError, match="needs more than the 10 warm frames"):
        gen.periodic_shape(source, walk, "sine", period=4, cycles=2)
    with pytest.raises(ValueError, match="warm frames \\(10\\) must be fewer"):
        _modelled(source, gen.DrivingInput(own[:10], gen._start(source, walk, walk[0].name), "short"), walk)
    short_start = gen.DrivingInput(own, gen._start(source, walk, walk[0].name)[:10], "short start")
    with pytest.raises(ValueError, match="the clip that starts 'walk_performer1' .* has 10 frame"):
        _modelled(source, short_start, walk)
    fewer_channels = walk[1].select(np.arange(walk[1].n_channels - 3))
    with pytest.raises(ValueError, match=re.escape(f"clip '{walk[1].name}' lacks channel {walk[1].channels[-3]}")):
        gen.transfer(source, [walk[0], fewer_channels, walk[2]], walk[1].name)
    zero = experiment.run(walk, inputs=("zero",), order=2, blocks="none", representation="euler")
    with pytest.raises(ValueError, match="has no input to drive"):
        gen.scaled(gen.source_model(zero, walk[0].name, "zero"), walk, 2.0)


@pytest.mark.parametrize("text, message", [
    ("extend", "extend takes 1 argument"), ("stretch:2", "unknown generation mode 'stretch'"),
    ("time:fast", "'fast' is not a number"), ("extend:1.5", "'1.5' is not a whole number"),
    ("sine:period=40", "missing cycles="), ("sine:period=40,cycles=2,colour=3", "expected \\[period=P,\\]cycles=N"),
    ("reference:average", "reference takes 2 argument")])
def test_mode_texts_are_checked(walk, walk_result, text, message):
    source = gen.source_model(walk_result, walk[0].name, "sine")
    with pytest.raises(ValueError, match=message):
        gen.build_input(text, source, walk)


def test_mode_texts_build_the_same_inputs_as_the_builders(walk, walk_result):
    source = gen.source_model(walk_result, walk[0].name, "sine")
    own = walk_result.get(walk[0].name, "sine").input
    pairs = [("extend:2", gen.extended(source, walk, 2, own_input=own)),
             ("time:0.5", gen.retimed(source, walk, 0.5, own_input=own)),
             ("sine:period=30,cycles=4,amplitude=2", gen.periodic_shape(source, walk, "sine", period=30, cycles=4,
                                                                        amplitude=2)),
             (f"transfer:{walk[1].name}", gen.transfer(source, walk, walk[1].name))]
    for text, expected in pairs:
        built = gen.build_input(text, source, walk, own_input=own)
        np.testing.assert_allclose(built.values, expected.values)
        assert built.label == expected.label
