"""Interactive speed: the default run on the four shared CMU walks, this tree against a baseline commit.

Usage::

    .venv/core-py311/bin/python bench/interactive.py                 # baseline 1a1f38f, 3 runs each
    .venv/core-py311/bin/python bench/interactive.py --repeats 1 --baseline <commit>

The run is ``experiment.run`` with default settings and the paper's four inputs on the CMU walks in
``../shared/mocap/cmu`` (first frame skipped), in the core alone: reconstruction (goal: at most
``RECONSTRUCTION_GOAL`` s) and reconstruction and generation (goal: at most ``BOTH_GOAL`` s). The
baseline commit is checked out once with ``git worktree add`` into ``--baseline-dir`` and imported in
a subprocess; every run is a fresh process, baseline and this tree alternating so that the load of a
shared machine falls on both alike. It prints the median seconds of each and their ratio, every mean
error beside the baseline's with the largest relative difference over all (clip, input) cells, and
the top five of a cProfile of this tree (both evaluations, by internal time).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
MOCAP = next((folder / "shared" / "mocap" for folder in (REPO_ROOT.parent, REPO_ROOT.parent.parent)
              if (folder / "shared" / "mocap").is_dir()), REPO_ROOT.parent / "shared" / "mocap")
BASELINE_COMMIT = "1a1f38f"  # the commit of the measurements (7.4 s and 24.2 s on a quiet machine)
RECONSTRUCTION_GOAL = 1.5  # [s]
BOTH_GOAL = 5.0  # [s]
EVALUATIONS = {"reconstruction": ("reconstruction",), "both": ("reconstruction", "generation")}
PROFILE_ROWS = 5
ERROR_FLOOR = 1e-3  # [deg] below any figure reported: a clip that is its own input (the medoid) has ~1e-13

# One run in a fresh interpreter: argv = tree, mocap folder, evaluations, profile (0/1); prints JSON.
_RUN = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
from pathlib import Path
from core import bvh, experiment
group = [bvh.read_bvh(p, skip_frames=1) for p in sorted(Path(sys.argv[2]).glob("*.bvh"))]
evaluations = tuple(sys.argv[3].split(","))
profile = sys.argv[4] == "1"
if profile:
    import cProfile, io, pstats
    profiler = cProfile.Profile()
    profiler.enable()
started = time.perf_counter()
result = experiment.run(group, evaluate=evaluations)
seconds = time.perf_counter() - started
out = {"seconds": seconds, "errors": {}, "means": {}, "baselines": result.mean_baselines()}
for evaluation in evaluations:
    table = result.results if evaluation == "reconstruction" else result.generated
    out["means"][evaluation] = result.mean_rotation_rmse(evaluation)
    out["errors"][evaluation] = {f"{clip}|{kind}": [item.rotation_rmse_deg, item.geodesic_rmse_deg,
                                                    item.root_position_error] for (clip, kind), item in table.items()}
if profile:
    profiler.disable()
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(int(sys.argv[5]))
    out["profile"] = text.getvalue()
print(json.dumps(out))
"""


def baseline_tree(commit: str, folder: Path) -> Path:
    """A checkout of ``commit`` at ``folder`` (``git worktree add`` when it is not there yet)."""
    if not (folder / "core" / "experiment.py").is_file():
        subprocess.run(["git", "-C", str(REPO_ROOT), "worktree", "add", "--detach", str(folder), commit],
                       check=True, capture_output=True)
    return folder


def run_once(tree: Path, evaluations: tuple, profile: bool = False) -> dict:
    command = [sys.executable, "-c", _RUN, str(tree), str(MOCAP / "cmu"), ",".join(evaluations),
               "1" if profile else "0", str(PROFILE_ROWS)]
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def largest_difference(baseline: dict, current: dict) -> float:
    """The largest relative difference of any cell's rotation, geodesic or root error, or of a baseline
    (relative to at least ``ERROR_FLOOR``)."""
    worst = max((abs(a - b) / max(abs(a), ERROR_FLOOR) for name in baseline["baselines"]
                 for a, b in [(baseline["baselines"][name], current["baselines"][name])]), default=0.0)
    for evaluation, cells in baseline["errors"].items():
        for cell, values in cells.items():
            for a, b in zip(values, current["errors"][evaluation][cell]):
                worst = max(worst, abs(a - b) / max(abs(a), ERROR_FLOOR))
    return worst


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE_COMMIT, help="commit to compare with")
    parser.add_argument("--baseline-dir", type=Path, default=Path(tempfile.gettempdir()) / "perf-baseline",
                        help="where the baseline is checked out (kept for the next run)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each tree and goal, alternating")
    args = parser.parse_args(argv)
    trees = {"baseline": baseline_tree(args.baseline, args.baseline_dir), "current": REPO_ROOT}
    seconds = {(tree, goal): [] for tree in trees for goal in EVALUATIONS}
    last = {}
    for repeat in range(args.repeats):
        for goal, evaluations in EVALUATIONS.items():
            for tree, folder in trees.items():
                last[(tree, goal)] = run_once(folder, evaluations)
                seconds[(tree, goal)].append(last[(tree, goal)]["seconds"])
                print(f"run {repeat + 1}/{args.repeats} {goal:>14} {tree:>8}: {seconds[(tree, goal)][-1]:7.2f} s",
                      flush=True)
    print(f"\nmedian wall seconds of {args.repeats} run(s) each (baseline {args.baseline}, this tree), "
          "core only, CMU walks x 4 inputs")
    print(f"{'goal':<30}{'baseline':>10}{'now':>10}{'ratio':>8}{'goal':>8}")
    for goal, limit in (("reconstruction", RECONSTRUCTION_GOAL), ("both", BOTH_GOAL)):
        before, now = (statistics.median(seconds[(tree, goal)]) for tree in trees)
        label = "reconstruction" if goal == "reconstruction" else "reconstruction + generation"
        print(f"{label:<30}{before:>10.2f}{now:>10.2f}{before / now:>7.1f}x{limit:>7.1f}s")
    baseline, current = last[("baseline", "both")], last[("current", "both")]
    print("\nmean rotation RMSE [deg], baseline / now")
    for evaluation, means in baseline["means"].items():
        now = current["means"][evaluation]
        row = "  ".join(f"{kind} {value:.4f} / {now[kind]:.4f}" for kind, value in means.items())
        print(f"  {evaluation}: {row}")
    row = "  ".join(f"{name} {value:.4f} / {current['baselines'][name]:.4f}"
                    for name, value in baseline["baselines"].items())
    print(f"  no-model baselines: {row}")
    print(f"  largest relative difference of any cell (rotation, geodesic, root) or baseline: "
          f"{largest_difference(baseline, current):.2e}")
    profile = run_once(REPO_ROOT, EVALUATIONS["both"], profile=True)["profile"]
    print(f"\nprofile of this tree, both evaluations, top {PROFILE_ROWS} by internal time")
    print("\n".join(line for line in profile.splitlines() if line.strip() and "function calls" not in line
                    and "Ordered by" not in line and "List reduced" not in line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
