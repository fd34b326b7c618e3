"""The research options measured for the generation goal: phase, principal and per-block pose-distance inputs,
ridge-regularised B and D, and the performer-offset variants."""

import dataclasses

import numpy as np
import pytest

from core import experiment, signals, sysid, validation

WARM = 6


@pytest.fixture(scope="module")
def group(walk_group):
    return walk_group


@pytest.fixture(scope="module")
def others(group):
    return signals.GroupAlignment(group[1:])


def test_phase_is_the_progress_along_the_reference_and_its_cycles(group, others):
    u = others.aligned_input_onto("phase", group[0])
    tau = u[:, 0]
    assert u.shape == (group[0].n_frames, 3)
    assert tau[0] == pytest.approx(0.0) and 0.9 < tau[-1] <= 1.0  # DTW paths run corner to corner
    assert np.all(np.diff(tau) >= 0.0)  # a path never goes back along the reference
    cycles = others._cycles((0, 1, 2), others._reference_features("average", None, False, 10))
    np.testing.assert_allclose(u[:, 1:], np.column_stack([np.sin(2 * np.pi * cycles * tau),
                                                          np.cos(2 * np.pi * cycles * tau)]))
    assert cycles > 1.0  # the synthetic walk has several steps


def test_principal_input_has_one_width_for_every_member_and_outside_clip(group, others):
    widths = {others.aligned_input("principal", k, exclude_target=True).shape[1] for k in range(3)}
    outside = others.aligned_input_onto("principal", group[0])
    assert widths == {outside.shape[1]} and 1 <= outside.shape[1] <= signals.PRINCIPAL_MAX
    assert outside.shape[0] == group[0].n_frames
    mean, components = others._components((0, 1, 2))
    np.testing.assert_allclose(components.T @ components, np.eye(components.shape[1]), atol=1e-10)
    warped = signals.dtw.warp(others._reference_features("average", None, False, 10), others.features_of(group[0]))
    np.testing.assert_allclose(outside, (warped - mean) @ components)


def test_block_pose_distance_moves_with_its_own_block_only(group):
    clip = group[0]
    columns = experiment.Experiment(group, experiment.Settings())._block_columns()
    arm, leg = columns["Left Arm"], columns["Left Leg"]
    u_arm = signals.block_pose_distance(clip, arm)
    assert u_arm.shape == (clip.n_frames, 1) and u_arm[0, 0] == 0.0 and u_arm.max() == pytest.approx(1.0)
    still = clip.values.copy()
    still[:, arm] = still[:1, arm]  # freeze the arm: its own distance is zero, the leg's unchanged
    frozen = clip.with_values(still)
    np.testing.assert_allclose(signals.block_pose_distance(frozen, arm), 0.0, atol=1e-9)
    np.testing.assert_allclose(signals.block_pose_distance(frozen, leg), signals.block_pose_distance(clip, leg))


def test_research_inputs_run_through_both_evaluations(group):
    kinds = ("phase", "principal", "block_pose_distance")
    result = experiment.run(group, kinds, order=2, evaluate=("reconstruction", "generation"), warm_frames=WARM)
    n_blocks = len(result.blocks)
    for clip in group:
        assert result.get(clip.name, "phase", "generation").input.shape == (clip.n_frames, 3)
        per_block = result.get(clip.name, "block_pose_distance", "generation")
        assert per_block.input.shape == (clip.n_frames, n_blocks) and per_block.model.n_inputs == n_blocks
        assert all(np.isfinite(result.get(clip.name, k, e).rotation_rmse_deg) for k in kinds
                   for e in ("reconstruction", "generation"))


def test_ridge_shrinks_the_feedthrough_towards_zero():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((200, 2))
    y = u @ np.array([[2.0, -1.0], [0.5, 1.0]]).T + 0.1 * rng.standard_normal((200, 2))
    plain, default = sysid.identify(y, u, order=0), sysid.identify(y, u, order=0, ridge=0.0)
    np.testing.assert_allclose(plain.D, default.D)
    norms = [np.linalg.norm(sysid.identify(y, u, order=0, ridge=r).D) for r in (0.0, 0.1, 1.0, 10.0)]
    assert all(a > b for a, b in zip(norms, norms[1:])) and norms[-1] < 0.2 * norms[0]
    dynamic = [np.linalg.norm(sysid.identify(y, u, order=2, ridge=r).D) for r in (0.0, 10.0)]
    assert dynamic[1] < dynamic[0]
    with pytest.raises(ValueError, match="ridge"):
        sysid.identify(y, u, order=0, ridge=-1.0)


