"""Reconstruction (in-sample) against generation (held-out performer) on the shared mocap groups.

Usage::

    ./dev bench generation                          # the shared CMU walks and the HDM05 actions
    ./dev bench generation --groups cmu --orders auto,8 --models group
    ./dev bench generation --quick                  # auto order and the auto model only
    ./dev bench generation --synthetic-walks 5 --groups synthetic --models auto --orders auto \
        --inputs median,average,pose_distance,sine  # the cost goal: generation / reconstruction, 5 clips

For every group (the four CMU walks in ``../shared/mocap/cmu``, read with ``--skip-frames 1``;
each HDM05 action in ``../shared/mocap/hdm05/bvh``) and every model (auto, per-clip, group) and
order rule (auto = validated, and the fixed orders), with the core's default settings unless a
flag says otherwise, it prints the mean rotation RMSE [deg] per input
of reconstruction (each clip's own model: in-sample) and of generation (leave one performer out,
x0 from the first ``--warm-frames`` frames, which are not scored), beside the no-model baselines
(the other clips' mean pose, warped medoid, warped average), and the wall time of each evaluation.
The summary gives each group's best input against its best baseline, auto against the best
fixed order per input, and the first release's ``in-sample`` order rule against auto.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from core import bvh, experiment, synthetic  # noqa: E402

MOCAP = next((folder / "shared" / "mocap" for folder in (REPO_ROOT.parent, REPO_ROOT.parent.parent)
              if (folder / "shared" / "mocap").is_dir()), REPO_ROOT.parent / "shared" / "mocap")  # beside the checkout
HDM05_ACTIONS = ("grabHighR", "jogLeftCircle4StepsRstart", "squat1Reps")
SYNTHETIC_FPS, SYNTHETIC_SEED = 60.0, 3  # --synthetic-walks: the core's sample walks (5-8.7 s each)
FIXED_ORDERS = (2, 4, 8, 12, 16)


def shared_groups() -> dict:
    """{group name: (BVH paths, frames to skip)} of the shared mocap that exists here."""
    groups = {"cmu walks": (sorted((MOCAP / "cmu").glob("*.bvh")), 1)}
    for action in HDM05_ACTIONS:
        groups[f"hdm05 {action}"] = (sorted((MOCAP / "hdm05" / "bvh").glob(f"HDM_*_{action}_*.bvh")), 0)
    return {name: value for name, value in groups.items() if len(value[0]) >= experiment.MIN_GENERATION_CLIPS}


def load_group(files, skip):
    """The clips of one group: BVH files read with ``skip`` frames dropped, or (files = ("synthetic", n))
    ``n`` synthetic walks of the core's sample generator (issue 7's cost goal is for a 5-clip group, and
    no shared group has five clips)."""
    if files and files[0] == "synthetic":
        return synthetic.make_group("walk", files[1], fps=SYNTHETIC_FPS, seed=SYNTHETIC_SEED)
    return [bvh.read_bvh(f, skip_frames=skip) for f in files]


def run_case(group, options: dict, evaluation: str):
    started = time.perf_counter()
    result = experiment.run(group, evaluate=(evaluation,), **options)
    return result, time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--groups", default="", help="comma-separated substrings of group names (default: all)")
    parser.add_argument("--inputs", default="median,average,pose_distance,sine,zero")
    parser.add_argument("--models", default="auto,per-clip,group")
    parser.add_argument("--orders", default="auto," + ",".join(map(str, FIXED_ORDERS)) + ",in-sample")
    parser.add_argument("--warm-frames", type=int, default=experiment.DEFAULT_WARM_FRAMES)
    parser.add_argument("--prior", default=experiment.Settings.prior, choices=experiment.PRIORS)
    parser.add_argument("--performer-offset", default=experiment.Settings.performer_offset,
                        choices=experiment.PERFORMER_OFFSETS)
    parser.add_argument("--scaling", default=experiment.Settings.scaling, choices=experiment.sysid.SCALINGS)
    parser.add_argument("--representation", default=experiment.Settings.representation,
                        choices=experiment.signals.REPRESENTATIONS)
    parser.add_argument("--ridge", default=experiment.Settings.ridge,
                        help="B and D ridge penalty: none, auto (validated with the order) or a number >= 0")
    parser.add_argument("--null-candidate", action=argparse.BooleanOptionalAction,
                        default=experiment.Settings.null_candidate,
                        help="the order validation may also choose no model (the prior and performer offset alone)")
    parser.add_argument("--alignment", default=experiment.Settings.alignment,
                        choices=("auto",) + experiment.ALIGNMENTS,
                        help="how the references are DTW-aligned to a clip (the baselines always use the closed DTW)")
    parser.add_argument("--open-end-fraction", type=float, default=experiment.signals.OPEN_END_FRACTION,
                        help="a sweep of the open alignment's bound (core.signals.OPEN_END_FRACTION, set for this "
                             "run only): the share of the reference a clip may begin or end inside it")
    parser.add_argument("--synthetic-walks", type=int, default=0, metavar="N",
                        help="also run N synthetic walks (the cost of generation against reconstruction on a "
                             "5-clip group: --synthetic-walks 5 --groups synthetic --models auto --orders auto)")
    parser.add_argument("--offsets", default="",
                        help="comma-separated performer offsets: print, without any model, the warped average plus "
                             "each offset, and the oracle ceiling (see offset_diagnostic), then stop")
    parser.add_argument("--no-reconstruction", action="store_true", help="generation only")
    parser.add_argument("--quick", action="store_true", help="auto order and the group model only")
    args = parser.parse_args(argv)
    experiment.signals.OPEN_END_FRACTION = args.open_end_fraction
    groups = shared_groups()
    if args.synthetic_walks:
        groups[f"synthetic walks ({args.synthetic_walks})"] = (("synthetic", args.synthetic_walks), 0)
    wanted = [g for g in args.groups.split(",") if g]
    groups = {n: v for n, v in groups.items() if not wanted or any(w in n for w in wanted)}
    if not groups:
        print(f"bench generation: no shared mocap groups found under {MOCAP}", file=sys.stderr)
        return 2
    if args.offsets:
        offset_diagnostic(groups, args.offsets.split(","), args.warm_frames, args.alignment)
        return 0
    inputs = tuple(args.inputs.split(","))
    models = ("auto",) if args.quick else tuple(args.models.split(","))
    orders = ["auto"] if args.quick else [int(o) if o.isdigit() else o for o in args.orders.split(",")]
    evaluations = ("generation",) if args.no_reconstruction else ("reconstruction", "generation")
    print(f"mean rotation RMSE [deg]; reconstruction is in-sample, generation is held-out performer "
          f"(x0 from {args.warm_frames} warm frames, not scored); prior {args.prior}, "
          f"representation {args.representation}, performer offset {args.performer_offset}, scaling {args.scaling}, "
          f"ridge {args.ridge}, null candidate {args.null_candidate}, alignment {args.alignment} "
          f"(open ends {args.open_end_fraction:g} of the reference)")
    header = f"{'group':28} {'model':9} {'order':9} {'evaluation':15}" + "".join(f"{k:>14}" for k in inputs)
    summary = []
    for name, (files, skip) in groups.items():
        group = load_group(files, skip)
        print(f"\n{name}: {len(group)} clips, frames {[c.n_frames for c in group]}, {group[0].n_channels} channels")
        print(header + f"{'seconds':>10}")
        for model in models:
            table = {}
            for order in orders:
                options = dict(inputs=inputs, order=order, model=model, warm_frames=args.warm_frames,
                               prior=args.prior, representation=args.representation,
                               performer_offset=args.performer_offset, scaling=args.scaling,
                               ridge=_ridge(args.ridge), null_candidate=args.null_candidate,
                               alignment=args.alignment)
                for evaluation in evaluations:
                    result, seconds = run_case(group, options, evaluation)
                    means = result.mean_rotation_rmse(evaluation)
                    table[(order, evaluation)] = (means, seconds)
                    print(f"{name:28} {model:9} {str(order):9} {evaluation:15}"
                          + "".join(f"{means[k]:>13.2f}°" for k in inputs) + f"{seconds:>10.1f}", flush=True)
                    if evaluation == "generation" and (order, model) == (orders[0], models[0]):
                        baselines = result.mean_baselines()
                        print(f"{name:28} {'baseline':9} {'-':9} {'generation':15}"
                              + "".join(f"{b}={v:.2f}° " for b, v in baselines.items()))
                        summary.append((name, "baselines", baselines))
            summary.append((name, model, table))
    _print_summary(summary, inputs, orders)
    return 0


def offset_diagnostic(groups: dict, offsets, warm_frames: int, alignment: str) -> None:
    """Generation (held-out) error of the warped-average prior plus each performer offset with no model at all,
    beside the prior alone and an **oracle** constant offset (the held-out clip's own mean deviation over its
    scored frames: it uses the held-out clip, so it is a ceiling for any constant offset, never a result).
    The prior is aligned as ``alignment`` says; "baseline" is the closed-DTW warped average baseline."""
    print(f"generation (held-out), no model: warped average + performer offset, mean rotation RMSE [deg], "
          f"{warm_frames} warm frames (not scored), alignment {alignment} "
          f"(open ends {experiment.signals.OPEN_END_FRACTION:g})")
    for name, (files, skip) in groups.items():
        group = load_group(files, skip)
        cells = {}
        for offset in offsets:
            run = experiment.Experiment(group, experiment.Settings(inputs=("zero",), evaluate=("generation",),
                                                                   warm_frames=warm_frames, performer_offset=offset,
                                                                   alignment=alignment))
            scores = [[_score(run, t, run._prior("held-out", t, t))] for t in range(len(group))]
            if offset == offsets[0]:
                for t, row in enumerate(scores):
                    reference = run._reference_prior("held-out", t, t)
                    oracle = run._deviation("held-out", t, t, reference)[warm_frames:].mean(axis=0)
                    baseline = run._baselines(t)["warped_average"].rotation_rmse_deg
                    row += [baseline, _score(run, t, reference), _score(run, t, reference + oracle)]
                means = np.mean(scores, axis=0)
                cells["baseline"], cells["prior alone"], cells["oracle offset"] = means[1], means[2], means[3]
            cells[offset] = float(np.mean([row[0] for row in scores]))
        print(f"{name:34}" + "  ".join(f"{k} {v:.2f}" for k, v in cells.items()), flush=True)


def _score(run, target: int, values) -> float:
    """Mean rotation RMSE [deg] after the warm frames of identification-unit ``values`` of clip ``target``."""
    clip, chart = run.group[target], run._fold("held-out", target)[0]
    motion = clip.with_values(experiment._from_identification_units(clip, values, chart))
    return float(experiment.metrics.rotation_rmse_per_frame(clip, motion)[run.settings.warm_frames:].mean())


def _ridge(text: str):
    """The --ridge value as Settings takes it: "none", "auto" or a float."""
    return text if text in experiment.RIDGES else float(text)


def _print_summary(summary, inputs, orders) -> None:
    """The best input against the best baseline, auto against the best fixed order (generation), and the
    cost of generation against reconstruction."""
    fixed = [o for o in orders if isinstance(o, int)]
    baselines = {name: values for name, model, values in summary if model == "baselines"}
    print("\nbest input (auto order) against the best no-model baseline (generation, held-out):")
    for name, model, table in summary:
        if model == "baselines" or ("auto", "generation") not in table or name not in baselines:
            continue
        auto = table[("auto", "generation")][0]
        kind = min(inputs, key=lambda k: auto[k])
        baseline = min(baselines[name], key=baselines[name].get)
        bar = baselines[name][baseline]
        print(f"{name:28} {model:9} {kind} {auto[kind]:.2f} vs {baseline} {bar:.2f}: "
              f"{100 * (1 - auto[kind] / bar):+.1f} % better")
    if fixed:
        print("\nauto order against the best fixed order in", fixed, "(generation, held-out):")
    for name, model, table in summary:
        if model == "baselines" or ("auto", "generation") not in table:
            continue
        auto, auto_seconds = table[("auto", "generation")]
        line = f"{name:28} {model:9}"
        for kind in inputs if fixed else ():
            best = min(table[(o, "generation")][0][kind] for o in fixed if (o, "generation") in table)
            line += f" {kind}: {auto[kind]:.2f} vs {best:.2f} ({100 * (auto[kind] / best - 1):+.0f} %)"
        if ("in-sample", "generation") in table:
            old = table[("in-sample", "generation")][0]
            line += "; in-sample rule / auto: " + ", ".join(f"{old[k] / auto[k]:.1f}x" for k in inputs)
        if ("auto", "reconstruction") in table:
            line += f"; time generation / reconstruction {auto_seconds / table[('auto', 'reconstruction')][1]:.2f}"
        if line.strip() != f"{name:28} {model:9}".strip():
            print(line)


if __name__ == "__main__":
    sys.exit(main())
