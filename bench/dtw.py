"""Benchmark core.dtw against dtaidistance (C) and tslearn (numba): time, distance and path agreement.

Run from the repository root with the bench environment::

    .venv/bench/bin/python bench/dtw.py            # full run
    .venv/bench/bin/python bench/dtw.py --quick    # smoke run

Ratios are peer time / our time, measured in the same run (the median of a few repeats, the
contenders called round-robin). dtaidistance (C) and tslearn (numba) run on one core, so by default
BLAS is limited to one thread too (``--blas-threads 0`` leaves it as configured); on a machine
shared with other work a threaded BLAS also stalls whenever the other core is busy.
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

from core.dtw import dtw, dtw_distance  # noqa: E402  (needs the repository root on sys.path)

from dtaidistance import dtw_ndim  # noqa: E402
from tslearn.metrics import dtw as tslearn_dtw, dtw_path as tslearn_dtw_path  # noqa: E402

RELATIVE_TOLERANCE = 1e-6


def interleaved_medians(functions, repeats: int):
    """Median seconds and last result of each function, called round-robin ``repeats`` times.

    Round-robin so that load from other processes on this shared machine hits every contender alike.
    """
    times = [[] for _ in functions]
    results = [None] * len(functions)
    for _ in range(repeats):
        for index, function in enumerate(functions):
            start = time.perf_counter()
            results[index] = function()
            times[index].append(time.perf_counter() - start)
    return [statistics.median(t) for t in times], results


def ours_path(x, y, band):
    return dtw(x, y, band=band)


def ours_distance(x, y, band):
    return dtw_distance(x, y, band=band)


def dtaidistance_path(x, y, band):
    # C dtw_warping_path_ndim: compact warping-paths matrix + C backtracking; the fastest
    # path entry point (warping_paths expands to the full matrix, then backtracks in Python).
    window = {} if band is None else {"window": band + 1}  # dtaidistance window = our radius + 1
    path, distance = dtw_ndim.warping_path(x, y, use_c=True, include_distance=True, **window)
    return distance, np.asarray(path, dtype=np.intp)


def tslearn_path(x, y, band):
    constraint = {} if band is None else {"global_constraint": "sakoe_chiba", "sakoe_chiba_radius": band}
    path, distance = tslearn_dtw_path(x, y, **constraint)
    return distance, np.asarray(path, dtype=np.intp)


def dtaidistance_distance(x, y, band):
    window = {} if band is None else {"window": band + 1}
    # distance_fast = C with pruning by the Euclidean upper bound (exact); faster than plain use_c=True
    return dtw_ndim.distance_fast(x, y, **window)


def tslearn_distance(x, y, band):
    constraint = {} if band is None else {"global_constraint": "sakoe_chiba", "sakoe_chiba_radius": band}
    return tslearn_dtw(x, y, **constraint)


def compare(reference, other):
    """'ok' or what differs between two (distance, path) or two distances."""
    if isinstance(reference, tuple):
        (d_ref, p_ref), (d_other, p_other) = reference, other
        notes = []
        if not np.isclose(d_other, d_ref, rtol=RELATIVE_TOLERANCE, atol=0):
            notes.append(f"distance {d_other:.12g} vs {d_ref:.12g}")
        if p_ref.shape != p_other.shape or not np.array_equal(p_ref, p_other):
            differ = len(set(map(tuple, p_ref)) ^ set(map(tuple, p_other)))
            notes.append(f"path differs ({differ} cells)")
        return "; ".join(notes) or "ok"
    if not np.isclose(other, reference, rtol=RELATIVE_TOLERANCE, atol=0):
        return f"distance {other:.12g} vs {reference:.12g}"
    return "ok"


def run_case(label, n, m, d, band, repeats, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, d))
    y = rng.standard_normal((m, d))
    rows = []
    for mode, ours, peers in (
            ("path", ours_path, (dtaidistance_path, tslearn_path)),
            ("distance", ours_distance, (dtaidistance_distance, tslearn_distance))):
        functions = [ours] + list(peers)
        (our_time, *peer_times), (our_result, *peer_results) = interleaved_medians(
            [lambda f=f: f(x, y, band) for f in functions], repeats)
        row = [f"{label} {mode}", f"{our_time * 1e3:9.1f}"]
        for peer_time, peer_result in zip(peer_times, peer_results):
            row += [f"{peer_time * 1e3:9.1f}", f"{peer_time / our_time:6.2f}x", compare(our_result, peer_result)]
        rows.append(row)
    return rows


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
        tslearn_path(x, y, band)
        tslearn_distance(x, y, band)
        dtaidistance_path(x, y, band)
        ours_path(x, y, band)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, one repeat (smoke run)")
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="BLAS threads for our GEMM (default 1, like the peers; 0: as configured)")
    args = parser.parse_args(argv)
    limit = threadpool_limits(limits=args.blas_threads, user_api="blas") if args.blas_threads else None
    blas = ", ".join(f"{info['internal_api']} {info.get('version')} x{info['num_threads']}"
                     for info in threadpool_info() if info["user_api"] == "blas")
    print(f"numpy {np.__version__}; BLAS: {blas}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '')}")
    warm_up()
    if args.quick:
        cases = [("300x350x93", 300, 350, 93, None, 3), ("1000x1000x93 band 100", 1000, 1000, 93, 100, 3)]
    else:
        cases = [("500x600x93", 500, 600, 93, None, 9),
                 ("2000x2000x93", 2000, 2000, 93, None, 5),
                 ("2000x2000x93 band 100", 2000, 2000, 93, 100, 9),
                 ("1800x2000x93 band 100", 1800, 2000, 93, 100, 9)]
    header = ["case", "ours ms", "dtai ms", "dtai/ours", "dtai check", "tslearn ms", "tsl/ours", "tslearn check"]
    rows = [header]
    for label, n, m, d, band, repeats in cases:
        rows += run_case(label, n, m, d, band, repeats)
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    for row in rows:
        print("  ".join(cell.rjust(width) if i in (1, 2, 3, 5, 6) else cell.ljust(width)
                        for i, (cell, width) in enumerate(zip(row, widths))))
    if not args.quick:
        seconds, peak = memory_case(10_000, 93)
        print(f"\npath of 10000x10000x93 (ours): {seconds:.2f} s, peak traced memory {peak / 2**20:.0f} MiB")
    if limit is not None:
        limit.restore_original_limits()
    return 0


if __name__ == "__main__":
    sys.exit(main())
