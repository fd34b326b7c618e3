"""Long clips and large groups: time and peak memory of DTW, group alignment, identification, the experiment.

Run from the repository root::

    ./dev bench scaling                 # every case (the 16k-frame ones take minutes)
    ./dev bench scaling --quick         # 1k and 2k frames, groups of 2 and 4
    ./dev bench scaling --target        # also the group of 8 clips x 10k frames (memory target 1 GB)

Every case runs in a fresh child process (one at a time, ``--timeout`` seconds each), which
reports its wall time, its CPU time (user + system; growth exponents use it, as wall time
depends on the machine's load), the peak of memory traced by ``tracemalloc`` (numpy's
buffers included) and its peak resident set size (RSS, the interpreter and libraries included).

Data: DTW and identification get 93 channels (the paper's pose vector) made of a few
smooth periodic components; DTW compares the same motion performed at two speeds (T and
1.05 T frames) with different smooth time warps (up to 5 % of the length; a stress case
20 %) and 1 % noise, so it has warping to find; identification uses a one-channel
input (pose-distance-like). Group alignment (``core.signals.GroupAlignment``: the DTW
distance matrix and medoid, then the average input of clip 0) and the whole experiment
(``core.experiment.run``, the paper's four inputs, automatic blocks) run on groups from
``core.synthetic`` (29 joints: 90 channels). Band "auto" is ``core.limits.auto_band``; its
accuracy cost is the DTW distance and the warping path compared with the unconstrained
ones on the same pair (path difference: mean and largest |j_band(i) - j_full(i)| over
the path's frames i, in frames).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from core import dtw, experiment, limits, signals, synthetic, sysid  # noqa: E402

N_CHANNELS = 93
FRAMES = (1000, 2000, 4000, 8000, 16000)
GROUP_SIZES = (2, 4, 8, 16)
GROUP_FRAMES = 1000
TARGET = (8, 10000)  # clips, frames: the group that must stay within 1 GB


def pose_signals(n_frames: int, seed: int, warp: float = 0.05, cycles: float | None = None) -> np.ndarray:
    """(n_frames, 93): one motion (the same for every seed) of ``cycles`` periods (default one per
    120 frames), time-warped per seed by up to ``warp`` of its length, with 1 % noise."""
    motion, rng = np.random.default_rng(0), np.random.default_rng(seed)
    cycles = n_frames / 120.0 if cycles is None else cycles
    t = np.linspace(0.0, 1.0, n_frames)
    phase = cycles * (t + warp * np.sin(2 * np.pi * (t * rng.uniform(1, 3) + rng.uniform())))
    components = np.stack([np.sin(2 * np.pi * k * phase + motion.uniform(0, 2 * np.pi)) for k in (1, 2, 3)], 1)
    values = components @ motion.normal(size=(3, N_CHANNELS)) * 20.0
    return values + 0.01 * values.std() * rng.normal(size=values.shape)


def _group(n_clips: int, n_frames: int):
    return synthetic.make_group("walk", n_clips, n_frames=(n_frames, n_frames), seed=1)


def run_dtw(n_frames: int, band: str, path_file: str, warp: float = 0.05) -> dict:
    x, y = pose_signals(n_frames, 1, warp), pose_signals(int(n_frames * 1.05), 2, warp, cycles=n_frames / 120.0)
    radius = limits.resolve_band(band, max(len(x), len(y))) if band == "auto" else None
    distance, path = dtw.dtw(x, y, band=radius)
    np.save(path_file, path)
    return {"distance": distance, "band": radius}


def run_identify(n_frames: int) -> dict:
    y = pose_signals(n_frames, 3)
    u = np.linalg.norm(y - y[0], axis=1, keepdims=True)
    model = sysid.identify(y, u / u.max())
    return {"order": model.n_states, "horizon": model.diagnostics["horizon"], "fit": model.diagnostics["fit"]}


def run_alignment(n_clips: int, n_frames: int) -> dict:
    group = _group(n_clips, n_frames)
    band = limits.resolve_band("auto", n_frames)
    alignment = signals.GroupAlignment(group, band=band)
    medoid = alignment.medoid
    alignment.input_for("average", 0)
    return {"medoid": int(medoid), "band": band}


def run_experiment(n_clips: int, n_frames: int) -> dict:
    result = experiment.run(_group(n_clips, n_frames))
    return {"mean_rmse_deg": float(np.mean([item.rotation_rmse_deg for item in result.results.values()]))}


CASES = {"dtw": run_dtw, "identify": run_identify, "alignment": run_alignment, "experiment": run_experiment}


def run_target(n_clips: int, n_frames: int) -> dict:
    """The whole experiment step by step, printing the measurements so far after every step (see bench_target)."""
    started = time.perf_counter()
    runner = experiment.Experiment(_group(n_clips, n_frames), experiment.Settings())
    for done, message in runner.steps():
        print(json.dumps({"done": done, "total": runner.n_steps, "step": message, **_so_far(started)}), flush=True)
    return {"done": runner.n_steps, "total": runner.n_steps}


def _so_far(started: float) -> dict:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return {"seconds": time.perf_counter() - started, "cpu_s": usage.ru_utime + usage.ru_stime,
            "traced_mb": tracemalloc.get_traced_memory()[1] / 2 ** 20,
            "rss_mb": usage.ru_maxrss * 1024 / 2 ** 20}  # ru_maxrss: KiB on Linux


CASES["target"] = run_target


def child(case: str, arguments: list) -> None:
    """Run one case in this process and print its measurements as one JSON line."""
    warnings.simplefilter("ignore", sysid.IdentificationWarning)
    tracemalloc.start()
    started = time.perf_counter()
    facts = CASES[case](*arguments)
    print(json.dumps({**_so_far(started), **facts}))


def measure(case: str, arguments: list, timeout: float, *, partial: bool = False) -> dict | None:
    """The child's last JSON line; None on timeout, or with ``partial`` its last line so far."""
    command = [sys.executable, __file__, "--child", case, json.dumps(arguments)]
    with tempfile.TemporaryFile("w+") as output:
        process = subprocess.Popen(command, stdout=output, stderr=subprocess.PIPE, text=True)
        peak_rss_mb = 0.0
        try:
            _, stderr = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            peak_rss_mb = _peak_rss_mb(process.pid)  # the step in progress may have used more than the last report
            process.kill()
            process.communicate()
            if not partial:
                return None
            stderr = ""
        if process.returncode not in (0, -9):  # -9: killed at the timeout
            raise SystemExit(f"scaling: case {case} {arguments} failed:\n{stderr.strip()}")
        output.seek(0)
        lines = output.read().strip().splitlines()
    facts = json.loads(lines[-1]) if lines else None
    if facts is not None and process.returncode == -9:
        facts["rss_mb"] = max(facts["rss_mb"], peak_rss_mb)
    return facts


