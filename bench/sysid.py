"""Benchmark core.sysid against SIPPY (sippy_unipi N4SID/MOESP/CVA) and nfoursid: fit % and time.

Run from the repository root with the bench environment::

    .venv/bench/bin/python bench/sysid.py            # full run
    .venv/bench/bin/python bench/sysid.py --quick    # smoke run

Cases: seeded random stable systems (93 outputs, 2 % output noise), and a real CMU walk
read as the extension reads it (``core.bvh``, continuous Euler angles in degrees) with the
inputs the extension makes: the paper's pose distance (forward kinematics,
``core.signals.pose_distance``) and a sine fitted to the clip (``core.signals.sine``).

Like for like: every method gets the same data, the same order and the same horizon
(SIPPY ``SS_f``, nfoursid ``num_block_rows``), D is estimated by all, and after
identification the initial state of every model is fitted by least squares on its own
A, B, C, D (``LDS.estimate_initial_state``) before it is simulated. Fit is MATLAB's
``100 (1 - |y - ŷ| / |y - mean y|)`` averaged over the non-constant channels, **in-sample**
(on the identification data: a reconstruction, not a generation figure).

Not like for like: peers get the data centred (their means are added back), ours centres
itself; stability is enforced by ours (``stable=True``) and by SIPPY (``SS_A_stability``),
not by nfoursid, which has no such option; ours also fits B, D and x0 to the simulation
error inside its call, so its time includes work the peers' times do not (their time is the
identification call only, without our x0 fit); each peer runs in a child process with a
timeout (``--timeout``, default 60 s), imports not timed.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from core import bvh, signals, sysid  # noqa: E402
from core.lds import LDS  # noqa: E402
from core.motion import ROTATION  # noqa: E402

# the clips beside the checkout (or beside the folder of worktrees)
MOCAP = next((folder / "shared" / "mocap" / "cmu" for folder in (REPO_ROOT.parent, REPO_ROOT.parent.parent)
              if (folder / "shared" / "mocap" / "cmu").is_dir()), REPO_ROOT.parent / "shared" / "mocap" / "cmu")


def read_clip(path: Path):
    """A CMU walk as identified by the extension: first (reference) frame skipped, Euler angles
    made continuous, rotations in degrees, root position in cm, constant channels dropped.

    Returns (clip Motion, channel names (n_kept,), (n_frames, n_kept) values).
    """
    clip = bvh.read_bvh(path, skip_frames=1).unwrapped()
    values = clip.values.copy()
    rotations = np.array([channel.property == ROTATION for channel in clip.channels])
    values[:, rotations] = np.degrees(values[:, rotations])
    keep = np.ptp(values, axis=0) > 1e-9
    return clip, [str(c) for c, kept in zip(clip.channels, keep) if kept], values[:, keep]


def real_cases(quick: bool):
    """CMU walk 02_01 with the paper's pose distance and a fitted sine, and its left leg driven by
    another performer's (05_01) left leg, linearly time-warped."""
    if not (MOCAP / "02_01.bvh").exists():
        print(f"(no real clips: {MOCAP} missing)")
        return []
    clip, names, y = read_clip(MOCAP / "02_01.bvh")
    pose_distance = signals.pose_distance([clip], 0)  # forward kinematics, max 1 (paper 3.2.3)
    sine = signals.sine([clip], 0)  # period and phase fitted to the clip (paper 3.2.4)
    leg = [k for k, name in enumerate(names) if name.split(".")[0] in ("lThigh", "lShin", "lFoot")]
    _, other_names, other = read_clip(MOCAP / "05_01.bvh")
    other = other[:, [other_names.index(names[k]) for k in leg]]
    grid = np.linspace(0, other.shape[0] - 1, y.shape[0])
    other = np.column_stack([np.interp(grid, np.arange(other.shape[0]), column) for column in other.T])
    cases = [("02_01 all, pose distance", y, pose_distance, 8),
             ("02_01 all, sine", y, sine, 8),
             ("02_01 left leg, 05_01 leg", y[:, leg], other, 8)]
    return cases[:1] if quick else cases


def synthetic_cases(quick: bool):
    """(name, y, u, order): seeded stable random systems with 93 outputs, 2 % output noise."""
    specs = [(1, 4, 400), (20, 8, 1000)] if quick else [(1, 4, 400), (1, 16, 2000), (20, 8, 1000), (93, 16, 2000)]
    cases = []
    for m, n, n_frames in specs:
        rng = np.random.default_rng(1000 + m + n)
        A = rng.standard_normal((n, n))
        A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
        system = LDS(A, rng.standard_normal((n, m)), rng.standard_normal((93, n)), rng.standard_normal((93, m)),
                     rng.standard_normal(n), rng.standard_normal(93), rng.standard_normal(m))
        u = rng.standard_normal((n_frames, m)) + system.input_offset
        y = system.simulate(u)
        y = y + 0.02 * y.std(axis=0) * rng.standard_normal(y.shape)
        cases.append((f"synthetic p=93 m={m} n={n} T={n_frames}", y, u, n))
    return cases


def fit_percent(y, y_hat) -> float:
    spread = np.linalg.norm(y - y.mean(axis=0), axis=0)
    active = spread > 1e-9
    return float(np.mean(100 * (1 - np.linalg.norm((y - y_hat)[:, active], axis=0) / spread[active])))


