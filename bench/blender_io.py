"""Action I/O against Blender's own BVH import: reading a group and writing its reconstructions.

Usage (each Blender venv in turn; the folder defaults to the CMU walks)::

    .venv/blender-4.2/bin/python bench/blender_io.py [FOLDER] [--repeat 5] [--profile]
    .venv/blender-5.3/bin/python bench/blender_io.py [FOLDER]

In one run, on an empty file, for every BVH file of FOLDER:

- ``import``: ``bpy.ops.import_anim.bvh`` with its defaults (the reference);
- ``read``: ``action_io.read_motion`` of every imported armature;
- ``write``: ``action_io.write_action`` of a Motion with the clip's channels for every clip x
  input (4 inputs, one duplicated armature each, as ``bridge.write_results`` lays them out),
  the read Motion standing in for the reconstruction (only I/O is timed);
- ``key rmse``: ``action_io.key_custom_property`` of the per-frame RMSE curve of each result;
- ``key inputs``: the input-signal curves ``bridge`` also keys: of median and average the
  paper's plotted channels (``core.figures.plotted_input_columns``: three rotation components
  of the root, left shoulder, elbow, hip and knee, 15 curves on the CMU skeleton); of pose
  distance and sine their one channel.

Each stage is timed ``--repeat`` times on fresh data and the best time is kept. The goal
is (read + write + key rmse) <= 0.2 x import. ``--profile`` prints the cProfile of the
read, write and key stages.

The checkout is imported as the package ``motion_lds`` without running its ``__init__``
files (they import the operators, whose experiment needs scipy, which the Blender venvs do
not have); ``adapters.action_io``, ``core.figures`` and ``core.choices`` need only numpy.
Blender's user profile is redirected to a temporary folder before ``bpy`` is imported.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib
import importlib.util
import io
import os
import pstats
import shutil
import sys
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

PROFILE_DIR = tempfile.mkdtemp(prefix="motion_lds_bench_profile_")
os.environ["BLENDER_USER_RESOURCES"] = PROFILE_DIR

import numpy as np  # noqa: E402

import bpy  # noqa: E402  (after the profile is redirected)

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_FOLDER = REPO_ROOT.parent / "shared" / "mocap" / "cmu"  # the clips beside the checkout
GOAL = 0.2


def import_action_io():
    """``motion_lds.adapters.action_io`` from the checkout, its package ``__init__`` files not run."""
    for name, folder in (("motion_lds", REPO_ROOT), ("motion_lds.adapters", REPO_ROOT / "adapters")):
        spec = importlib.util.spec_from_file_location(name, folder / "__init__.py",
                                                      submodule_search_locations=[str(folder)])
        sys.modules[name] = importlib.util.module_from_spec(spec)
    return importlib.import_module("motion_lds.adapters.action_io")


action_io = import_action_io()  # the checkout's modules, imported once
figures = importlib.import_module("motion_lds.core.figures")
choices = importlib.import_module("motion_lds.core.choices")
INPUTS = choices.PAPER_INPUTS


def import_clips(paths) -> tuple[list, float]:
    """Import every BVH file into the empty scene; (armature objects, seconds)."""
    objects, seconds = [], 0.0
    for path in paths:
        with redirect_stdout(io.StringIO()):  # the importer prints per file
            started = time.perf_counter()
            assert bpy.ops.import_anim.bvh(filepath=str(path)) == {'FINISHED'}
            seconds += time.perf_counter() - started
        objects.append(bpy.context.view_layer.objects.active)
    return objects, seconds


def result_objects(objects) -> dict:
    """{(clip, input): duplicated armature} linked to the scene, made before any timing."""
    created = {}
    for obj in objects:
        for kind in INPUTS:
            duplicate = obj.copy()
            duplicate.name = f"{obj.name} {kind}"
            bpy.context.scene.collection.objects.link(duplicate)
            created[(obj.name, kind)] = duplicate
    bpy.context.view_layer.update()  # pose bones of the duplicates
    return created


def run_once(action_io, paths, profiler=None) -> dict:
    """Seconds per stage for one pass on an empty file."""
    bpy.ops.wm.read_homefile(use_empty=True)
    objects, import_seconds = import_clips(paths)
    targets = result_objects(objects)
    times = {"import": import_seconds}
    if profiler is not None:
        profiler.enable()
    started = time.perf_counter()
    motions = {obj.name: action_io.read_motion(obj) for obj in objects}
    times["read"] = time.perf_counter() - started

    started = time.perf_counter()
    templates = {}  # as adapters.bridge does: each clip's later reconstructions copy its first
    for (clip, kind), obj in targets.items():
        action = action_io.write_action(obj, motions[clip], action_name=f"{clip} {kind} (Motion LDS)", tag="bench",
                                        template=templates.get(clip))
        templates.setdefault(clip, action)
    times["write"] = time.perf_counter() - started

    rmse = {clip: np.abs(np.sin(np.arange(m.n_frames) * 0.1)) for clip, m in motions.items()}
    started = time.perf_counter()
    for (clip, _kind), obj in targets.items():
        action_io.key_custom_property(obj, "motion_lds_rmse_deg", rmse[clip], motions[clip].frame_start)
    times["key rmse"] = time.perf_counter() - started

    started = time.perf_counter()
    for (clip, kind), obj in targets.items():
        motion = motions[clip]
        if kind in choices.GROUP_INPUTS:  # as bridge: the paper's plotted channels of a multi-channel input
            names = [str(channel) for channel in motion.channels]
            curves = [(label, motion.values[:, column])
                      for label, column in figures.plotted_input_columns(names, motion.root_bones[0])]
        else:
            curves = [(kind, rmse[clip])]
        for label, values in curves:
            action_io.key_custom_property(obj, f"motion_lds_input_{label.replace(' ', '_')}", values,
                                          motion.frame_start)
    times["key inputs"] = time.perf_counter() - started
    if profiler is not None:
        profiler.disable()
    times["facts"] = [(obj.name, motions[obj.name].n_frames, motions[obj.name].n_channels, motions[obj.name].fps)
                      for obj in objects]
    return times


def print_table(best: dict, facts, n_results: int) -> None:
    print(f"Blender {bpy.app.version_string}, Python {sys.version.split()[0]}, numpy {np.__version__}")
    for name, n_frames, n_channels, fps in facts:
        print(f"  {name}: {n_frames} frames, {n_channels} channels, {fps:g} fps")
    reference = best["import"]
    print(f"\n{'stage':<34}{'total [ms]':>12}{'x import':>10}")
    rows = [("import (bpy.ops.import_anim.bvh)", "import"), ("read (read_motion per clip)", "read"),
            (f"write (write_action x {n_results})", "write"), (f"key rmse (key_custom_property x {n_results})",
                                                               "key rmse"),
            ("key inputs (as bridge does)", "key inputs")]
    for label, key in rows:
        print(f"{label:<34}{1e3 * best[key]:>12.1f}{best[key] / reference:>10.3f}")
    io_seconds = best["read"] + best["write"] + best["key rmse"]
    ratio = io_seconds / reference
    verdict = "met" if ratio <= GOAL else "NOT met"
    print(f"\n(read + write + key rmse) / import = {ratio:.3f}  (goal <= {GOAL}: {verdict})")
    print(f"(read + write) / import             = {(best['read'] + best['write']) / reference:.3f}")
    print(f"with the input curves as well       = {(io_seconds + best['key inputs']) / reference:.3f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", type=Path, default=DEFAULT_FOLDER, help="folder of BVH files")
    parser.add_argument("--repeat", type=int, default=5, help="passes; the best time of each stage is kept")
    parser.add_argument("--profile", action="store_true", help="cProfile the read, write and key stages")
    args = parser.parse_args(argv)
    paths = sorted(args.folder.glob("*.bvh"))
    if not paths:
        parser.error(f"no .bvh files in {args.folder}")
    runs = [run_once(action_io, paths) for _ in range(args.repeat)]
    stages = [key for key in runs[0] if key != "facts"]
    best = {key: min(run[key] for run in runs) for key in stages}
    print_table(best, runs[0]["facts"], len(paths) * len(INPUTS))
    if args.profile:
        profiler = cProfile.Profile()
        run_once(action_io, paths, profiler)
        pstats.Stats(profiler).sort_stats("tottime").print_stats(20)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    finally:
        shutil.rmtree(PROFILE_DIR, ignore_errors=True)
