"""core.guard: generated motion stays finite and near its sources, or generation is refused naming mode, frame, bone."""

import dataclasses
import re

import numpy as np
import pytest

from core import experiment, guard, synthetic
from core import generate as gen
from core.lds import LDS
from core.motion import Channel, Motion


@pytest.fixture(scope="module")
def group():
    return synthetic.make_group("walk", 3, n_frames=(70, 80), seed=4)


@pytest.fixture(scope="module")
def source(group):
    result = experiment.run(group, inputs=("sine",), order=2, evaluate=("reconstruction",),
                            representation="euler", warm_frames=6)
    return gen.source_model(result, group[0].name, "sine"), result.get(group[0].name, "sine", "reconstruction").input


def _with_model(source, **matrices):
    model = source.model
    fields = {name: getattr(model, name) for name in ("A", "B", "C", "D", "x0", "output_offset", "input_offset")}
    changed = LDS(**{**fields, **matrices}, dt=model.dt, diagnostics=model.diagnostics)
    return dataclasses.replace(source, model=changed)


def _radius(a, radius):
    return a * radius / max(abs(np.linalg.eigvals(a)))


@pytest.mark.parametrize("change", [
    lambda s: {"A": _radius(s.model.A, 2.0)},  # 3.5e73 deg written before the guard
    lambda s: {"A": _radius(s.model.A, 1.05)},  # 5.6e3 deg
    lambda s: {"B": np.full_like(s.model.B, 1e99)},  # 8e97 deg from a stable A
], ids=["radius 2", "radius 1.05", "B 1e99"])
def test_a_runaway_model_is_refused_naming_mode_frame_and_bone(source, group, change):
    model, own = source
    runaway = _with_model(model, **change(model))
    driving = gen.retimed(runaway, group, 3.0, own_input=own)
    with pytest.raises(ValueError, match=r"^generate time 3: generated frame \d+, bone '\w+': "
                                         r"(location|rotation_euler)\[[012]\] is "):
        gen.generate(runaway, driving, group)


def test_the_own_model_generates_inside_the_guard_rails(source, group):
    # guard.py's rails (finite, not absurd) only: the stricter envelope check has its own tests, and this
    # order-4 model of short synthetic walks bends a shin beyond the source's range at time 3
    model, own = source
    for driving in (gen.retimed(model, group, 3.0, own_input=own), gen.scaled(model, group, 2.0, own_input=own)):
        generated = gen.generate(model, driving, group, allow_outside_envelope=True)
        assert generated.n_frames == driving.values.shape[0]


CHANNELS = (Channel("root", "location", 0), Channel("root", "rotation_euler", 2))


def _sources(n_frames=10):
    ramp = np.linspace(-1.0, 1.0, n_frames)
    return [Motion("a", np.column_stack([5 * ramp, 0.2 * ramp]), CHANNELS, 30.0)]


def test_the_envelope_grows_with_the_clip_and_has_a_floor():
    # location half-range 5, rotation half-range 0.2 (below the floor pi/2): allowed 50 and 15.7 around 0
    guard.check_generated(np.array([[49.0, 15.0]]), CHANNELS, _sources(), "m")
    with pytest.raises(ValueError, match=r"^generate m: generated frame 2, bone 'root': location\[0\] is 51"):
        guard.check_generated(np.array([[0.0, 0.0], [51.0, 0.0]]), CHANNELS, _sources(), "m")
    with pytest.raises(ValueError, match=r"rotation_euler\[2\] is 16"):
        guard.check_generated(np.array([[0.0, 16.0]]), CHANNELS, _sources(), "m")
    guard.check_generated(np.full((20, 2), [99.0, 31.0]), CHANNELS, _sources(), "m")  # twice as long: twice as far


def test_non_finite_values_are_refused_and_unknown_channels_only_for_that():
    values = np.array([[0.0, 0.0], [np.inf, 0.0]])
    with pytest.raises(ValueError, match=r"generated frame 2, bone 'root': location\[0\] is inf: .*overflowed"):
        guard.check_generated(values, CHANNELS, _sources(), "m")
    other = (Channel("tail", "location", 0), Channel("tail", "rotation_euler", 0))
    guard.check_generated(np.array([[1e50, -1e50]]), other, _sources(), "m")


@pytest.mark.parametrize("text", ["time:1e12", "reference:median:1e14", "reference:median:100000000000000",
                                  "sine:period=40,cycles=1e12", "pose_distance:cycles=1e9,period=40",
                                  "extend:1000000", "time:nan"])
def test_modes_beyond_the_frame_limit_are_refused_before_any_work(text):
    with pytest.raises(ValueError, match=rf"^generation mode '{re.escape(text)}' would make .* frames, more than "
                                         r"the limit of 1,000,000 frames$"):
        guard.check_mode_length(text, 500)


@pytest.mark.parametrize("text", ["time:2", "extend:3", "reference:median:400", "sine:period=40,cycles=5",
                                  "scale:1e12", "transfer:other", "sine:period=x,cycles=5"])
def test_modes_within_the_limit_pass(text):
    guard.check_mode_length(text, 500)