def _peak_rss_mb(pid: int) -> float:
    """VmHWM (peak resident set size) of a running process [MiB] (Linux)."""
    with open(f"/proc/{pid}/status") as status:
        line = next(line for line in status if line.startswith("VmHWM:"))
    return int(line.split()[1]) / 1024


def _row(label: str, facts: dict | None, extra: str = "") -> str:
    if facts is None:
        return f"{label:<34} {'(timed out)':>10}"
    return (f"{label:<34} {facts['seconds']:>9.2f} {facts.get('cpu_s', float('nan')):>8.2f} "
            f"{facts['traced_mb']:>10.0f} {facts['rss_mb']:>9.0f}  {extra}")


def _growth(previous, current, frames_ratio) -> str:
    """Exponent k of CPU time ~ frames^k between two sizes (CPU time: wall time varies with the machine's load)."""
    if previous is None or current is None or previous.get("cpu_s", 0) <= 0 or "cpu_s" not in current:
        return ""
    return f"CPU time ~ frames^{np.log(current['cpu_s'] / previous['cpu_s']) / np.log(frames_ratio):.2f}"


def bench_dtw(frames, timeout) -> None:
    print("\nDTW, two clips of T and 1.05 T frames x 93 channels (dtw with path)")
    print(f"{'case':<34} {'seconds':>9} {'CPU s':>8} {'traced MB':>10} {'RSS MB':>9}")
    previous = {}
    with tempfile.TemporaryDirectory() as folder:
        for n in frames:
            paths = {}
            for band in ("none", "auto") if limits.auto_band(int(n * 1.05)) is not None else ("none",):
                path_file = str(Path(folder) / f"{band}-{n}.npy")
                facts = measure("dtw", [n, band, path_file], timeout)
                extra = _growth(previous.get(band), facts, 2.0) if previous.get(band) else ""
                if facts is not None:
                    paths[band] = (facts, np.load(path_file))
                    extra += f"  band {facts['band']}" if band == "auto" else ""
                print(_row(f"T = {n}, band {band}", facts, extra))
                previous[band] = facts
            if len(paths) == 2 and paths["auto"][0]["band"] is not None:
                print("    band cost: " + _band_cost(paths["none"], paths["auto"]))
        for n in [n for n in frames if 2000 < n <= 8000][-1:]:  # a stress case: warps of 20 % of the length
            runs = {}
            for band in ("none", "auto"):
                path_file = str(Path(folder) / f"stress-{band}-{n}.npy")
                facts = measure("dtw", [n, band, path_file, 0.2], timeout)
                if facts is not None:
                    runs[band] = (facts, np.load(path_file))
            if len(runs) == 2:
                print(f"    band cost, T = {n} with time warps up to 20 % of the length: "
                      + _band_cost(runs["none"], runs["auto"]))


