"""Motion LDS on a whole mocap library: one group per task on Dask distributed, resumable, no Blender.

    python scripts/motion_lds_library.py LIBRARY --out results           # one subfolder per group
    python scripts/motion_lds_library.py --manifest groups.csv --out results --skip-frames 1
    python scripts/motion_lds_library.py LIBRARY --out results --scheduler tcp://HOST:8786

Each group gets report.json, report.csv and the SVG figures in OUT/<group>/ (published
atomically); OUT/library.json, library.csv and library.svg index the library. A re-run
skips every group whose files and settings are unchanged. Exit status: 0 every group ok,
3 some groups failed (listed in the index), 2 bad arguments, 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # the core and motion_library packages of this checkout
    sys.path.insert(0, str(REPO_ROOT))

from core import experiment, limits, options, owned_output  # noqa: E402
from core.text import printable  # noqa: E402
from motion_library import layout, runner  # noqa: E402
from motion_library.group_task import GroupOptions  # noqa: E402

PROGRAM = "motion_lds_library"
EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_FAILED_GROUPS, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit status 2, as for every other bad argument
        raise runner.LibraryError(f"{self.prog}: {message}")


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    parser = _Parser(prog=PROGRAM, description=__doc__.splitlines()[0])
    source = parser.add_argument_group("library")
    source.add_argument("library", nargs="?", help="folder with one subfolder per group (BVH, or ASF + AMC files)")
    source.add_argument("--manifest", metavar="CSV", help="CSV with columns group,file (files relative to it)")
    source.add_argument("--skip-frames", type=int, default=0, metavar="N",
                        help="drop the first N frames of every BVH clip (CMU BVH: 1, a reference pose)")
    source.add_argument("--amc-fps", type=float, default=options.DEFAULT_AMC_FPS,
                        help=f"AMC frame rate [Hz] ({options.DEFAULT_AMC_FPS:g})")
    method = parser.add_argument_group("identification (as in motion_lds_batch; docs/options.md)")
    options.add_arguments(method, blocks_help="body-part blocks: auto (from the bone names) or none (one model "
                                              "for the whole body)")
    method.add_argument("--preset", default="default", choices=tuple(experiment.PRESETS),
                        help="paper: the paper's protocol as MATLAB n4sid runs it; its values are defaults, and the "
                             "options given explicitly win")
    cluster = parser.add_argument_group("cluster and output")
    cluster.add_argument("--out", required=True, metavar="DIR", help="output folder (OUT/<group>/ and the index)")
    cluster.add_argument("--workers", type=int, metavar="N",
                         help=f"worker processes of the embedded LocalCluster (default {runner.default_workers()})")
    cluster.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="use this existing Dask cluster instead")
    cluster.add_argument("--retry-failed", action="store_true",
                         help="recompute failed groups even when their files and settings are unchanged")
    cluster.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    cluster.add_argument("--verbose", action="store_true",
                         help="print every warning of every group (each group's entry in library.json counts them, "
                              "with the first of each kind) and the workers' own error logs")
    args = parser.parse_args(argv)
    if bool(args.library) == bool(args.manifest):
        raise runner.LibraryError(f"{PROGRAM}: give either a LIBRARY folder or --manifest CSV")
    if args.workers is not None and (args.workers < 1 or args.scheduler):
        raise runner.LibraryError(f"{PROGRAM}: --workers must be at least 1 and does not go with --scheduler")
    if args.skip_frames < 0:
        raise runner.LibraryError(f"{PROGRAM}: --skip-frames must be at least 0")
    try:
        limits.check_fps(args.amc_fps, "--amc-fps")
        args.chosen = options.chosen_values(args)  # what the user set explicitly: it wins over the preset
    except ValueError as error:
        raise runner.LibraryError(f"{PROGRAM}: {error}") from None
    if not isinstance(args.chosen.get("blocks", "auto"), str):
        raise runner.LibraryError(f"{PROGRAM}: --blocks must be auto or none (named blocks need Blender's bone "
                                  f"collections), not {args.blocks!r}")
    return args


def group_options(args) -> GroupOptions:
    """The experiment settings of the arguments (as the batch makes them); ValueError names the bad option."""
    settings = experiment.preset_settings(args.preset, **args.chosen)
    return GroupOptions(settings, skip_frames=args.skip_frames, amc_fps=args.amc_fps)


def find_groups(args) -> list[layout.Group]:
    return layout.groups_from_manifest(args.manifest) if args.manifest else layout.groups_from_folder(args.library)


def output_folder(args, groups: list[layout.Group]) -> Path:
    """The resolved --out, refused when it is, holds or lies inside the library, the manifest or a listed file."""
    out = Path(args.out).resolve()
    if out.exists() and not out.is_dir():
        raise runner.LibraryError(f"{PROGRAM}: output '{out}' is not a folder")
    inputs = [args.library] if args.library else [args.manifest, *(f for g in groups for f in g.files)]
    try:
        owned_output.check_apart({"--out": out}, inputs)
    except owned_output.OutputError as error:
        raise runner.LibraryError(f"{PROGRAM}: {error}") from None
    return out


def run(args) -> int:
    try:
        options, groups = group_options(args), find_groups(args)
    except ValueError as error:
        raise runner.LibraryError(f"{PROGRAM}: {error}") from None
    out = output_folder(args, groups)
    try:
        with owned_output.hold(out, PROGRAM):
            return run_held(args, options, groups, out)
    except owned_output.OutputError as error:
        raise runner.LibraryError(f"{PROGRAM}: {error}") from None


def run_held(args, options, groups: list[layout.Group], out: Path) -> int:
    """The run, while this process holds ``out``."""
    jobs, kept = runner.prepare(groups, options, out, retry_failed=args.retry_failed)
    # nothing to compute: no cluster to start
    cluster = runner.connect(args.scheduler, args.workers, verbose=args.verbose) if jobs else contextlib.nullcontext()
    with cluster as client:
        outcome = runner.run_library(client, jobs, kept, options, out, progress=not args.quiet, verbose=args.verbose)
    # the embedded workers are gone now, so their staging is stale; a remote cluster's is another host's
    owned_output.remove_stale_staging(out)
    if outcome.interrupted:
        outcome = runner.record_published(out, jobs, outcome)
        done = len(outcome.document["groups"])
        print(f"{PROGRAM}: interrupted; {done} of {len(groups)} groups complete in {out}; "
              "run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    for entry in outcome.failed:
        print(printable(f"{PROGRAM}: group '{entry['name']}' failed: {entry['error']}"), file=sys.stderr)
    if not args.quiet:
        totals = outcome.document["totals"]
        print(f"{len(groups)} groups: {totals['ok']} computed, {totals['skipped']} skipped (up to date), "
              f"{totals['failed']} failed ({len(jobs)} tasks run); index {out / 'library.json'}")
    return EXIT_FAILED_GROUPS if outcome.failed else EXIT_OK


def main(argv: list[str]) -> int:
    try:
        return run(parse_arguments(argv))
    except runner.LibraryError as error:
        print(printable(str(error)), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:  # outside the run loop (e.g. while the cluster was starting)
        print(f"{PROGRAM}: interrupted; run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as error:  # a bug or a broken cluster, not bad input: still one line, another status
        print(f"{PROGRAM}: internal error: {type(error).__name__}: {' '.join(str(error).split())}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
