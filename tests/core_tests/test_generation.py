"""Generation (leave one performer out), the no-model baselines and orders chosen by validation."""

import numpy as np
import pytest

from core import baselines, dtw, experiment, metrics, rotations, signals, synthetic, sysid, validation

WARM = 6


@pytest.fixture(scope="module")
def group(walk_group):
    return walk_group


@pytest.fixture(scope="module")
def generated(group):
    return experiment.run(group, inputs=("average", "sine"), order=2, evaluate=("reconstruction", "generation"),
                          warm_frames=WARM, model="group")


def test_every_clip_is_generated_and_scored_after_its_warm_frames(group, generated):
    assert set(generated.generated) == {(c.name, k) for c in group for k in ("average", "sine")}
    for clip in group:
        for kind in ("average", "sine"):
            item = generated.get(clip.name, kind, "generation")
            assert item.evaluation == "generation" and item.warm_frames == WARM
            assert clip.name not in item.trained_on and len(item.trained_on) == len(group) - 1
            expected = metrics.rotation_rmse_per_frame(clip, item.reconstruction)
            np.testing.assert_allclose(item.per_frame_rotation_rmse_deg, expected)
            assert item.rotation_rmse_deg == pytest.approx(expected[WARM:].mean())
            assert np.isfinite(item.reconstruction.values).all()
        assert set(generated.baselines[clip.name]) == set(baselines.BASELINES)


