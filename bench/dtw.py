"""Benchmark core.dtw against dtaidistance (C) and tslearn (numba): time, distance and path agreement.

Run from the repository root with the bench environment::

    .venv/bench/bin/python bench/dtw.py            # full run
    .venv/bench/bin/python bench/dtw.py --quick    # smoke run

Cases are what the method runs: single pairs at 93 channels (long clips, one with a band), a
short pair with few channels, a group of 8 clips of 150-300 frames at 9, 20, 45 and 93 channels
(its distance matrix, and the matrix with the paths of all 28 pairs), and DBA's alignments of an
average against 8 clips. Ratios are peer time / our time, measured in the same run: the median of
a few repeats, the contenders called round-robin. dtaidistance (C) and tslearn (numba) run on one
core (dtaidistance's ``distance_matrix_fast`` with ``parallel=False``), so by default BLAS is
limited to one thread too (``--blas-threads 0`` leaves it as configured). Times are CPU time of
this process by default: every contender runs in it on one thread, and on a shared machine the
wall clock also counts the time other processes hold the core (``--clock wall`` measures that).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from dtaidistance import dtw_ndim  # noqa: E402
from tslearn.metrics import dtw as tslearn_dtw  # noqa: E402
from tslearn.metrics import dtw_path as tslearn_dtw_path

from core.dtw import distance_matrix, dtw, dtw_distance, dtw_pairs  # noqa: E402  (needs the repository root)

RELATIVE_TOLERANCE = 1e-6
GOAL_RATIO = 1.5  # the goal: at least this much faster than dtaidistance (C) on every case
GROUP_SIZE = 8
GROUP_FRAMES = (150, 300)
CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}


def interleaved_medians(functions, repeats: int, clock):
    """Median seconds and last result of each function, called round-robin ``repeats`` times.

    Round-robin so that load from other processes on this shared machine hits every contender alike.
    """
    times = [[] for _ in functions]
    results = [None] * len(functions)
    for _ in range(repeats):
        for index, function in enumerate(functions):
            start = clock()
            results[index] = function()
            times[index].append(clock() - start)
    return [statistics.median(t) for t in times], results


# --- contenders: each returns a list of distances, or a list of (distance, path) -------------

def window(band):
    return {} if band is None else {"window": band + 1}  # dtaidistance window = our radius + 1


def constraint(band):
    return {} if band is None else {"global_constraint": "sakoe_chiba", "sakoe_chiba_radius": band}


def ours_paths(pairs, band):
    return dtw_pairs(pairs, band=band) if len(pairs) > 1 else [dtw(*pairs[0], band=band)]


def ours_distances(pairs, band):
    return [dtw_distance(x, y, band=band) for x, y in pairs]


def dtaidistance_paths(pairs, band):
    # C dtw_warping_path_ndim: compact warping-paths matrix + C backtracking; the fastest path
    # entry point (warping_paths expands to the full matrix, then backtracks in Python).
    results = []
    for x, y in pairs:
        path, distance = dtw_ndim.warping_path(x, y, use_c=True, include_distance=True, **window(band))
        results.append((distance, np.asarray(path, dtype=np.intp)))
    return results


def dtaidistance_distances(pairs, band):
    # distance_fast = C with pruning by the Euclidean upper bound (exact); faster than plain use_c=True
    return [dtw_ndim.distance_fast(x, y, **window(band)) for x, y in pairs]


def tslearn_paths(pairs, band):
    results = []
    for x, y in pairs:
        path, distance = tslearn_dtw_path(x, y, **constraint(band))
        results.append((distance, np.asarray(path, dtype=np.intp)))
    return results


def tslearn_distances(pairs, band):
    return [tslearn_dtw(x, y, **constraint(band)) for x, y in pairs]


def upper(matrix):
    return list(matrix[np.triu_indices(len(matrix), 1)])


def group_contenders(group, band):
    """Distance matrix, and matrix plus the paths of all pairs, of one group."""
    pairs = [(group[a], group[b]) for a in range(len(group)) for b in range(a + 1, len(group))]

    def ours_matrix_and_paths():
        results = dtw_pairs(pairs, band=band)
        matrix = np.zeros((len(group), len(group)))
        matrix[np.triu_indices(len(group), 1)] = [distance for distance, _ in results]
        return results

    def dtai_matrix_and_paths():
        dtw_ndim.distance_matrix_fast(group, parallel=False, **window(band))
        return dtaidistance_paths(pairs, band)

    distances = {
        "ours": lambda: upper(distance_matrix(group, band=band)),
        "dtai distance_matrix_fast": lambda: upper(dtw_ndim.distance_matrix_fast(group, parallel=False,
                                                                                  **window(band))),
        "dtai distance_matrix (C)": lambda: upper(dtw_ndim.distance_matrix(group, use_c=True, **window(band))),
        "tslearn dtw": lambda: tslearn_distances(pairs, band),
    }
    paths = {
        "ours": ours_matrix_and_paths,
        "dtai matrix_fast + warping_path": dtai_matrix_and_paths,
        "tslearn dtw_path": lambda: tslearn_paths(pairs, band),
    }
    return distances, paths


def pair_contenders(x, y, band):
    pairs = [(x, y)]
    distances = {"ours": lambda: ours_distances(pairs, band),
                 "dtai distance_fast": lambda: dtaidistance_distances(pairs, band),
                 "tslearn dtw": lambda: tslearn_distances(pairs, band)}
    paths = {"ours": lambda: ours_paths(pairs, band),
             "dtai warping_path": lambda: dtaidistance_paths(pairs, band),
             "tslearn dtw_path": lambda: tslearn_paths(pairs, band)}
    return distances, paths


def dba_contenders(average, group, band):
    pairs = [(average, member) for member in group]
    return {"ours": lambda: ours_paths(pairs, band),
            "dtai warping_path": lambda: dtaidistance_paths(pairs, band),
            "tslearn dtw_path": lambda: tslearn_paths(pairs, band)}


# --- checks and the table ---------------------------------------------------------------------

def compare(reference, other):
    """'ok' or what differs between two lists of distances or of (distance, path)."""
    notes = []
    for ours, theirs in zip(reference, other):
        if isinstance(ours, tuple):
            (d_ours, p_ours), (d_theirs, p_theirs) = ours, theirs
            if p_ours.shape != p_theirs.shape or not np.array_equal(p_ours, p_theirs):
                notes.append(f"path differs ({len(set(map(tuple, p_ours)) ^ set(map(tuple, p_theirs)))} cells)")
        else:
            d_ours, d_theirs = ours, theirs
        if not np.isclose(d_theirs, d_ours, rtol=RELATIVE_TOLERANCE, atol=0):
            notes.append(f"distance {d_theirs:.12g} vs {d_ours:.12g}")
    return "; ".join(sorted(set(notes))) or "ok"


def run_case(label, contenders, repeats, clock):
    """Rows (case, ours ms, peer, peer ms, peer/ours, check) of one case."""
    names = list(contenders)
    seconds, results = interleaved_medians([contenders[name] for name in names], repeats, clock)
    ours = seconds[0]
    return [[label, f"{ours * 1e3:.1f}", name, f"{peer * 1e3:.1f}", f"{peer / ours:.2f}x", compare(results[0], result)]
            for name, peer, result in zip(names[1:], seconds[1:], results[1:])]


def random_group(rng, channels, frames=GROUP_FRAMES, size=GROUP_SIZE):
    return [rng.standard_normal((int(rng.integers(frames[0], frames[1] + 1)), channels)) for _ in range(size)]


def cases(quick: bool):
    """(label, contenders, repeats) of every case, data made here from fixed seeds."""
    rng = np.random.default_rng(0)
    pair_sizes = [("300x320x20", 300, 320, 20, None, 9), ("500x600x93", 500, 600, 93, None, 7),
                  ("1200x1000x93", 1200, 1000, 93, None, 5), ("2000x2100x93 band 100", 2000, 2100, 93, 100, 5)]
    channel_counts = (9, 20, 45, 93)
    if quick:
        pair_sizes = [("300x320x20", 300, 320, 20, None, 1), ("600x650x93 band 50", 600, 650, 93, 50, 1)]
        channel_counts = (9, 93)
    for label, n, m, channels, band, repeats in pair_sizes:
        distances, paths = pair_contenders(rng.standard_normal((n, channels)), rng.standard_normal((m, channels)), band)
        yield f"pair {label} distance", distances, repeats
        yield f"pair {label} path", paths, repeats
    repeats = 1 if quick else 5
    for channels in channel_counts:
        group = random_group(rng, channels)
        distances, paths = group_contenders(group, None)
        yield f"group 8x150-300x{channels} matrix", distances, repeats
        yield f"group 8x150-300x{channels} matrix+paths", paths, repeats
    for channels in (20, 93):
        group = random_group(rng, channels)
        average = group[0] + 0.1 * rng.standard_normal(group[0].shape)  # a DBA iterate near the medoid
        yield f"DBA alignments 8x150-300x{channels}", dba_contenders(average, group, None), repeats


def memory_case(n, d):
    """Peak traced memory of a path between two n-frame clips (directions + chunk buffers)."""
    rng = np.random.default_rng(1)
    x, y = rng.standard_normal((n, d)), rng.standard_normal((n, d))
    tracemalloc.start()
    start = time.perf_counter()
    dtw(x, y)
    seconds = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return seconds, peak


def warm_up():
    """Compile tslearn's numba kernels (all code paths used) before anything is timed."""
    x = np.random.default_rng(2).standard_normal((20, 3))
    y = np.random.default_rng(3).standard_normal((25, 3))
    for band in (None, 3):
        tslearn_paths([(x, y)], band)
        tslearn_distances([(x, y)], band)
        dtaidistance_paths([(x, y)], band)
        ours_paths([(x, y), (y, x)], band)