def _band_cost(full, banded) -> str:
    (full_facts, full_path), (band_facts, band_path) = full, banded
    increase = band_facts["distance"] / full_facts["distance"] - 1.0
    n = max(full_path[:, 0].max(), band_path[:, 0].max()) + 1
    mean_j = [np.bincount(p[:, 0], weights=p[:, 1], minlength=n) / np.bincount(p[:, 0], minlength=n)
              for p in (full_path, band_path)]
    difference = np.abs(mean_j[0] - mean_j[1])
    return (f"distance +{100 * increase:.3f} %, path difference mean {difference.mean():.2f} / "
            f"max {difference.max():.1f} frames")


def bench_identify(frames, timeout) -> None:
    print("\nIdentification, 93 outputs, 1 input, automatic order and horizon (sysid.identify)")
    print(f"{'case':<34} {'seconds':>9} {'CPU s':>8} {'traced MB':>10} {'RSS MB':>9}")
    previous = None
    for n in frames:
        facts = measure("identify", [n], timeout)
        extra = _growth(previous, facts, 2.0)
        if facts is not None:
            extra = f"order {facts['order']}, horizon {facts['horizon']}  " + extra
        print(_row(f"T = {n}", facts, extra))
        previous = facts


def bench_groups(sizes, n_frames, timeout) -> None:
    print(f"\nGroup alignment, synthetic walks of {n_frames} frames x 90 channels (GroupAlignment: "
          "distance matrix, medoid, average input)")
    print(f"{'case':<34} {'seconds':>9} {'CPU s':>8} {'traced MB':>10} {'RSS MB':>9}")
    for k in sizes:
        print(_row(f"{k} clips", measure("alignment", [k, n_frames], timeout)))


def bench_experiment(frames, timeout) -> None:
    print("\nWhole experiment, 2 synthetic walks of T frames, the paper's four inputs, automatic blocks")
    print(f"{'case':<34} {'seconds':>9} {'CPU s':>8} {'traced MB':>10} {'RSS MB':>9}")
    previous = None
    for n in frames:
        facts = measure("experiment", [2, n], timeout)
        print(_row(f"T = {n}", facts, _growth(previous, facts, 2.0)))
        previous = facts


def bench_target(timeout) -> None:
    k, n = TARGET
    print(f"\nTarget: a group of {k} clips x {n} frames, whole experiment (paper's four inputs), peak <= 1 GB")
    print(f"{'case':<34} {'seconds':>9} {'CPU s':>8} {'traced MB':>10} {'RSS MB':>9}")
    facts = measure("target", [k, n], timeout, partial=True)
    if facts is None:
        print(_row(f"{k} clips x {n} frames", None))
        return
    verdict = "within 1 GB" if facts["rss_mb"] <= 1024 else "ABOVE 1 GB"
    steps = f"after {facts['done']} of {facts['total']} steps" + ("" if facts["done"] == facts["total"] else
                                                                    " (timed out: peak so far)")
    print(_row(f"{k} clips x {n} frames", facts, f"{verdict}, {steps}"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--child", nargs=2, metavar=("CASE", "JSON"), help=argparse.SUPPRESS)
    parser.add_argument("--quick", action="store_true", help="1k and 2k frames, groups of 2 and 4")
    parser.add_argument("--only", default="dtw,identify,groups,experiment",
                        help="comma-separated parts: dtw, identify, groups, experiment")
    parser.add_argument("--target", action="store_true", help="also the group of 8 clips x 10k frames")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per case (default 900)")
    args = parser.parse_args(argv)
    if args.child:
        child(args.child[0], json.loads(args.child[1]))
        return 0
    frames, sizes = (FRAMES[:2], GROUP_SIZES[:2]) if args.quick else (FRAMES, GROUP_SIZES)
    parts = args.only.split(",")
    if "dtw" in parts:
        bench_dtw(frames, args.timeout)
    if "identify" in parts:
        bench_identify(frames, args.timeout)
    if "groups" in parts:
        bench_groups(sizes, GROUP_FRAMES, args.timeout)
    if "experiment" in parts:
        bench_experiment(frames, args.timeout)
    if args.target:
        bench_target(args.timeout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
