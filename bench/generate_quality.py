"""What an animator would see of Generate's clips, beside the source and beside Blender's own way.

Usage::

    .venv/core-py311/bin/python bench/generate_quality.py                 # the CMU walks and the HDM05 jogs
    .venv/core-py311/bin/python bench/generate_quality.py --groups cmu --evaluations generation

For each shared group with a walk or jog (the four CMU walks in ``../shared/mocap/cmu``, the three
HDM05 ``jogLeftCircle4StepsRstart`` clips), the core's default experiment (``--inputs``, default
pose_distance; reference poses trimmed) gives the medoid's model of each ``--evaluations``. Each
mode (extend 3 cycles, time 2, scale 1.5, transfer onto the clip farthest in length) generates with
the guard's permission to go outside (:mod:`core.envelope`), so every clip is scored; ``guard``
says whether Generate would have refused it. Keep Feet Planted is on, as by default. Blender's own
ways are computed on the same arrays, as the F-curve operations would: the Cycles modifier with
offset on the root's locations (repeat: the clip's keys again every ``n - 1`` frames), the keys
stretched (linear interpolation), the rotation F-curves scaled about their mean, the source DTW-retimed onto the target
(:func:`core.dtw.warp_path` on the rotations).

Columns (:class:`core.locomotion.Quality`): foot skate [leg lengths/s], foot float [leg lengths
above the source's ground], root height drift [leg lengths/s], heading drift [deg/s], travel
speed [leg lengths/s], the 99.9th-percentile per-frame joint rotation change [deg/frame], and the
share of frames outside the group's envelope by :data:`core.envelope.STRICT`.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from core import bvh, dtw, envelope, experiment, locomotion  # noqa: E402
from core import generate as gen  # noqa: E402
from core.generate import sample  # noqa: E402
from core.motion import LOCATION  # noqa: E402

MOCAP = next((folder / "shared" / "mocap" for folder in (REPO_ROOT.parent, REPO_ROOT.parent.parent)
              if (folder / "shared" / "mocap").is_dir()), REPO_ROOT.parent / "shared" / "mocap")
GROUPS = {"cmu": ("cmu", "*.bvh"), "hdm05": ("hdm05/bvh", "*jogLeftCircle4StepsRstart*.bvh")}
COLUMNS = ("foot_skate", "foot_float", "height_drift", "heading_drift", "travel_speed", "jump", "outside")
HEADINGS = ("skate", "float", "h.drift", "heading", "travel", "jump99.9", "outside")


def read_group(name: str) -> list:
    folder, pattern = GROUPS[name]
    paths = sorted((MOCAP / folder).glob(pattern))
    if not paths:
        raise SystemExit(f"generate_quality: no clips {pattern} in {MOCAP / folder}")
    return [bvh.read_bvh(path) for path in paths]


def blender_way(mode: str, source, target, n_frames: int):
    """The clip Blender's own F-curve operation gives for ``mode`` (see the module docstring)."""
    values = source.values
    if mode == "extend":
        times = np.arange(n_frames)
        period = source.n_frames - 1
        offset = np.where([c.property == LOCATION and c.bone in source.root_bones for c in source.channels],
                          values[-1] - values[0], 0.0)
        return source.with_values(values[times % period] + np.outer(times // period, offset))
    if mode == "time":
        return source.with_values(sample(values, np.arange(n_frames) * (source.n_frames - 1) / (n_frames - 1)))
    if mode == "scale":
        rotations = source.rotation_mask
        scaled = values.copy()
        scaled[:, rotations] = values[:, rotations].mean(axis=0) + 1.5 * (values[:, rotations]
                                                                         - values[:, rotations].mean(axis=0))
        return source.with_values(scaled)
    features = [np.degrees(clip.unwrapped().values[:, clip.rotation_mask]) for clip in (source, target)]
    path = dtw.warp_path(*features)
    first = np.unique(path[:, 1], return_index=True)[1]  # the first source frame each target frame maps to
    return target.with_values(source.unwrapped().values[path[first, 0]])


def score(motion, legs, ground, group_envelope) -> dict:
    quality = locomotion.quality(motion, legs, ground).as_dict()
    quality["outside"] = float(group_envelope.violations(motion, envelope.STRICT)[0].mean())
    return quality


def bench_group(name: str, inputs: tuple, evaluations: tuple) -> list:
    group = read_group(name)
    settings = experiment.Settings(inputs=inputs, evaluate=("reconstruction", "generation"))
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = experiment.Experiment(group, settings)
        for _ in run.steps():
            pass
    result, clips = run.result, run.group
    print(f"{name}: experiment {time.perf_counter() - started:.0f} s, medoid {result.medoid}", flush=True)
    source_name = result.medoid or clips[0].name
    source_clip = clips[[c.name for c in clips].index(source_name)]
    target = max((c for c in clips if c.name != source_name), key=lambda c: abs(c.n_frames - source_clip.n_frames))
    legs = locomotion.legs_of(source_clip.skeleton, source_name)
    ground = locomotion.ground_heights(source_clip, legs)
    group_envelope = envelope.Envelope.of(clips)
    rows = [(name, "source", source_name, "", score(source_clip, legs, ground, group_envelope))]
    modes = {"extend": "extend:3", "time": "time:2", "scale": "scale:1.5", "transfer": f"transfer:{target.name}"}
    lengths = {}  # frames of each mode's clip, for Blender's way of making as many
    for kind in inputs:
        for evaluation in evaluations:
            source = gen.source_model(result, source_name, kind, evaluation)
            own = result.get(source_name, kind, evaluation).input
            for mode, text in modes.items():
                try:
                    generated = gen.generate(source, gen.build_input(text, source, group, own_input=own), group,
                                             allow_outside_envelope=True)
                except ValueError as error:  # a mode this clip cannot take (a jog of fewer than two cycles)
                    print(f"{name}: {mode} {kind}/{evaluation}: {error}", flush=True)
                    continue
                guard = "refused" if "outside_envelope" in generated.metadata else "ok"
                lengths[mode] = generated.n_frames
                rows.append((name, f"{mode} {kind}/{evaluation[:3]}", generated.name, guard,
                             score(generated, legs, ground, group_envelope)))
    for mode in lengths:
        way = blender_way(mode, source_clip, target, lengths[mode])
        rows.append((name, f"{mode} blender", way.name, "", score(way, legs, ground, group_envelope)))
    if "transfer" in modes:
        rows.append((name, "transfer target", target.name, "", score(target, legs, ground, group_envelope)))
    return rows


def print_table(rows: list) -> None:
    print(f"{'group':6} {'what':28} {'guard':7} " + " ".join(f"{h:>9}" for h in HEADINGS))
    for group, what, _, guard, values in rows:
        cells = " ".join(f"{values[c] * 100:>8.1f}%" if c == "outside" else f"{values[c]:>9.3f}" for c in COLUMNS)
        print(f"{group:6} {what:28} {guard:7} {cells}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--groups", default="cmu,hdm05", help="comma-separated: cmu, hdm05")
    parser.add_argument("--inputs", default="pose_distance", help="input kinds of the models (comma-separated)")
    parser.add_argument("--evaluations", default="reconstruction,generation",
                        help="whose models: reconstruction (the clip's own), generation (the other clips')")
    args = parser.parse_args(argv)
    for name in args.groups.split(","):
        print_table(bench_group(name.strip(), tuple(args.inputs.split(",")), tuple(args.evaluations.split(","))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