def test_validation_chooses_a_ridge_for_an_input_that_does_not_generalise():
    """Inputs that are noise drive nothing in the held-out clips: a penalised D generates them better."""
    rng = np.random.default_rng(4)
    ys = [np.sin(np.arange(120)[:, None] * 0.1 + k) * 10 + rng.standard_normal((120, 3)) for k in range(4)]
    us = [rng.standard_normal((120, 40)) for _ in ys]
    choice = validation.choose_order(ys, us, model="group", warm_frames=WARM, rotation_columns=np.arange(3),
                                     candidates=(0,), ridges=(0.0, 10.0))
    assert choice.ridge == 10.0 and set(choice.ridge_curve) == {0.0, 10.0}
    assert choice.ridge_curve[10.0] < choice.ridge_curve[0.0]
    assert choice.as_dict()["ridge"] == 10.0


def test_settings_refuse_bad_ridges():
    with pytest.raises(ValueError, match="needs order 'auto'"):
        experiment.Settings(ridge="auto", order=4)
    with pytest.raises(ValueError, match="ridge"):
        experiment.Settings(ridge=-0.5)
    assert experiment.Settings(ridge="auto").ridges() == experiment.RIDGE_CANDIDATES
    assert experiment.Settings().ridges() == (0.0,)


@pytest.mark.parametrize("kind", ["warm", "warm_global", "warm_channel", "warm_decay"])
def test_performer_offset_variants_fit_their_factors_on_the_training_clips(group, kind):
    settings = experiment.Settings(inputs=("zero",), order=2, evaluate=("generation",), warm_frames=WARM,
                                   performer_offset=kind)
    run = experiment.Experiment(group, settings)
    factors = run._offset_shrink(0)
    assert factors.shape == (group[0].n_channels,) and np.all((factors >= 0) & (factors <= 1))
    groups = run._offset_groups(kind)
    assert groups.sum(axis=0).tolist() == [1] * group[0].n_channels  # each channel in one group
    distinct = np.unique(factors).size
    if kind == "warm_channel":
        assert groups.shape[0] == group[0].n_channels and distinct > 2
    if kind == "warm":
        assert groups.shape[0] > 2 and distinct > 2
    if kind == "warm_decay":
        assert run._decays[0] in experiment.OFFSET_DECAYS
        weights = run._offset_decay(0, 0)
        assert np.all(weights[:WARM] == 1.0) and np.all(np.diff(weights) <= 0)


def test_decay_weights_fall_by_e_after_one_time_constant(group):
    run = experiment.Experiment(group, experiment.Settings(evaluate=("generation",), warm_frames=WARM,
                                                           performer_offset="warm_decay"))
    weights = run._decay_weights(1.0, 0)
    fps = int(group[0].fps)
    assert weights[WARM + fps] == pytest.approx(np.exp(-1.0))
    np.testing.assert_allclose(run._decay_weights(np.inf, 0), 1.0)


def test_warm_auto_takes_the_grouping_that_predicts_left_out_training_clips_best(group):
    run = experiment.Experiment(group, experiment.Settings(inputs=("zero",), evaluate=("generation",),
                                                           warm_frames=WARM, performer_offset="warm_auto"))
    scores = {grouping: run._offset_score(0, grouping, np.inf, True) for grouping in experiment.OFFSET_GROUPINGS}
    best = max(scores, key=scores.get)
    single = experiment.Experiment(group, experiment.Settings(inputs=("zero",), evaluate=("generation",),
                                                              warm_frames=WARM, performer_offset=best))
    np.testing.assert_allclose(run._offset_shrink(0), single._offset_shrink(0))
    assert len(set(scores.values())) == len(scores)  # the groupings differ, so the choice means something


def test_pooled_offset_factors_lie_between_the_channel_and_the_block_fit(group):
    run = experiment.Experiment(group, experiment.Settings(inputs=("zero",), evaluate=("generation",),
                                                           warm_frames=WARM, performer_offset="warm_pooled"))
    numerator, denominator = (a.sum(axis=0) for a in run._offset_statistics(0, np.inf))
    channel = run._channel_factors("warm_channel", numerator, denominator)
    block = run._channel_factors("warm", numerator, denominator)
    weak = run._channel_factors(0.01, numerator, denominator)
    strong = run._channel_factors(100.0, numerator, denominator)
    pooled = run._channel_factors(1.0, numerator, denominator)
    low, high = np.minimum(channel, block), np.maximum(channel, block)
    assert np.all((pooled >= low - 1e-12) & (pooled <= high + 1e-12))
    assert np.abs(weak - channel).max() < np.abs(pooled - channel).max()  # small weight: near the channel's own
    assert np.abs(strong - block).max() < np.abs(pooled - block).max()  # large weight: near the block's
    scores = [run._offset_score(0, weight, np.inf, True) for weight in experiment.OFFSET_POOLING]
    expected = run._channel_factors(experiment.OFFSET_POOLING[int(np.argmax(scores))], numerator, denominator)
    np.testing.assert_allclose(run._offset_shrink(0), expected)


