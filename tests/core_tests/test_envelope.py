"""core.envelope and core.locomotion: a source clip's envelope, the guard on generated clips, feet and drift."""

import numpy as np
import pytest

from core import envelope, experiment, locomotion, synthetic
from core import generate as gen
from core.motion import LOCATION


@pytest.fixture(scope="module")
def walk():
    return [synthetic.make_motion("walk", performer=k, n_frames=150, seed=3) for k in range(3)]


def _column(clip, bone, prop, index):
    return [k for k, c in enumerate(clip.channels) if (c.bone, c.property, c.index) == (bone, prop, index)][0]


def test_a_clip_is_inside_its_own_envelope(walk):
    for clip in walk:
        outside, found = envelope.Envelope.of(clip).violations(clip)
        assert not outside.any() and found == []
        assert envelope.guard(clip, envelope.Envelope.of(clip), "own") is clip


def test_a_bone_turned_beyond_its_range_is_refused_naming_mode_frame_and_bone(walk):
    clip = walk[0]
    values = clip.values.copy()
    column = _column(clip, "lThigh", "rotation_euler", 0)
    values[40:60, column] += np.radians(np.linspace(0.0, 90.0, 20))  # a smooth turn, well past the margin
    bent = clip.with_values(values)
    with pytest.raises(ValueError, match=r"^scale 2: frame (4[1-9]|5\d): bone 'lThigh' turns \d+ deg beyond its "
                                         r"range in clip 'walk_performer1' \(margin 45 deg\); \d+% of the 150"):
        envelope.guard(bent, envelope.Envelope.of(clip), "scale 2")
    kept = envelope.guard(bent, envelope.Envelope.of(clip), "scale 2", allow=True)
    assert kept.metadata["outside_envelope"].startswith("scale 2: frame")
    assert 0.01 < kept.metadata["outside_share"] < 20 / 150 + 1e-9
    np.testing.assert_array_equal(kept.values, bent.values)


def test_a_few_frames_outside_are_tolerated_and_a_pop_or_a_rising_root_is_not():
    clip = synthetic.make_motion("walk", n_frames=400, seed=3)
    source = envelope.Envelope.of(clip)
    values = clip.values.copy()
    values[70, _column(clip, "rShin", "rotation_euler", 0)] += np.radians(60.0)  # one pop: 2 frames, under 1 %
    assert envelope.guard(clip.with_values(values), source, "time 2") is not None
    values[70:78, _column(clip, "rShin", "rotation_euler", 0)] += np.radians(120.0)
    with pytest.raises(ValueError, match="^time 2: frame 71: bone 'rShin' turns"):
        envelope.guard(clip.with_values(values), source, "time 2")
    legs = locomotion.legs_of(clip.skeleton, clip.name)
    risen = clip.values.copy()
    vertical = locomotion.root_vertical(clip, legs)
    risen += np.outer(np.linspace(0.0, 0.5 * legs.leg_length, clip.n_frames), vertical)
    with pytest.raises(ValueError, match="the root is 0.\\d\\d leg lengths outside its height range"):
        envelope.guard(clip.with_values(risen), source, "extend 3 cycles")


def test_a_divergent_generation_is_refused_and_kept_only_when_allowed(walk):
    result = experiment.run(walk, inputs=("sine",), order=2, representation="euler")
    source = gen.source_model(result, walk[0].name, "sine")
    driving = gen.scaled(source, walk, 5.0)
    with pytest.raises(ValueError, match="^scale 5: frame \\d+: .*outside the source's envelope"):
        gen.generate(source, driving, walk)
    kept = gen.generate(source, driving, walk, allow_outside_envelope=True)
    assert kept.metadata["outside_share"] > envelope.TOLERANCE
    # far beyond the source clips (core.guard: an unstable model or huge gains) is never kept
    with pytest.raises(ValueError, match="^generate scale 40: generated frame \\d+, bone .*far outside"):
        gen.generate(source, gen.scaled(source, walk, 40.0), walk, allow_outside_envelope=True)


def test_legs_feet_and_up_of_the_synthetic_skeleton(walk):
    skeleton = walk[0].skeleton
    legs = locomotion.legs_of(skeleton, "walk")
    names = [skeleton.bone_names[k] for k in legs.feet]
    assert names == ["lFoot", "lToe", "rFoot", "rToe"]
    np.testing.assert_array_equal(legs.up, [0.0, 1.0, 0.0])  # the synthetic rig stands on Y
    assert legs.lateral @ np.array([1.0, 0.0, 0.0]) > 0.99  # its left is +X
    assert 80.0 < legs.leg_length < 95.0  # [cm] hip head to toe height


def test_foot_skate_rises_by_the_speed_of_an_added_root_slide(walk):
    clip = walk[0]
    legs = locomotion.legs_of(clip.skeleton, clip.name)
    before = locomotion.quality(clip, legs)
    assert np.isfinite(before.foot_skate) and before.jump > 0
    # slide the whole body sideways at 0.5 leg lengths/s: the planted feet slide with it
    lateral = np.array([1.0 if (c.bone == "hip" and c.property == LOCATION and c.index == 0) else 0.0
                        for c in clip.channels])
    seconds = np.arange(clip.n_frames) / clip.fps
    slid = clip.with_values(clip.values + np.outer(0.5 * legs.leg_length * seconds, lateral))
    after = locomotion.quality(slid, legs)
    assert after.foot_skate == pytest.approx(np.hypot(before.foot_skate, 0.5), abs=0.25)
    assert after.foot_skate > before.foot_skate + 0.2
    assert after.heading_drift == pytest.approx(before.heading_drift, abs=1e-9)


def test_the_strict_margins_measure_what_the_guard_lets_pass(walk):
    clip = walk[0]
    values = clip.values.copy()
    values[:, _column(clip, "lShldr", "rotation_euler", 2)] += np.radians(30.0)  # 30 deg out: measured, not refused
    shifted = clip.with_values(values)
    source = envelope.Envelope.of(clip)
    assert source.violations(shifted, envelope.STRICT)[0].mean() > 0.5
    assert not source.violations(shifted, envelope.GUARD)[0].any()
    assert envelope.guard(shifted, source, "transfer") is shifted


def test_keep_feet_planted_stops_a_sliding_foot_and_leaves_the_swing_alone(walk):
    from core import feet

    clip = walk[0]
    legs = locomotion.legs_of(clip.skeleton, clip.name)
    ground = locomotion.ground_heights(clip, legs)
    lateral = np.array([1.0 if (c.bone == "hip" and c.property == LOCATION and c.index == 0) else 0.0
                        for c in clip.channels])
    seconds = np.arange(clip.n_frames) / clip.fps
    slid = clip.with_values(clip.values + np.outer(0.3 * legs.leg_length * seconds, lateral))
    planted = feet.keep_feet_planted(slid, legs, ground)
    before, after = locomotion.quality(slid, legs, ground), locomotion.quality(planted, legs, ground)
    assert after.foot_skate < 0.5 * before.foot_skate
    assert after.jump < 1.5 * before.jump  # no pops where the pins fade in and out
    # only the legs' hip, knee and ankle bones move
    changed = np.flatnonzero(np.abs(planted.values - slid.values).max(axis=0) > 1e-9)
    bones = {clip.channels[k].bone for k in changed}
    assert bones and bones <= {"lThigh", "lShin", "lFoot", "rThigh", "rShin", "rFoot"}, bones