def test_held_out_clip_never_shapes_its_own_model(group):
    """Replacing the held-out clip's motion after its warm frames changes neither the model nor the baselines
    that generate it: both come from the other clips only."""
    changed = list(group)
    values = group[0].values.copy()
    values[WARM:] = group[2].values[:1].mean(axis=0) + 0.3 * np.sin(np.arange(values.shape[0] - WARM))[:, None]
    changed[0] = group[0].with_values(values)
    options = dict(inputs=("sine",), order=2, evaluate=("generation",), warm_frames=WARM, model="group")
    first, second = experiment.run(group, **options), experiment.run(changed, **options)
    a, b = first.get(group[0].name, "sine", "generation").model, second.get(group[0].name, "sine", "generation").model
    for name in ("A", "B", "C", "D", "output_offset"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_allclose(first.baselines[group[0].name]["mean_pose"].prediction.values,
                               second.baselines[group[0].name]["mean_pose"].prediction.values)
    # but the other clips' generations, which train on clip 0, do change
    c = first.get(group[1].name, "sine", "generation").model
    d = second.get(group[1].name, "sine", "generation").model
    assert not np.allclose(c.C, d.C)


def test_mean_pose_baseline_is_the_other_clips_mean(group):
    prediction = baselines.mean_pose(group, 1)
    others = np.concatenate([signals._input_units(c) for k, c in enumerate(group) if k != 1])
    assert prediction.shape == (group[1].n_frames, group[1].n_channels)
    location = ~group[1].rotation_mask
    np.testing.assert_allclose(prediction[0, location], others[:, location].mean(axis=0))
    # rotations: the mean orientation, so the same pose written on another Euler branch changes nothing
    flipped = [group[0].with_values(group[0].values.copy())] + list(group[1:])
    layout = rotations.EulerLayout.of(group[0])
    x, y, z = (flipped[2].values[:, layout.columns[0, i]] for i in range(3))
    values = flipped[2].values.copy()
    a, b, c = ("XYZ".index(axis) for axis in layout.orders[0])
    other = np.stack([x, y, z], axis=1)
    other[:, a] += np.pi
    other[:, b] = np.pi - other[:, b]
    other[:, c] += np.pi
    values[:, layout.columns[0]] = other
    flipped[2] = group[2].with_values(values)
    np.testing.assert_allclose(baselines.mean_pose(flipped, 1), prediction, atol=1e-9)
    assert np.ptp(prediction, axis=0).max() == 0.0


def test_warped_baselines_come_from_the_other_clips(group):
    alignment = signals.GroupAlignment(group)
    for target in range(len(group)):
        others = signals.GroupAlignment([clip for k, clip in enumerate(group) if k != target])
        median = baselines.predict_onto("warped_median", others, group[target])
        np.testing.assert_allclose(median, others.warped_onto("median", group[target]))
        assert alignment.medoid_for(target, exclude_target=True) != target
    with pytest.raises(ValueError, match="unknown baseline 'copy'"):
        baselines.predict_onto("copy", signals.GroupAlignment(group[1:]), group[0])


def test_baselines_onto_a_held_out_clip_use_only_the_other_clips(group):
    others = signals.GroupAlignment(group[1:])
    np.testing.assert_allclose(baselines.predict_onto("mean_pose", others, group[0]), baselines.mean_pose(group, 0))
    average = baselines.predict_onto("warped_average", others, group[0])
    assert average.shape == (group[0].n_frames, group[0].n_channels) and np.isfinite(average).all()
    # the held-out clip brings only its timing: a whole-group alignment's warped reference of the
    # same kind differs, because its feature map and medoid include the held-out clip
    assert not np.allclose(average, signals.GroupAlignment(group).warped("average", 0, exclude_target=False))
    with pytest.raises(ValueError, match="unknown baseline 'copy'"):
        baselines.predict_onto("copy", others, group[0])


def test_per_clip_generation_uses_the_nearest_other_clip(group):
    result = experiment.run(group, inputs=("sine",), order=2, evaluate=("generation",), warm_frames=WARM,
                            model="per-clip")
    for target, clip in enumerate(group):
        others = [c for k, c in enumerate(group) if k != target]
        # distances in the other clips' own feature map: the held-out clip never shapes it
        distances = signals.GroupAlignment(others).distances_to(clip)
        assert distances.shape == (len(others),) and np.all(distances > 0)
        nearest = others[int(np.argmin(distances))]
        assert result.get(clip.name, "sine", "generation").trained_on == (nearest.name,)


def test_auto_model_is_per_clip_for_reconstruction_and_group_for_generation(group):
    result = experiment.run(group, inputs=("sine",), order=2, evaluate=("reconstruction", "generation"),
                            warm_frames=WARM)
    assert result.get(group[0].name, "sine").trained_on == (group[0].name,)
    assert result.get(group[0].name, "sine", "generation").trained_on == tuple(c.name for c in group[1:])


def test_auto_model_generates_three_clip_groups_with_the_nearest_clips_model(group):
    result = experiment.run(group[:3], inputs=("sine",), order=2, evaluate=("generation",), warm_frames=WARM)
    assert all(len(result.get(c.name, "sine", "generation").trained_on) == 1 for c in group[:3])
    assert experiment.Settings().model_for("generation", 4) == "group"
    assert experiment.Settings().model_for("generation", 3) == "per-clip"
    assert experiment.Settings(model="group").model_for("reconstruction", 3) == "group"


def test_group_model_reconstruction_gives_each_clip_its_own_x0(group):
    result = experiment.run(group, inputs=("sine",), order=2, model="group")
    first, second = (result.get(c.name, "sine") for c in group[:2])
    np.testing.assert_allclose(first.model.A, second.model.A)
    assert first.trained_on == tuple(c.name for c in group)
    assert not np.allclose(first.reconstruction.values[0], second.reconstruction.values[0])


def test_generation_refuses_small_groups_and_long_warm_ups(group):
    with pytest.raises(ValueError, match="generation .* needs at least 3"):
        experiment.run(group[:2], inputs=("sine",), evaluate=("generation",))
    shortest = min(group, key=lambda clip: clip.n_frames)
    with pytest.raises(ValueError, match=f"clip '{shortest.name}' has {shortest.n_frames} frames; warm frames"):
        experiment.run(group, inputs=("sine",), evaluate=("generation",), warm_frames=shortest.n_frames)


def _cuts_of_one_walk(starts=(0, 20, 45, 70), n_frames=150):
    """Clips cut from one long synthetic walk at other frames: one motion, each clip starting at another phase."""
    long = synthetic.make_motion("walk", performer=0, n_frames=max(starts) + n_frames + 10, seed=2)
    return [long.frames(s + 1, s + n_frames).with_values(long.values[s:s + n_frames], name=f"cut{s}")
            for s in starts]


@pytest.mark.parametrize("held_out", [1, 2])  # cut 20 and 45 frames into the walk: later than cut 0 begins
def test_the_open_alignment_matches_a_clip_cut_at_another_phase_from_its_first_frame(held_out):
    group = _cuts_of_one_walk()
    others = signals.GroupAlignment([clip for k, clip in enumerate(group) if k != held_out])
    own = signals._input_units(group[held_out])
    rotated = group[held_out].rotation_mask

    def start_error(alignment):  # RMSE [deg] of the first 15 frames, where the closed DTW is forced to frame 0
        warped = others.warped_onto("average", group[held_out], alignment=alignment)
        return np.sqrt(np.mean((warped - own)[:15, rotated] ** 2))

    assert start_error("open") < 0.5 * start_error("closed")
    with pytest.raises(ValueError, match="unknown alignment 'sideways'"):
        others.warped_onto("average", group[held_out], alignment="sideways")


def test_cycle_frames_finds_one_cycle_of_a_periodic_motion_and_none_in_a_one_way_one():
    rng = np.random.default_rng(4)
    t = np.arange(300)[:, None]
    walk = np.sin(2 * np.pi * t / 40 + np.arange(4)) + 0.05 * rng.standard_normal((300, 4))
    assert abs(signals.cycle_frames(walk) - 40) <= 1
    strides = walk + 0.8 * np.sin(2 * np.pi * t / 80)  # left and right steps differ: the cycle is two steps
    assert abs(signals.cycle_frames(strides) - 80) <= 2
    reach = np.column_stack([np.tanh((t[:, 0] - 150) / 30.0), np.exp(-((t[:, 0] - 120) / 50.0) ** 2)])
    assert signals.cycle_frames(reach) is None  # a grab or a squat: no cycle to extend by
    assert signals.cycle_frames(walk[:6]) is None


def test_a_periodic_reference_is_extended_by_its_own_cycle_so_an_earlier_phase_is_found():
    t = np.arange(200)[:, None]
    reference = np.sin(2 * np.pi * t / 40 + np.arange(3))
    clip = np.sin(2 * np.pi * (t - 15) / 40 + np.arange(3))  # begins 15 frames before the reference's phase
    extended, skip = signals._cyclic_extension(reference, 20)  # 20 frames free: not the next cycle's phase -15
    assert skip == 20 + 20 and len(extended) == 200 + 2 * 20
    warped = dtw.warp(extended, clip, skip=skip, centred=True)
    np.testing.assert_allclose(warped[:15], clip[:15], atol=1e-9)
    assert np.abs(warped - clip).mean() < 0.01
    assert np.abs(dtw.warp(reference, clip, skip=20, centred=True)[:15] - clip[:15]).max() > 0.3  # no cycle: stuck
    one_way = np.tanh(np.linspace(-2, 2, 200))[:, None] * np.ones(3)
    assert signals._cyclic_extension(one_way, 20)[0] is one_way


def test_alignment_auto_is_closed_in_reconstruction_and_open_in_generation_and_baselines_stay_closed(group):
    settings = experiment.Settings()
    assert (settings.alignment_for("reconstruction"), settings.alignment_for("generation")) == ("closed", "open")
    assert experiment.Settings(**experiment.PRESETS["paper"]).alignment_for("generation") == "closed"
    with pytest.raises(ValueError, match="unknown alignment 'sideways'"):
        experiment.Settings(alignment="sideways")
    runs = {alignment: experiment.run(group, inputs=("zero",), order=1, evaluate=("generation",), warm_frames=WARM,
                                      alignment=alignment) for alignment in ("closed", "open")}
    for clip in group:
        closed, opened = (runs[a].baselines[clip.name] for a in ("closed", "open"))
        for name in baselines.BASELINES:  # the no-model baselines are defined with the classic DTW
            np.testing.assert_array_equal(closed[name].per_frame_rotation_rmse_deg,
                                          opened[name].per_frame_rotation_rmse_deg)
    assert any(runs["closed"].get(c.name, "zero", "generation").rotation_rmse_deg
               != runs["open"].get(c.name, "zero", "generation").rotation_rmse_deg for c in group)


def test_tables_and_means_say_which_evaluation(generated):
    text = generated.format_table("generation")
    assert text.startswith("generation (held-out performer)") and "warped_average" in text
    assert generated.format_table("reconstruction").startswith("reconstruction (in-sample)")
    means = generated.mean_rotation_rmse("generation")
    assert set(means) == {"average", "sine"} and all(v > 0 for v in means.values())
    reconstructed_only = experiment.run(generated_group(), inputs=("sine",), order=2)
    with pytest.raises(ValueError, match="'generation' was not run"):
        reconstructed_only.get(reconstructed_only.clips[0], "sine", "generation")


def generated_group():
    return synthetic.make_group("walk", 3, n_frames=(40, 44), seed=1)


def _known_system_clips(order: int, n_clips: int, n_frames: int = 240, seed: int = 0):
    """Clips of one stable system of ``order`` states driven by different inputs, with 1 % output noise."""
    rng = np.random.default_rng(seed)
    poles = np.linspace(0.6, 0.95, order) * np.where(np.arange(order) % 2, -1, 1)
    A = np.diag(poles)
    B, C, D = rng.standard_normal((order, 1)), rng.standard_normal((6, order)), rng.standard_normal((6, 1))
    ys, us = [], []
    for _ in range(n_clips):
        u = rng.standard_normal((n_frames, 1))
        x, y = rng.standard_normal(order), np.empty((n_frames, 6))
        for t in range(n_frames):
            y[t] = C @ x + D @ u[t]
            x = A @ x + B @ u[t]
        ys.append(y + 0.01 * np.std(y) * rng.standard_normal(y.shape))
        us.append(u)
    return ys, us


@pytest.mark.parametrize("model", validation.MODELS)
def test_validated_order_recovers_a_known_system(model):
    ys, us = _known_system_clips(order=3, n_clips=3)
    choice = validation.choose_order(ys, us, model=model, warm_frames=10, rotation_columns=np.arange(6),
                                     candidates=(1, 2, 3, 4, 6))
    assert choice.order == 3
    assert choice.rule == ("leave-one-clip-out" if model == "group" else "cross-clip")
    assert set(choice.curve) == {1, 2, 3, 4, 6} and choice.curve[3] < 0.5 * choice.curve[2]


def test_one_clip_is_validated_on_its_held_out_tail():
    ys, us = _known_system_clips(order=2, n_clips=1, n_frames=400)
    choice = validation.choose_order(ys, us, model="group", warm_frames=10, rotation_columns=np.arange(6),
                                     candidates=(1, 2, 4))
    assert choice.rule == "held-out tail" and choice.order == 2


def test_warm_start_recovers_the_state_of_a_noise_free_clip():
    ys, us = _known_system_clips(order=2, n_clips=1, n_frames=200, seed=3)
    model = sysid.identify(ys[0], us[0], order=2)
    generated = validation.warm_start(model, ys[0], us[0], warm_frames=10)
    assert validation.held_out_error(ys[0], generated, np.arange(6), 10) < 0.05 * np.std(ys[0])


def test_identify_orders_equals_identify_at_each_order():
    ys, us = _known_system_clips(order=3, n_clips=2, n_frames=150, seed=2)
    models = sysid.identify_orders(ys, us, orders=(1, 3, 5))
    assert sorted(models) == [1, 3, 5]
    for n, model in models.items():
        alone = sysid.identify(ys, us, order=n, horizon=model.diagnostics["horizon"])
        np.testing.assert_allclose(model.simulate(us[0]), alone.simulate(us[0]))
    with pytest.raises(ValueError, match="orders must be"):
        sysid.identify_orders(ys, us, orders=())


def test_auto_order_is_validated_and_reported(group):
    result = experiment.run(group[:3], inputs=("sine",), evaluate=("generation",), warm_frames=WARM,
                            model="group", max_order=4)
    item = result.get(group[0].name, "sine", "generation")
    assert set(item.order_validation) == set(item.block_orders)
    for block, choice in item.order_validation.items():
        assert choice["rule"] == "held-out tail"  # two training clips: too few to leave one out
        assert max(choice["order"], 0) == item.block_orders[block]  # no model (-1) has no states either
        assert set(choice["curve"]) <= {"-1", "0", "1", "2", "3", "4"}  # -1: no model, 0: static, in generation


def _five_walks():
    return synthetic.make_group("walk", 5, n_frames=(60, 72), seed=5)


def test_five_clips_validate_on_nested_folds_whose_fits_serve_two_held_out_clips(monkeypatch):
    """From four training clips each validation fold is nested: it leaves out the held-out clip and one more,
    and the fold without {h, j} is the fold without {j, h}, so it is identified once for both held-out clips."""
    group = _five_walks()
    calls = []
    original = sysid.identify_orders

    def counted(ys, *args, **kwargs):
        calls.append(len(ys))
        return original(ys, *args, **kwargs)

    monkeypatch.setattr(experiment.sysid, "identify_orders", counted)
    result = experiment.run(group, inputs=("sine",), evaluate=("generation",), warm_frames=WARM, model="group",
                            max_order=4)
    n_blocks = len(result.get(group[0].name, "sine", "generation").block_orders)
    assert calls == [3] * (10 * n_blocks)  # C(5, 2) pairs of left-out clips per block, three training clips each
    for clip in group:
        for choice in result.get(clip.name, "sine", "generation").order_validation.values():
            assert choice["rule"] == "nested leave-one-clip-out"


def test_a_nested_fold_never_sees_the_clip_it_scores_nor_the_held_out_clip():
    """The models of the fold without {0, 1} score clip 1 for held-out clip 0: changing clip 0 or clip 1 after
    their warm frames changes none of them, and the fold's scored data are clip 1's."""
    group = _five_walks()

    def fold_models(clips):
        run = experiment.Experiment(clips, experiment.Settings(inputs=("sine",), evaluate=("generation",),
                                                               warm_frames=WARM, model="group", max_order=4))
        block, columns = next(iter(run.block_columns.items()))
        fold = run._nested_folds(0, "sine", block, columns, [1, 2, 3, 4])[0]
        return fold.fit([1, 2], dict(method="moesp", feedthrough=True, stable=True, horizon="auto",
                                     scaling="channel", ridge=0.0)), fold.scored[0][0]

    models, scored = fold_models(group)
    for changed_clip in (0, 1):
        values = group[changed_clip].values.copy()
        values[WARM:] += 5.0 * np.sin(np.arange(values.shape[0] - WARM) / 3.0)[:, None]
        changed = list(group)
        changed[changed_clip] = group[changed_clip].with_values(values)
        other_models, other_scored = fold_models(changed)
        for n in models:
            for name in ("A", "B", "C", "D", "output_offset"):
                np.testing.assert_allclose(getattr(models[n], name), getattr(other_models[n], name), err_msg=name)
        assert np.allclose(scored, other_scored) == (changed_clip == 0)  # clip 1's frames are the scored ones


def test_paper_preset_is_matlab_n4sid_on_raw_euler(group):
    settings = experiment.preset_settings("paper", inputs=("sine",))
    assert (settings.feedthrough, settings.order, settings.max_order, settings.unwrap) == (False, "hankel", 10, False)
    result = experiment.run_settings(group[:2], settings)
    for clip in group[:2]:
        item = result.get(clip.name, "sine")
        assert all(1 <= n <= 10 for n in item.block_orders.values())
        np.testing.assert_array_equal(item.model.D, 0.0)
    with pytest.raises(ValueError, match="unknown preset 'matlab'"):
        experiment.preset_settings("matlab")


def test_hankel_order_is_the_largest_singular_value_gap():
    ys, us = _known_system_clips(order=2, n_clips=1, n_frames=300, seed=4)
    model = sysid.identify(ys[0], us[0], order="gap", max_order=10)
    assert model.diagnostics["order_rule"] == "gap"
    s = np.asarray(model.diagnostics["singular_values"])
    assert model.n_states == sysid.singular_value_gap_order(s, 10)


def _with_posture(clip, degrees: float, seed: int):
    """The clip with a constant random posture offset of about ``degrees`` on every rotation channel."""
    values = clip.values.copy()
    rng = np.random.default_rng(seed)
    mask = clip.rotation_mask
    values[:, mask] += np.deg2rad(degrees) * rng.uniform(0.5, 1.0, size=mask.sum()) * rng.choice([-1, 1], mask.sum())
    return clip.with_values(values)


def test_performer_offset_learns_each_performers_posture_from_the_warm_frames():
    """Performers who differ by a constant posture: the warm offset removes most of it, the shrink
    factor is fitted on the training clips only, and reconstruction ignores the setting."""
    plain = synthetic.make_group("walk", 4, n_frames=(80, 90), seed=8)
    group = [_with_posture(clip, 12.0, seed) for seed, clip in enumerate(plain)]
    common = dict(inputs=("zero",), evaluate=("reconstruction", "generation"), warm_frames=WARM, order=2,
                  prior="average")
    without = experiment.run(group, performer_offset="none", **common)
    with_offset = experiment.run(group, performer_offset="warm", **common)
    assert with_offset.settings.as_dict()["performer_offset"] == "warm"
    before = without.mean_rotation_rmse("generation")["zero"]
    after = with_offset.mean_rotation_rmse("generation")["zero"]
    assert after < 0.7 * before
    assert with_offset.mean_rotation_rmse("reconstruction") == without.mean_rotation_rmse("reconstruction")
    run = experiment.Experiment(group, experiment.Settings(**common, performer_offset="warm"))
    for target in range(len(group)):
        shrink = run._offset_shrink(target)
        assert shrink.shape == (group[0].n_channels,) and np.all((shrink >= 0) & (shrink <= 1))
        assert shrink[group[0].rotation_mask][0] > 0.5  # the posture persists: most of it is kept
    with pytest.raises(ValueError, match="unknown performer offset 'style'"):
        experiment.Settings(performer_offset="style")


def test_static_order_competes_in_generation_only(group):
    settings = experiment.Settings()
    assert settings.candidate_orders("generation")[:2] == (validation.NULL_ORDER, validation.STATIC_ORDER) == (-1, 0)
    assert settings.candidate_orders("reconstruction")[0] == 1
    result = experiment.run(group, inputs=("average",), evaluate=("generation",), warm_frames=WARM, max_order=2)
    for clip in group:
        item = result.get(clip.name, "average", "generation")
        for block, choice in item.order_validation.items():
            assert "0" in choice["curve"] and item.block_orders[block] == max(choice["order"], 0)  # -1: no model
