"""Faults on real Dask: a worker process killed mid-run, and Ctrl-C (SIGINT) of the command."""

import logging
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from distributed import Client, LocalCluster

from core import owned_output
from core.experiment import Settings
from motion_library import layout, runner
from motion_library.group_task import GroupOptions

OPTIONS = GroupOptions(Settings(order=4))


def _wait_for(condition, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step)
    return False


def _finished_groups(out) -> int:
    return sum((out / name / "group.json").is_file() for name in os.listdir(out) if not name.startswith("."))


def _kill_a_busy_worker(client, out, killed: list) -> None:
    """Once one group is published, SIGKILL a worker process that has a task."""
    if not _wait_for(lambda: _finished_groups(out) >= 1, timeout=120):
        return
    pids = client.run(os.getpid)
    busy = [address for address, keys in client.processing().items() if keys]
    if busy:
        os.kill(pids[busy[0]], signal.SIGKILL)
        killed.append(pids[busy[0]])


def test_a_killed_worker_process_is_replaced_and_the_library_ends_complete(helpers, tmp_path):
    library = helpers.write_library(tmp_path / "library", 8, corrupt=False, n_frames=(60, 70))
    out = tmp_path / "out"
    groups = layout.groups_from_folder(library)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        before = set(client.run(os.getpid).values())
        with owned_output.hold(out, "test"):
            jobs, kept = runner.prepare(groups, OPTIONS, out)
            killed = []
            killer = threading.Thread(target=_kill_a_busy_worker, args=(client, out, killed), daemon=True)
            killer.start()
            outcome = runner.run_library(client, jobs, kept, OPTIONS, out, progress=False)
        killer.join(timeout=5)
        assert client.wait_for_workers(2, timeout=60) is None
        after = set(client.run(os.getpid).values())
    assert killed and killed[0] in before and killed[0] not in after  # the nanny started a new worker
    assert not outcome.interrupted
    document = helpers.read_index(out)
    assert document["complete"] and document["totals"] == {"ok": 8, "failed": 0, "skipped": 0}
    names = [group["name"] for group in document["groups"]]
    assert len(names) == len(set(names)) == 8
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(names)
    for name in names:
        helpers.assert_group_complete(out / name)
    helpers.assert_no_leftovers(out)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
def test_ctrl_c_stops_cleanly_leaving_only_complete_groups_and_a_rerun_finishes(helpers, tmp_path):
    library = helpers.write_library(tmp_path / "library", 10, corrupt=False, n_frames=(60, 70))
    out = tmp_path / "out"
    command = [sys.executable, str(helpers.SCRIPT), str(library), "--out", str(out), "--workers", "2",
               *helpers.FAST]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               cwd=helpers.REPO_ROOT)
    try:
        assert _wait_for(lambda: out.is_dir() and _finished_groups(out) >= 2, timeout=120)
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr, stderr
    document = helpers.read_index(out)
    finished = {group["name"] for group in document["groups"]}
    assert not document["complete"] and document["remaining"]
    assert finished.isdisjoint(document["remaining"]) and len(finished) + len(document["remaining"]) == 10
    published = {p.name for p in out.iterdir() if p.is_dir()}
    assert finished == published  # groups published while the cluster stopped are indexed too
    for name in published:
        helpers.assert_group_complete(out / name)
    helpers.assert_no_leftovers(out)
    completed = helpers.run_cli([library, "--out", out, "--workers", 2, *helpers.FAST])
    assert completed.returncode == 0, completed.stderr
    assert f"{10 - len(published)} computed, {len(published)} skipped" in completed.stdout, completed.stdout
    assert helpers.read_index(out)["complete"]
