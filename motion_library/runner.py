"""Running a library on Dask distributed: the cluster, which groups to (re)compute, and the faults.

One task per group (:func:`motion_library.group_task.run_group`); a task gets paths and
settings, returns its small index entry, and publishes its folder itself. The client writes
the index after every finished group, so an interrupted run leaves an index of what is done.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import logging
import os
import uuid
from dataclasses import dataclass
from pathlib import Path

from core import owned_output

from . import index
from .group_task import GroupJob, GroupOptions, failed_entry, file_sha256, group_key, read_entry, run_group
from .layout import Group
from .progress import ProgressBar

CONNECT_TIMEOUT = 10  # [s] to reach an existing scheduler
WORKER_WAIT = 120  # [s] for the first worker to join


class LibraryError(Exception):
    """Bad arguments or an unusable cluster; the message is the one line the user sees."""


def default_workers() -> int:
    """One worker process per core this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None, *, verbose: bool = False):
    """A Dask client: of an existing cluster at ``scheduler`` (tcp://HOST:PORT), or of an embedded LocalCluster.

    The embedded cluster has ``workers`` single-threaded worker processes (default: one per core)
    and is closed on exit; its workers log only criticals, or warnings and errors when ``verbose``.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        check_address(scheduler)
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as error:
            raise LibraryError(f"scheduler {scheduler}: cannot connect ({error})") from None
        with contextlib.closing(client):
            check_workers(client, scheduler)
            yield client
        return
    # the workers' own logging: a worker still beating its heart while the cluster closes (after Ctrl-C, or
    # late on a busy machine) logs the lost scheduler as an ERROR with a traceback; the run says what failed
    cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.WARNING if verbose else logging.CRITICAL)
    with contextlib.closing(cluster), contextlib.closing(Client(cluster)) as client:
        yield client


def check_address(scheduler: str) -> None:
    """LibraryError unless ``scheduler`` is an address Dask can connect to (scheme, host and port 1-65535)."""
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends

    try:
        scheme, location = parse_address(scheduler)
        if scheme not in backends:
            raise ValueError(f"unknown scheme {scheme!r}; known: {', '.join(sorted(backends))}")
        host, port = parse_host_port(location) if scheme in ("tcp", "tls") else (location, None)
        if not host or (port is not None and not 1 <= int(port) <= 65535):
            raise ValueError("no host" if not host else f"port {port} is not in 1-65535")
    except (ValueError, TypeError) as error:
        raise LibraryError(f"--scheduler {scheduler!r} is not a scheduler address such as tcp://HOST:8786 "
                           f"({' '.join(str(error).split())})") from None


def _quiet_shutdown() -> None:
    """After Ctrl-C, Dask's client loop may log its own half-run callbacks as tracebacks while it
    cancels; the run reports the interruption in one line, so those loggers say only criticals."""
    for name in ("tornado.application", "asyncio", "distributed"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def check_workers(client, scheduler: str) -> None:
    """Workers exist and can import this project (they need the checkout on their PYTHONPATH)."""
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT)
    except TimeoutError:
        raise LibraryError(f"scheduler {scheduler}: no worker joined within {WORKER_WAIT} s") from None
    # a lambda is shipped by value, so this runs even where this package cannot be imported
    found = client.run(lambda: all(importlib.util.find_spec(name) is not None for name in ("core", "motion_library")))
    lacking = sorted(address for address, ok in found.items() if not ok)
    if lacking:
        raise LibraryError(f"worker {lacking[0]} cannot import the Motion LDS core: start every worker with "
                           "PYTHONPATH set to the checkout")


@dataclass
class LibraryRun:
    """The outcome: the final index document and whether Ctrl-C stopped the run."""

    document: dict
    interrupted: bool

    @property
    def failed(self) -> list[dict]:
        return [g for g in self.document["groups"] if g["status"] == "failed"]


def plan(groups: list[Group], options: GroupOptions, out: Path, *,
         retry_failed: bool = False) -> tuple[list[GroupJob], list[dict]]:
    """(groups to compute, entries kept from earlier runs).

    A group is kept as "skipped" when its published folder's key equals the key of its files'
    current bytes and these options, and kept as "failed" (with its earlier error) when the
    previous index recorded a failure under that same key, unless ``retry_failed``.
    """
    earlier_failures = {} if retry_failed else _earlier_failures(out)
    jobs, kept = [], []
    for group in groups:
        key = group_key({path: file_sha256(path) for path in group.files}, options)
        entry = read_entry(out, group.name)
        failure = earlier_failures.get(group.name)
        if entry is not None and entry.get("key") == key:
            kept.append({**entry, "status": "skipped"})
        elif failure is not None and failure.get("key") == key:
            kept.append(failure)
        else:
            jobs.append(GroupJob(group, options, str(out)))
    return jobs, kept


def _earlier_failures(out: Path) -> dict[str, dict]:
    """{group: entry} of the failures in ``out/library.json``; a task that died has no key, and a transient
    failure (a full disk) is no failure of the files: both are retried."""
    try:
        document = json.loads((out / "library.json").read_text(encoding="utf-8"))
        groups = document["groups"]
        return {g["name"]: g for g in groups
                if g.get("status") == "failed" and g.get("key") and not g.get("transient")}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def prepare(groups: list[Group], options: GroupOptions, out: Path, *,
            retry_failed: bool = False) -> tuple[list[GroupJob], list[dict]]:
    """Check that ``out`` (held by this run) may take the index, remove stale staging, and :func:`plan` the run.

    Raises
    ------
    core.owned_output.OutputError
        An index file in ``out`` was not written by Motion LDS.
    """
    owned_output.check_replaceable(out, index.INDEX_FILES)
    owned_output.remove_stale_staging(out)
    return plan(groups, options, out, retry_failed=retry_failed)


def run_library(client, jobs: list[GroupJob], kept: list[dict], options: GroupOptions, out: Path, *,
                progress: bool = True, verbose: bool = False) -> LibraryRun:
    """Compute ``jobs`` on ``client`` (None when there is none), keep the ``kept`` entries, and write the index.

    Ctrl-C (KeyboardInterrupt) cancels the remaining tasks and returns ``interrupted=True``;
    the index then lists the finished groups and names the remaining ones. ``verbose``: the tasks print
    every warning (each entry counts them either way).
    """
    entries = {entry["name"]: entry for entry in kept}
    remaining = {job.group.name for job in jobs}
    described = options.as_dict()
    index.write_index(out, entries.values(), described, remaining)
    bar = ProgressBar(len(jobs) + len(kept), sum(e["status"] == "skipped" for e in kept),
                      sum(e["status"] == "failed" for e in kept), enabled=progress)
    bar.draw()
    futures = {client.submit(run_group, job, verbose=verbose,
                             key=f"motion-lds-group-{job.group.name}-{uuid.uuid4().hex}"): job for job in jobs}
    interrupted = False
    try:
        for future in _as_completed(futures):
            entry = _entry_of(future, futures[future])
            entries[entry["name"]] = entry
            remaining.discard(entry["name"])
            index.write_index(out, entries.values(), described, remaining)
            bar.advance(entry["status"])
    except KeyboardInterrupt:
        interrupted = True
        _quiet_shutdown()
        client.cancel(list(futures))
    finally:
        bar.close()
    document = index.write_index(out, entries.values(), described, remaining)
    owned_output.remove_stale_staging(out)  # of workers that died mid-task
    return LibraryRun(document, interrupted)


def record_published(out: Path, jobs: list[GroupJob], outcome: LibraryRun) -> LibraryRun:
    """After an interruption (and once the cluster is closed): add the groups whose tasks published their
    folder before they stopped, though the client never saw their results, to the index."""
    document = outcome.document
    waiting = [job for job in jobs if job.group.name in set(document["remaining"])]
    found = _published_meanwhile(out, waiting)
    if not found:
        return outcome
    entries = [*document["groups"], *found.values()]
    remaining = set(document["remaining"]) - set(found)
    return LibraryRun(index.write_index(out, entries, document["options"], remaining), outcome.interrupted)


def _published_meanwhile(out: Path, jobs: list[GroupJob]) -> dict[str, dict]:
    """Entries of groups whose tasks published their folder but whose results the client has not seen."""
    found = {}
    for job in jobs:
        entry = read_entry(out, job.group.name)
        key = group_key({path: file_sha256(path) for path in job.group.files}, job.options)
        if entry is not None and entry.get("key") == key:
            found[job.group.name] = entry
    return found


def _as_completed(futures):
    if not futures:  # distributed.as_completed needs a client even for no futures
        return iter(())
    from distributed import as_completed

    return as_completed(futures)


def _entry_of(future, job: GroupJob) -> dict:
    """The task's entry, or a failed entry when the task itself died (e.g. its workers kept being killed)."""
    if future.status == "finished":
        return future.result()
    error = future.exception()
    message = " ".join(str(error).split()) or type(error).__name__
    return failed_entry(job.group.name, f"task failed: {type(error).__name__}: {message}", None, 0.0)
