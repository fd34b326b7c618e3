"""Does an ill-posed data matrix (fewer Hankel columns than rows) still give usable models?

``choose_horizon`` falls back to its minimum horizon when no horizon gives a well-posed
data matrix. This measures what such models are worth, held out, so that the fallback
can be a refusal or a warning by evidence:

* synthetic systems (known A, B, C, D, 1 % output noise) identified from T frames with
  the true order; the held-out fit is MATLAB's fit % on a fresh 400-frame simulation
  with a new input, x0 from the model's least squares on its first 20 frames;
* CMU walks (``--mocap``): each body-part block identified from the first T frames with
  a one-channel input (pose distance) and a multi-channel one (another performer's
  block DTW-warped onto the clip, like the median input); the held-out error is the
  rotation RMSE [deg] of the continuation (frames T .. 2T, never seen by the
  identification), beside the no-model baseline that holds the mean pose of the first
  T frames.

Run::

    ./dev bench horizon                       # synthetic only
    ./dev bench horizon --mocap ../shared/mocap/cmu
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from core import blocks, bvh, dtw, kinematics, metrics, sysid  # noqa: E402

HELD_OUT_FRAMES = 400
X0_FRAMES = 20


def _random_system(rng, n_states, n_outputs, n_inputs):
    radii = rng.uniform(0.6, 0.97, n_states // 2)
    angles = rng.uniform(0.1, 1.2, n_states // 2)
    A = np.zeros((n_states, n_states))
    for k, (r, a) in enumerate(zip(radii, angles)):
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = r * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    basis = np.linalg.qr(rng.normal(size=(n_states, n_states)))[0]
    return (basis @ A @ basis.T, rng.normal(size=(n_states, n_inputs)), rng.normal(size=(n_outputs, n_states)),
            rng.normal(size=(n_outputs, n_inputs)) * 0.3)


def _simulate(system, u, rng, noise=0.01):
    A, B, C, D = system
    x = np.zeros(A.shape[0])
    y = np.empty((u.shape[0], C.shape[0]))
    for t in range(u.shape[0]):
        y[t] = C @ x + D @ u[t]
        x = A @ x + B @ u[t]
    return y + noise * y.std(axis=0) * rng.normal(size=y.shape)


def _posedness(lengths, n_outputs, n_inputs, horizon):
    columns = sum(max(0, t - 2 * horizon + 1) for t in lengths)
    return columns, 1 + 2 * horizon * (n_inputs + n_outputs)


def synthetic(seeds=range(5), lengths=(10, 14, 20, 30, 45, 60, 90, 150, 300)):
    n_states, n_outputs, n_inputs = 4, 8, 2
    print(f"synthetic: n={n_states}, p={n_outputs}, m={n_inputs}, held-out fit % (median over {len(seeds)} systems)")
    print(f"{'T':>5} {'horizon':>8} {'columns':>8} {'rows':>5} {'posed':>6} {'fit %':>7} {'worst':>7}")
    for T in lengths:
        fits, horizons = [], []
        for seed in seeds:
            rng = np.random.default_rng(seed)
            system = _random_system(rng, n_states, n_outputs, n_inputs)
            u = rng.normal(size=(T, n_inputs))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = sysid.identify(_simulate(system, u, rng), u, order=n_states)
            u_new = rng.normal(size=(HELD_OUT_FRAMES, n_inputs))
            y_new = _simulate(system, u_new, rng, noise=0.0)
            x0 = model.estimate_initial_state(y_new[:X0_FRAMES], u_new[:X0_FRAMES])
            fits.append(metrics.mean_fit_percent(y_new, model.simulate(u_new, x0)))
            horizons.append(model.diagnostics["horizon"])
        columns, rows = _posedness([T], n_outputs, n_inputs, horizons[0])
        print(f"{T:>5} {horizons[0]:>8} {columns:>8} {rows:>5} {'yes' if columns >= rows else 'NO':>6} "
              f"{np.median(fits):>7.1f} {np.min(fits):>7.1f}")


def _continuation_rmse(y_true, y_model, rotations):
    """Mean per-frame RMSE [deg] over the rotation channels (wrapped differences)."""
    difference = metrics.wrap_degrees(y_model[:, rotations] - y_true[:, rotations])
    return float(np.sqrt(np.mean(difference ** 2, axis=1)).mean())


def _block_values(motion):
    values = motion.values.copy()
    rotations = motion.rotation_mask
    values[:, rotations] = np.rad2deg(values[:, rotations])
    return values


def mocap(folder: Path, lengths=(40, 80, 120, 160)):
    files = sorted(folder.glob("*.bvh"))
    if len(files) < 2:
        print(f"(no clips in {folder})")
        return
    clips = [bvh.read_bvh(path, skip_frames=1).unwrapped() for path in files[:2]]
    target, other = clips
    skeleton = target.skeleton
    partition = blocks.assign_blocks(skeleton.bone_names, skeleton.parents, heads=skeleton.rest_matrices[:, :3, 3])
    columns = blocks.block_channels(target, partition)
    y_all, y_other = _block_values(target), _block_values(other)
    pose = kinematics.pose_distance(target)[:, None]
    print(f"\nCMU {target.name}: first T frames identified, frames T..2T held out; "
          "rotation RMSE [deg] of the held-out continuation, mean over blocks")
    print(f"{'input':>10} {'T':>5} {'ill-posed blocks':>17} {'model':>8} {'mean pose':>10} {'in-sample':>10}")
    for kind in ("pose", "warped"):
        for T in lengths:
            if 2 * T > target.n_frames:
                continue
            scores, baselines, insample, ill = [], [], [], 0
            for cols in columns.values():
                y = y_all[:, cols]
                rotations = target.rotation_mask[cols]
                if not rotations.any():
                    continue
                u = pose if kind == "pose" else dtw.warp(y_other[:, cols], y)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    model = sysid.identify(y[:T], u[:T])
                active = model.n_outputs - len(model.diagnostics["constant_outputs"])
                active_inputs = model.n_inputs - len(model.diagnostics["constant_inputs"])
                n_columns, n_rows = _posedness([T], active, active_inputs, model.diagnostics["horizon"])
                ill += n_columns < n_rows
                y_hat = model.simulate(u[:2 * T])
                scores.append(_continuation_rmse(y[T:2 * T], y_hat[T:], rotations))
                insample.append(_continuation_rmse(y[:T], y_hat[:T], rotations))
                baselines.append(_continuation_rmse(y[T:2 * T], np.broadcast_to(y[:T].mean(axis=0), y[T:2 * T].shape),
                                                    rotations))
            print(f"{kind:>10} {T:>5} {ill:>11}/{len(scores):<5} {np.mean(scores):>8.2f} {np.mean(baselines):>10.2f} "
                  f"{np.mean(insample):>10.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mocap", type=Path, help="folder of CMU BVH walks (first frame a reference pose)")
    args = parser.parse_args(argv)
    synthetic()
    if args.mocap is not None:
        mocap(args.mocap)
    return 0


if __name__ == "__main__":
    sys.exit(main())
