"""The batch never removes or replaces what Motion LDS did not write: real bpy processes, real files.

Every run here goes through ``run_untouched``, which hashes the inputs and the unrelated files of
the output folders before and after the run.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.blender.batch_process import SCRIPT, run_batch
from tests.untouched import file_hashes

REPO_ROOT = Path(__file__).resolve().parents[2]
FAST = ("--inputs", "sine", "--order", "2", "--quiet")


@pytest.fixture(scope="module")
def walks(core, tmp_path_factory):
    folder = tmp_path_factory.mktemp("walks")
    return [Path(p) for p in core.synthetic.write_sample_group(folder, actions=("walk",), n_performers=3,
                                                                n_frames=(60, 70), seed=3)]


def _one_line(completed) -> str:
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in completed.stderr, completed.stderr
    return lines[0]


def test_an_output_folder_holding_an_input_is_refused_and_one_beside_them_is_fine(extension, walks):
    folder = walks[0].parent
    before = file_hashes(folder)
    for out in (folder, folder.parent):
        completed = run_batch(["--bvh", *walks, "--out", out, *FAST], extension.profile)
        assert completed.returncode == 2
        line = _one_line(completed)
        assert f"--out '{out.resolve()}' holds the input '{walks[0].resolve()}'" in line, line
    assert file_hashes(folder) == before
    beside = run_batch(["--bvh", *walks, "--out", folder / "results", *FAST], extension.profile)
    assert beside.returncode == 0, beside.stderr  # a subfolder next to the clips: nothing there is replaced
    assert {path: digest for path, digest in file_hashes(folder).items() if "results" not in path} == before


def test_a_generated_clip_fed_back_with_out_its_own_folder_is_refused_unchanged(extension, walks, tmp_path):
    out = tmp_path / "out"
    first = run_batch(["--bvh", *walks, "--out", out, *FAST, "--generate", "time:2", "--allow-outside-envelope"],
                      extension.profile)  # order 2 on short synthetic walks: the quality is not what is tested
    assert first.returncode == 0, first.stderr
    generated = next(out.glob("generated_*.bvh"))
    copies = [out / w.name for w in walks[1:]]
    for walk, copy in zip(walks[1:], copies):
        copy.write_bytes(walk.read_bytes())
    before = generated.read_bytes()
    again = run_batch(["--bvh", generated, *copies, "--out", out, *FAST, "--generate", "time:2",
                       "--allow-outside-envelope"],
                      extension.profile)
    assert again.returncode == 2 and "lies inside" not in again.stderr
    assert "holds the input" in _one_line(again)
    assert generated.read_bytes() == before


def test_models_saved_where_clips_are_loaded_from_are_refused(extension, walks, tmp_path):
    completed = run_batch(["--bvh", *walks, "--out", tmp_path / "out", *FAST, "--save-models", walks[0].parent],
                          extension.profile)
    assert completed.returncode == 2 and "--save-models" in _one_line(completed)


def test_a_users_file_under_an_output_name_is_left_alone_and_nothing_is_published(extension, walks, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "rmse.svg").write_text("<svg>my own figure</svg>")
    completed = run_batch(["--bvh", *walks, "--out", out, *FAST], extension.profile)
    assert completed.returncode == 2
    assert f"'{out / 'rmse.svg'}' exists and was not written by Motion LDS" in _one_line(completed)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "rmse.svg"]


def test_a_rerun_replaces_its_own_outputs_but_not_one_the_user_edited(extension, walks, tmp_path):
    out = tmp_path / "out"
    assert run_batch(["--bvh", *walks, "--out", out, *FAST], extension.profile).returncode == 0
    assert run_batch(["--bvh", *walks, "--out", out, *FAST], extension.profile).returncode == 0
    (out / "report.csv").write_text("edited by hand\n")
    completed = run_batch(["--bvh", *walks, "--out", out, *FAST], extension.profile)
    assert completed.returncode == 2 and "changed since Motion LDS wrote it" in _one_line(completed)
    assert (out / "report.csv").read_text() == "edited by hand\n"


def _staging(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith(".motion_lds-batch-"))


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL is POSIX")
def test_a_killed_batch_leaves_staging_that_the_next_run_removes_and_two_runs_never_share_a_folder(
        extension, walks, tmp_path):
    out = tmp_path / "out"
    environment = dict(os.environ, BLENDER_USER_RESOURCES=str(extension.profile))
    command = [sys.executable, str(SCRIPT), "--bvh", *map(str, walks), "--out", str(out)]  # the paper's inputs
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=environment, cwd=REPO_ROOT)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not (out.is_dir() and _staging(out)):
            time.sleep(0.1)
        assert _staging(out), "the batch never staged"
        second = run_batch(["--bvh", *walks, "--out", out, *FAST], extension.profile)
        assert second.returncode == 2
        line = _one_line(second)
        assert "is in use by motion_lds_batch" in line and f"process {process.pid}" in line, line
        os.kill(process.pid, signal.SIGKILL)
        process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    left = _staging(out)
    assert left and all(f"-{process.pid}-" in name for name in left)
    completed = run_batch(["--bvh", *walks, "--out", out, *FAST], extension.profile)
    assert completed.returncode == 0, completed.stderr
    assert not _staging(out)
    assert json.loads((out / ".motion_lds-owned.json").read_text())["writer"] == "motion_lds_batch"
