"""One library group on a Dask worker: read its files, run the experiment, publish its folder atomically.

A task receives only file paths and settings (never clip arrays): the worker reads the
clips itself, so the library must be visible at the same paths on every worker.
"""

from __future__ import annotations

import errno
import hashlib
import json
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

from core import experiment, figures, group_files, owned_output, report
from core._files import check_regular

from .atomic import publish_folder
from .layout import SKELETON_SUFFIX, Group

LIBRARY_FORMAT = 1  # bump when a group's outputs change for the same inputs and settings
ENTRY_FILE = "group.json"  # the group's line of the index, inside its atomically published folder
BLENDER_NONE = "none (core only)"
REPORT_FILES = ("report.json", "report.csv", "rmse.svg")
# Faults of the machine rather than of the input: a later run may well succeed.
TRANSIENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.ENOMEM, errno.EAGAIN, errno.EBUSY})


@dataclass(frozen=True)
class GroupOptions:
    """Everything besides the files that decides a group's outputs.

    Attributes
    ----------
    settings : core.experiment.Settings
    skip_frames : int
        Frames dropped from the start of every BVH clip [frames].
    amc_fps : float
        Frame rate of AMC files [Hz].
    """

    settings: experiment.Settings
    skip_frames: int = 0
    amc_fps: float = group_files.DEFAULT_AMC_FPS

    def as_dict(self) -> dict:
        return {"experiment": self.settings.as_dict(), "skip_frames": self.skip_frames, "amc_fps": self.amc_fps}


def file_sha256(path) -> str:
    """Hex SHA-256 of a file's bytes, or ``"missing"`` when it cannot be read (its group then fails).

    A FIFO or device is never opened (it would block, or never end): ``"not a regular file"``.
    """
    try:
        check_regular(path)
    except OSError:
        return "missing"
    except ValueError:
        return "not a regular file"
    return owned_output.file_sha256(Path(path)) or "missing"


def group_key(hashes: dict[str, str], options: GroupOptions) -> str:
    """The resumability key: file names and bytes, settings, report schema and library format."""
    content = {"library_format": LIBRARY_FORMAT, "report_schema": report.SCHEMA_VERSION,
               "options": options.as_dict(), "files": sorted((Path(p).name, h) for p, h in hashes.items())}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class GroupJob:
    """What one task needs: the group, its options and the library's output folder."""

    group: Group
    options: GroupOptions
    out: str


def run_group(job: GroupJob, *, verbose: bool = False) -> dict:
    """Run one group and publish ``OUT/<group>/``; returns its index entry (never raises for bad input).

    A bad file or a failed identification gives ``status "failed"`` with a one-line ``error``;
    nothing is written for that group. A fault of the machine (a full disk, memory) is marked
    ``"transient": true``: a rerun retries it. The entry's ``warnings`` count the warnings per kind
    (IdentificationWarning, ...) with the first of each; ``verbose`` also prints every one to stderr.
    """
    started = time.perf_counter()
    hashes = {path: file_sha256(path) for path in job.group.files}
    key = group_key(hashes, job.options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            entry = _identify_and_publish(job, hashes, key, started, time.process_time(), caught)
        except OSError as error:  # publishing: the disk, not the input
            entry = failed_entry(job.group.name, _one_line(error), key, time.perf_counter() - started,
                                 transient=error.errno in TRANSIENT_ERRNOS)
        except ValueError as error:
            entry = failed_entry(job.group.name, _one_line(error), key, time.perf_counter() - started)
        except Exception as error:  # a bug or an exhausted resource, not bad input: still one line
            entry = failed_entry(job.group.name, f"internal error: {type(error).__name__}: {_one_line(error)}", key,
                                 time.perf_counter() - started, transient=isinstance(error, MemoryError))
    if verbose:
        for warning in caught:
            print(f"group '{job.group.name}': {warning.category.__name__}: {warning.message}", file=sys.stderr)
    return {"warnings": warning_counts(caught), **entry}


def warning_counts(caught) -> list[dict]:
    """``[{"category", "count", "first"}]`` per warning class, in order of first appearance."""
    counts: dict[str, dict] = {}
    for warning in caught:
        name = warning.category.__name__
        counts.setdefault(name, {"category": name, "count": 0, "first": " ".join(str(warning.message).split())})
        counts[name]["count"] += 1
    return list(counts.values())


def failed_entry(name: str, error: str, key: str | None, seconds: float, *, transient: bool = False) -> dict:
    """The index entry of a failed group; ``transient``: a fault a rerun retries (the message says so)."""
    if transient:
        error += " (a fault of the machine, not of the files: the next run retries this group)"
    return {"name": name, "status": "failed", "clips": None, "frames": None, "seconds": round(seconds, 3),
            "error": error, "mean_rotation_rmse_deg": {}, "key": key, "transient": transient}


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return text or type(error).__name__


def _identify_and_publish(job: GroupJob, hashes: dict[str, str], key: str, started: float, cpu_started: float,
                          caught: list) -> dict:
    group, options = job.group, job.options
    clips = [*group.files_with_suffix(".bvh"), *group.files_with_suffix(".amc")]
    motions = group_files.read_group(group.files_with_suffix(".bvh"), group.files_with_suffix(SKELETON_SUFFIX),
                                     group.files_with_suffix(".amc"), amc_fps=options.amc_fps,
                                     skip_frames=options.skip_frames)
    run = experiment.Experiment(motions, options.settings)
    for _ in run.steps():
        pass
    result = run.result
    document = report.build_report(result, run.group, blender=BLENDER_NONE, files=clips)
    document["source"] = {"key": key, "files": [{"path": p, "sha256": h} for p, h in sorted(hashes.items())]}
    entry = {"name": group.name, "status": "ok", "clips": len(run.group),
             "frames": int(sum(m.n_frames for m in run.group)), "seconds": round(time.perf_counter() - started, 3),
             "error": None, "mean_rotation_rmse_deg": mean_rotation_rmse(result), "key": key,
             "generation_baselines_deg": result.mean_baselines(),
             "cpu_seconds": round(time.process_time() - cpu_started, 3), "warnings": warning_counts(caught)}
    texts = {"report.json": report.report_json(document), "report.csv": report.report_csv(document),
             "rmse.svg": figures.rmse_figure(result)}
    if figures.has_input_channels(result):
        texts["inputs.svg"] = figures.inputs_figure(result)
    texts[ENTRY_FILE] = json.dumps(entry, indent=1, allow_nan=False) + "\n"  # last: its presence means complete
    publish_folder(Path(job.out), group.name, texts, inputs=hashes)
    return entry


def mean_rotation_rmse(result) -> dict:
    """``{evaluation: {kind: mean over clips of the clip's mean rotation RMSE [deg]}}``."""
    return {evaluation: result.mean_rotation_rmse(evaluation) for evaluation in result.settings.evaluate}


def read_entry(out: Path, name: str) -> dict | None:
    """The entry of a published group folder, or None when it is missing, incomplete or unreadable."""
    folder = out / name
    try:
        entry = json.loads((folder / ENTRY_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(entry, dict) or entry.get("status") != "ok":
        return None
    if not all((folder / file_name).is_file() for file_name in REPORT_FILES):
        return None
    return entry
