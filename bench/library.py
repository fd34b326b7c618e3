"""Library throughput on Dask: groups per minute with 1 and 2 workers, scheduler overhead, worker memory.

Usage::

    ./dev bench library                              # synthetic library (core.synthetic groups)
    ./dev bench library --mocap ../shared/mocap      # also the real clips, arranged as a library

Every figure is measured in this run. Throughput excludes the cluster's start-up (printed
separately). The scheduler overhead is the wall time per task of many empty tasks on the
2-worker cluster. Peak memory is each worker process's maximum resident set size after the
run (it includes the interpreter, numpy, scipy and Dask). The projection for the full CMU
library uses the seconds per clip measured on the real CMU clips (with ``--mocap``) or on
synthetic clips at 30 fps, and the parallel efficiency measured here.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import resource
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from distributed import Client, LocalCluster  # noqa: E402

from core import owned_output, synthetic  # noqa: E402
from core.experiment import Settings  # noqa: E402
from motion_library import layout, runner  # noqa: E402
from motion_library.group_task import GroupOptions  # noqa: E402

CMU_CLIPS = 2500  # the CMU database's clip count, as the library issue states it
CLUSTER_CORES = 64
EMPTY_TASKS = 2000
MOCAP_MAX_ORDER = 12  # as in the README command; the automatic order is chosen by held-out error up to it
HDM05_NAME = re.compile(r"HDM_(?P<actor>[a-z]+)_(?P<action>.+)_(?P<take>\d+)_\d+$")


def write_synthetic_library(root: Path, n_groups: int, n_clips: int, frames: tuple[int, int], fps: float) -> Path:
    for index in range(n_groups):
        action = synthetic.ACTIONS[index % len(synthetic.ACTIONS)]
        synthetic.write_sample_group(root / f"{action}_{index:03d}", actions=(action,), n_performers=n_clips,
                                     n_frames=frames, fps=fps, seed=index)
    return root


def write_manifest(rows, path: Path) -> Path:
    path.write_text("group,file\n" + "".join(f"{group},{file}\n" for group, file in rows))
    return path


def cmu_rows(mocap: Path) -> list[tuple[str, Path]]:
    return [("cmu_walk", f) for f in sorted((mocap / "cmu").glob("*.bvh"))]


def hdm05_rows(mocap: Path) -> list[tuple[str, Path]]:
    """One group per HDM05 action, once from the BVH files and once from the ASF + AMC originals."""
    by_action = defaultdict(list)
    for folder, kind in ((mocap / "hdm05" / "bvh", "bvh"), (mocap / "hdm05" / "asf_amc", "amc")):
        for clip in sorted(folder.glob(f"*.{kind}")):
            match = HDM05_NAME.match(clip.stem)
            by_action[f"hdm05_{kind}_{match['action']}"].append(clip)
            if kind == "amc":
                by_action[f"hdm05_{kind}_{match['action']}"].append(folder / f"HDM_{match['actor']}.asf")
    return [(group, f) for group, files in sorted(by_action.items()) for f in sorted(set(files))]


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def _noop(index: int) -> int:
    return index


def timed_run(groups, options: GroupOptions, out: Path, workers: int) -> dict:
    """One library run on a fresh LocalCluster; figures of that run."""
    started = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        start_up = time.perf_counter() - started
        with owned_output.hold(out, "bench/library.py"):
            jobs, kept = runner.prepare(groups, options, out)
            began = time.perf_counter()
            outcome = runner.run_library(client, jobs, kept, options, out, progress=False)
            wall = time.perf_counter() - began
        peaks = sorted(client.run(_peak_rss_mib).values())
        overhead = None
        if workers == 2:
            began = time.perf_counter()
            client.gather(client.map(_noop, range(EMPTY_TASKS), pure=False))
            overhead = (time.perf_counter() - began) / EMPTY_TASKS
    entries = outcome.document["groups"]
    task_seconds = sum(e["seconds"] for e in entries)
    return {"workers": workers, "groups": len(entries), "failed": len(outcome.failed), "wall": wall,
            "start_up": start_up, "task_seconds": task_seconds, "clips": sum(e["clips"] or 0 for e in entries),
            "cpu_seconds": sum(e.get("cpu_seconds", 0.0) for e in entries), "load": os.getloadavg()[0],
            "peaks": peaks, "empty_task_overhead": overhead,
            "in_run_overhead": (wall * workers - task_seconds) / max(1, len(entries))}


def print_table(runs: list[dict]) -> None:
    """CPU share: the groups' CPU time over (wall x workers); below 1 when other processes take the cores."""
    print(f"{'workers':>7} {'groups':>6} {'wall [s]':>9} {'groups/min':>10} {'start-up [s]':>12} "
          f"{'task wall [s]':>13} {'task CPU [s]':>12} {'CPU share':>9} {'load avg':>8} {'peak RSS/worker [MiB]':>22}")
    for run in runs:
        per_minute = 60 * run["groups"] / run["wall"]
        peaks = ", ".join(f"{p:.0f}" for p in run["peaks"])
        share = run["cpu_seconds"] / (run["wall"] * run["workers"])
        print(f"{run['workers']:>7} {run['groups']:>6} {run['wall']:>9.1f} {per_minute:>10.1f} "
              f"{run['start_up']:>12.1f} {run['task_seconds'] / run['groups']:>13.2f} "
              f"{run['cpu_seconds'] / run['groups']:>12.2f} {share:>9.0%} {run['load']:>8.1f} {peaks:>22}")