@pytest.mark.parametrize("signs, expected", [((1, -1, 1, -1), validation.NULL_ORDER),
                                             ((1, 1, 1, 1), validation.STATIC_ORDER)])
def test_validation_keeps_no_model_only_where_it_generates_held_out_clips_better(signs, expected):
    """Clips offset by +-5 deg from the prior: the other clips' mean misleads (no model wins); the same
    offset in every clip is learnt (the static model wins)."""
    rng = np.random.default_rng(5)
    ys = [5.0 * sign + 0.1 * rng.standard_normal((80, 3)) for sign in signs]
    choice = validation.choose_order(ys, [None] * 4, model="group", warm_frames=WARM, rotation_columns=np.arange(3),
                                     candidates=(validation.NULL_ORDER, validation.STATIC_ORDER))
    assert choice.order == expected and set(choice.curve) == {validation.NULL_ORDER, validation.STATIC_ORDER}


def test_null_candidate_generates_the_prior_and_offset_alone_where_chosen(group):
    settings = dict(inputs=("zero",), evaluate=("generation",), warm_frames=WARM, max_order=2)
    assert experiment.Settings(null_candidate=True).candidate_orders("generation")[0] == validation.NULL_ORDER
    assert validation.NULL_ORDER not in experiment.Settings(null_candidate=True).candidate_orders("reconstruction")
    assert validation.NULL_ORDER not in experiment.Settings(null_candidate=False).candidate_orders("generation")
    run = experiment.Experiment(group, experiment.Settings(null_candidate=True, **settings))
    for _ in run.steps():
        pass
    item = run.result.get(group[0].name, "zero", "generation")
    chosen = {block: entry["order"] for block, entry in item.order_validation.items()}
    assert all(str(validation.NULL_ORDER) in entry["curve"] for entry in item.order_validation.values())
    null_blocks = [block for block, order in chosen.items() if order == validation.NULL_ORDER]
    assert null_blocks  # the synthetic performers' offsets mislead the static model's training mean
    assert item.modelled == (len(null_blocks) < len(chosen))  # what the panel shows as "no model"
    chart = run._fold("held-out", 0)[0]
    expected = experiment._from_identification_units(group[0], run._prior("held-out", 0, 0), chart)
    for block in null_blocks:  # the generated block is the prior plus offset exactly
        columns = run.block_columns[block]
        np.testing.assert_allclose(item.reconstruction.values[:, columns], expected[:, columns], atol=1e-9)


def test_a_result_without_any_model_says_so_rather_than_order_zero(group):
    """Every block's validation chose no model: the result is not an order-0 (static) model."""
    item = experiment.Experiment(group, experiment.Settings(inputs=("zero",), evaluate=("generation",),
                                                            warm_frames=WARM, max_order=2))
    for _ in item.steps():
        pass
    result = item.result.get(group[0].name, "zero", "generation")
    nothing = {block: {**entry, "order": validation.NULL_ORDER} for block, entry in result.order_validation.items()}
    static = {block: {**entry, "order": validation.STATIC_ORDER} for block, entry in result.order_validation.items()}
    assert not dataclasses.replace(result, order_validation=nothing).modelled
    assert dataclasses.replace(result, order_validation=static).modelled
    assert dataclasses.replace(result, order_validation={}).modelled  # a fixed order is always a model


def test_the_offset_of_two_training_clips_is_fitted_against_the_other_clip_alone(group):
    """A fold of two training clips warps both into each one's training prior (the paper's inclusion); the
    offset's persistence is fitted as the held-out clip meets its prior, from the other clip only."""
    three = experiment.Experiment(group[:3], experiment.Settings(inputs=("zero",), evaluate=("generation",)))
    others = three._training_alignment(0)  # clips 1 and 2
    alone = others.warped_member(1, 0, representation="rotation_vector", alignment="open")  # clip 2 onto clip 1
    np.testing.assert_array_equal(three._offset_reference(0, 1), alone)
    assert not np.allclose(alone, three._reference_prior("training", 0, 1))  # that prior includes clip 1 itself
    four = experiment.Experiment(group, experiment.Settings(inputs=("zero",), evaluate=("generation",)))
    np.testing.assert_array_equal(four._offset_reference(0, 1), four._reference_prior("training", 0, 1))