def print_table(rows):
    header = ["case", "ours ms", "peer", "peer ms", "peer/ours", "check"]
    widths = [max(len(row[i]) for row in [header] + rows) for i in range(len(header))]
    for row in [header] + rows:
        print("  ".join(cell.rjust(width) if i in (1, 3, 4) else cell.ljust(width)
                        for i, (cell, width) in enumerate(zip(row, widths))))


def print_goal(rows):
    """Per case our speed-up over its fastest dtaidistance entry point, against GOAL_RATIO."""
    fastest = {}
    for case, ours, peer, peer_ms, _, _ in rows:
        if peer.startswith("dtai"):
            fastest[case] = min(fastest.get(case, (float("inf"), ours))[0], float(peer_ms)), ours
    print(f"\nagainst the fastest dtaidistance entry point (goal >= {GOAL_RATIO}x):")
    for case, (peer_ms, ours) in fastest.items():
        ratio = peer_ms / float(ours)
        print(f"  {case:<36} {ratio:5.2f}x  {'met' if ratio >= GOAL_RATIO else 'below'}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, one repeat (smoke run)")
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="BLAS threads for our GEMM (default 1, like the peers; 0: as configured)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu",
                        help="cpu: CPU time of this process (default); wall: elapsed time")
    args = parser.parse_args(argv)
    limit = threadpool_limits(limits=args.blas_threads, user_api="blas") if args.blas_threads else None
    blas = ", ".join(f"{info['internal_api']} {info.get('version')} x{info['num_threads']}"
                     for info in threadpool_info() if info["user_api"] == "blas")
    print(f"numpy {np.__version__}; BLAS: {blas}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '')}; "
          f"clock: {args.clock}; load average: {', '.join(f'{load:.1f}' for load in os.getloadavg())}")
    warm_up()
    rows = []
    for label, contenders, repeats in cases(args.quick):
        rows += run_case(label, contenders, repeats, CLOCKS[args.clock])
    print_table(rows)
    print_goal(rows)
    if not args.quick:
        seconds, peak = memory_case(10_000, 93)
        print(f"\npath of 10000x10000x93 (ours): {seconds:.2f} s, peak traced memory {peak / 2**20:.0f} MiB")
    print(f"load average at the end: {', '.join(f'{load:.1f}' for load in os.getloadavg())}")
    if limit is not None:
        limit.restore_original_limits()
    return 0


if __name__ == "__main__":
    sys.exit(main())