def projection(cpu_per_clip: float, efficiency: float, source: str) -> str:
    """The full CMU library on a cluster, from CPU seconds per clip (contention on this machine inflates wall time)."""
    one_core = CMU_CLIPS * cpu_per_clip / 3600
    ideal = one_core / CLUSTER_CORES
    return (f"projection: {CMU_CLIPS} CMU clips x {cpu_per_clip:.1f} CPU s per clip ({source}) = {one_core:.1f} h of "
            f"one core; {CLUSTER_CORES} single-threaded workers: {60 * ideal:.1f} min evenly spread, "
            f"{60 * ideal / efficiency:.1f} min at the parallel efficiency measured here ({efficiency:.0%}), "
            "plus the cluster start-up and the largest group's time at the end")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--groups", type=int, default=24, help="synthetic groups (24)")
    parser.add_argument("--clips", type=int, default=4, help="clips per synthetic group (4)")
    parser.add_argument("--frames", type=int, nargs=2, default=(240, 320), metavar=("LOW", "HIGH"),
                        help="frames per synthetic clip (240 320: 8-11 s at 30 fps, like a real take; much shorter "
                             "groups measure the per-task overhead rather than the cluster)")
    parser.add_argument("--order", default="8", help="model order per block for the synthetic runs (8)")
    parser.add_argument("--mocap", type=Path, help="the shared mocap folder (cmu/, hdm05/), run as a library")
    args = parser.parse_args(argv)
    synthetic_options = GroupOptions(Settings(order="auto" if args.order == "auto" else int(args.order)))
    with tempfile.TemporaryDirectory(prefix="motion-lds-library-bench-") as scratch:
        scratch = Path(scratch)
        groups = layout.groups_from_folder(write_synthetic_library(scratch / "library", args.groups, args.clips,
                                                                   tuple(args.frames), 30.0))
        print(f"synthetic library: {len(groups)} groups x {args.clips} clips, {args.frames[0]}-{args.frames[1]} "
              f"frames at 30 fps, paper's four inputs, order {args.order} per block")
        runs = [timed_run(groups, synthetic_options, scratch / f"out-{w}", w) for w in (1, 2)]
        print_table(runs)
        speed_up = runs[0]["wall"] / runs[1]["wall"]
        cpu_speed_up = (runs[0]["wall"] / runs[0]["cpu_seconds"]) / (runs[1]["wall"] / runs[1]["cpu_seconds"])
        print(f"speed-up 2 workers / 1 worker: {speed_up:.2f}x wall (goal >= 1.7x); {cpu_speed_up:.2f}x in "
              f"CPU time per wall second (what the cluster obtained from the cores; {os.cpu_count()} cores, "
              f"load average {os.getloadavg()[0]:.1f})")
        print(f"scheduler overhead: {1e3 * runs[1]['empty_task_overhead']:.2f} ms per empty task "
              f"({EMPTY_TASKS} tasks, 2 workers); in the library run {runs[1]['in_run_overhead']:.2f} s per group "
              "(worker time not spent in a group's task)")
        cpu_per_clip, source = runs[0]["cpu_seconds"] / runs[0]["clips"], "synthetic clips at 30 fps"
        if args.mocap:
            measured = mocap_runs(args.mocap.resolve(), scratch)
            if measured is not None:
                cpu_per_clip, source = measured, f"the 4 CMU walks, 120 fps, --max-order {MOCAP_MAX_ORDER}"
        print(projection(cpu_per_clip, min(1.0, speed_up / 2), source))
    return 0


def mocap_runs(mocap: Path, scratch: Path) -> float | None:
    """The shared clips as two libraries (CMU BVH: --skip-frames 1; HDM05: none), default settings up to
    :data:`MOCAP_MAX_ORDER`, 2 workers; returns the CMU walks' CPU seconds per clip."""
    cpu_per_clip = None
    for name, rows, skip in (("cmu", cmu_rows(mocap), 1), ("hdm05", hdm05_rows(mocap), 0)):
        if not rows:
            continue
        groups = layout.groups_from_manifest(write_manifest(rows, scratch / f"{name}.csv"))
        out = scratch / f"out-{name}"
        run = timed_run(groups, GroupOptions(Settings(max_order=MOCAP_MAX_ORDER), skip_frames=skip), out, 2)
        print(f"\nshared mocap, {name} (default settings, --max-order {MOCAP_MAX_ORDER}, --skip-frames {skip}, "
              f"2 workers): {run['groups']} groups, "
              f"{run['clips']} clips, {run['failed']} failed, wall {run['wall']:.1f} s, "
              f"peak RSS per worker {', '.join(f'{p:.0f}' for p in run['peaks'])} MiB")
        for entry in json.loads((out / "library.json").read_text())["groups"]:
            print(f"  {entry['name']:<36} {entry['status']:>6} {entry['clips'] or 0:>3} clips "
                  f"{entry['seconds']:>7.1f} s wall {entry.get('cpu_seconds', 0):>7.1f} s CPU  {entry['error'] or ''}")
            if entry["name"] == "cmu_walk" and entry["status"] == "ok":
                cpu_per_clip = entry["cpu_seconds"] / entry["clips"]
    return cpu_per_clip


if __name__ == "__main__":
    sys.exit(main())