def run_sippy(method, y, u, order, horizon):
    from sippy_unipi import system_identification
    with contextlib.redirect_stdout(io.StringIO()):
        model = system_identification(y.T, u.T, method, SS_fixed_order=order, SS_f=horizon, SS_D_required=True,
                                      SS_A_stability=True)
    return model.A, model.B, model.C, model.D


def run_nfoursid(y, u, order, horizon):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID
    frame = pd.DataFrame(np.hstack([y, u]), columns=[f"y{k}" for k in range(y.shape[1])]
                         + [f"u{k}" for k in range(u.shape[1])])
    identifier = NFourSID(frame, output_columns=[f"y{k}" for k in range(y.shape[1])],
                          input_columns=[f"u{k}" for k in range(u.shape[1])], num_block_rows=horizon)
    identifier.subspace_identification()
    state_space, _ = identifier.system_identification(rank=order)
    return state_space.a, state_space.b, state_space.c, state_space.d


PEERS = {"SIPPY N4SID": lambda *a: run_sippy("N4SID", *a), "SIPPY MOESP": lambda *a: run_sippy("MOESP", *a),
         "SIPPY CVA": lambda *a: run_sippy("CVA", *a), "nfoursid": run_nfoursid}


def _child(name, arguments, connection):
    try:
        import nfoursid.nfoursid  # noqa: F401  imports are not timed
        import pandas  # noqa: F401
        import sippy_unipi  # noqa: F401
        start = time.perf_counter()
        matrices = PEERS[name](*arguments)
        connection.send((time.perf_counter() - start, [np.asarray(x, dtype=float) for x in matrices], None))
    except Exception as error:  # a peer's failure is reported in the table, not raised
        connection.send((None, None, f"{type(error).__name__}: {error}"))


def run_peer(name, y, u, order, horizon, timeout):
    """(fit %, seconds, note) of a peer on centred data, x0 fitted by least squares."""
    y_mean, u_mean = y.mean(axis=0), u.mean(axis=0)
    receive, send = multiprocessing.Pipe(duplex=False)
    process = multiprocessing.Process(target=_child, args=(name, (y - y_mean, u - u_mean, order, horizon), send))
    process.start()
    if not receive.poll(timeout):
        process.kill()
        process.join()
        return None, None, f"skipped: > {timeout:.0f} s"
    seconds, matrices, error = receive.recv()
    process.join()
    if error:
        return None, None, error[:60]
    A, B, C, D = matrices
    model = LDS(A, B, C, D, np.zeros(A.shape[0]), y_mean, u_mean)
    if not np.isfinite(model.A).all() or model.spectral_radius > 1.05:
        note = f"unstable (radius {model.spectral_radius:.3f})"
    else:
        note = ""
    with np.errstate(all="ignore"):
        y_hat = model.simulate(u, model.estimate_initial_state(y, u))
    fit = fit_percent(y, y_hat) if np.isfinite(y_hat).all() else float("-inf")
    return fit, seconds, note


def run_ours(method, y, u, order, horizon):
    start = time.perf_counter()
    model = sysid.identify(y, u, order=order, method=method, horizon=horizon)
    seconds = time.perf_counter() - start
    return fit_percent(y, model.simulate(u, model.estimate_initial_state(y, u))), seconds, model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few small cases")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per peer and case")
    args = parser.parse_args()
    cases = synthetic_cases(args.quick) + real_cases(args.quick)
    print(f"{'case':44s} {'method':12s} {'fit %':>8s} {'time s':>8s}  note")
    summary = []
    for name, y, u, order in cases:
        p_active = int((np.ptp(y, axis=0) > 1e-9).sum())
        horizon = sysid.choose_horizon([y.shape[0]], p_active, u.shape[1], order)
        rows = []
        for method in sysid.METHODS:
            fit, seconds, _ = run_ours(method, y, u, order, horizon)
            rows.append((f"ours {method}", fit, seconds, ""))
        for peer in PEERS:
            rows.append((peer, *run_peer(peer, y, u, order, horizon, args.timeout)))
        label = f"{name} (n={order}, i={horizon})"
        for method, fit, seconds, note in rows:
            fit_text = f"{fit:8.2f}" if fit is not None else "       -"
            time_text = f"{seconds:8.2f}" if seconds is not None else "       -"
            print(f"{label:44.44s} {method:12s} {fit_text} {time_text}  {note}")
            label = ""
        summary.append((name, rows))
    print()
    print(f"{'case':44s} {'best ours':>10s} {'best peer':>10s} {'fastest ours':>13s} {'fastest peer':>13s}")
    for name, rows in summary:
        ours = [r for r in rows if r[0].startswith("ours")]
        peers = [r for r in rows if not r[0].startswith("ours") and r[1] is not None]
        best_peer = max((r[1] for r in peers), default=float("nan"))
        fastest_peer = min((r[2] for r in peers), default=float("nan"))
        print(f"{name:44.44s} {max(r[1] for r in ours):10.2f} {best_peer:10.2f} "
              f"{min(r[2] for r in ours):13.2f} {fastest_peer:13.2f}")


if __name__ == "__main__":
    main()
