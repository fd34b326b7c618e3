"""The library never removes or replaces what Motion LDS did not write (every run_cli also hashes its inputs)."""

import json
import subprocess
import sys
import time

import pytest

from core import owned_output


@pytest.fixture
def small_library(helpers, tmp_path):
    return helpers.write_library(tmp_path / "library", 1, corrupt=False, n_frames=(50, 55))


def _one_line(completed):
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in completed.stderr, completed.stderr
    return lines[0]


@pytest.mark.parametrize("where", ["library", "inside", "holding"])
def test_an_output_folder_among_the_inputs_is_refused_and_nothing_is_written(helpers, small_library, where):
    out = {"library": small_library, "inside": small_library / "results",
           "holding": small_library.parent}[where]
    before = helpers.untouched.file_hashes(small_library.parent)
    completed = helpers.run_cli([small_library, "--out", out, *helpers.FAST])
    assert completed.returncode == 2
    line = _one_line(completed)
    assert "--out" in line and str(small_library) in line, line
    assert helpers.untouched.file_hashes(small_library.parent) == before
    assert not (small_library / "results").exists()


def test_a_manifest_output_folder_holding_a_listed_file_is_refused(helpers, small_library):
    clips = sorted(str(p) for p in small_library.rglob("*.bvh"))
    manifest = small_library.parent / "groups.csv"
    manifest.write_text("group,file\n" + "".join(f"walk,{clip}\n" for clip in clips))
    completed = helpers.run_cli(["--manifest", manifest, "--out", small_library, *helpers.FAST])
    assert completed.returncode == 2
    assert "holds the input" in _one_line(completed) or "is the input" in completed.stderr


def test_unrelated_entries_and_foreign_folders_in_the_output_are_left_alone(helpers, small_library, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".tmp-my-notes").mkdir()
    (out / ".tmp-my-notes" / "n.txt").write_text("mine")
    (out / ".old-thesis.tex").write_text("\\documentclass{article}")
    group = next(p.name for p in small_library.iterdir() if p.is_dir())
    (out / group).mkdir()  # a folder of the user's with the group's name
    (out / group / "report.json").write_text("{}")
    completed = helpers.run_cli([small_library, "--out", out, *helpers.FAST])  # run_cli checks all three
    assert completed.returncode == 3, completed.stderr
    document = helpers.read_index(out)
    failed = helpers.by_name(document)[group]
    assert failed["status"] == "failed" and "Motion LDS did not write" in failed["error"], failed
    assert (out / group / "report.json").read_text() == "{}"


def test_a_file_added_to_a_published_group_keeps_the_group_from_being_replaced(helpers, small_library, tmp_path):
    out = tmp_path / "out"
    assert helpers.run_cli([small_library, "--out", out, *helpers.FAST]).returncode == 0
    group = next(p for p in out.iterdir() if p.is_dir() and not p.name.startswith("."))
    (group / "my_notes.txt").write_text("keep me")
    clip = next(small_library.rglob("*.bvh"))
    clip.write_text(clip.read_text().replace("Frame Time:", "Frame Time: ", 1))  # a changed input: recompute
    completed = helpers.run_cli([small_library, "--out", out, *helpers.FAST])
    assert completed.returncode == 3
    assert (group / "my_notes.txt").read_text() == "keep me"
    assert "my_notes.txt" in helpers.by_name(helpers.read_index(out))[group.name]["error"]


def test_a_foreign_index_file_is_refused_before_any_work(helpers, small_library, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "library.csv").write_text("my,own,table\n")
    completed = helpers.run_cli([small_library, "--out", out, *helpers.FAST])
    assert completed.returncode == 2
    assert "library.csv" in _one_line(completed) and "not written by Motion LDS" in completed.stderr
    assert (out / "library.csv").read_text() == "my,own,table\n"


def test_stale_staging_of_a_dead_process_is_removed_and_a_live_ones_is_kept(helpers, small_library, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(dead.stdout)
    host = owned_output.temporary_name("group").split("-")[2]
    stale = out / f"{owned_output.PREFIX}group-{host}-{dead_pid}-0123abcd"
    stale.mkdir()
    (stale / owned_output.STAGING_MARK).write_text("")
    stale_file = out / f"{owned_output.PREFIX}tmp-{host}-{dead_pid}-0123abcd-library.json"
    stale_file.write_text("partial")
    unmarked = out / f"{owned_output.PREFIX}group-{host}-{dead_pid}-4567abcd"  # named like staging, not marked
    unmarked.mkdir()
    with subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"]) as sleeper:
        live = out / f"{owned_output.PREFIX}group-{host}-{sleeper.pid}-89abcdef"
        live.mkdir()
        (live / owned_output.STAGING_MARK).write_text("")
        try:
            assert helpers.run_cli([small_library, "--out", out, *helpers.FAST]).returncode == 0
        finally:
            sleeper.kill()
        assert live.is_dir() and unmarked.is_dir()
    assert not stale.exists() and not stale_file.exists()


def test_a_second_run_on_the_same_output_folder_says_which_run_holds_it(helpers, small_library, tmp_path):
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; sys.path.insert(0, sys.argv[1]); from core import owned_output\n"
         "with owned_output.hold(__import__('pathlib').Path(sys.argv[2]), 'motion_lds_library'):\n"
         "    print('held', flush=True); time.sleep(600)", str(helpers.REPO_ROOT), str(out)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        started = time.monotonic()
        completed = helpers.run_cli([small_library, "--out", out, *helpers.FAST])
        assert time.monotonic() - started < 60  # refused at once, not after computing
    finally:
        holder.kill()
        holder.wait()
    assert completed.returncode == 2
    line = _one_line(completed)
    assert "in use by motion_lds_library" in line and f"process {holder.pid}" in line, line
    assert not (out / "library.json").exists()
    assert json.loads((out / owned_output.LOCK_FILE).read_text())["pid"] == holder.pid
    assert helpers.run_cli([small_library, "--out", out, *helpers.FAST]).returncode == 0  # the lock died with it
