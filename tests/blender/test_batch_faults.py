"""scripts/motion_lds_batch.py under faults: each ends in one line and a status, with nothing half-written.

Ctrl-C (130), a full disk, a --save-models name taken by a folder, files Blender's importer would
misread, numbers beyond their bounds, the same file twice, names holding terminal escapes (2 or 0).
"""

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.blender.batch_process import RECORD, SCRIPT, run_batch

REPO_ROOT = Path(__file__).resolve().parents[2]
FAST = ["--inputs", "sine", "--order", "2"]


def one_line(completed) -> str:
    message = completed.stderr.strip()
    assert len(message.splitlines()) == 1 and "Traceback" not in message, completed.stderr
    return message


@pytest.fixture(scope="module")
def samples(core, tmp_path_factory):
    folder = tmp_path_factory.mktemp("samples")
    return [Path(p) for p in core.synthetic.write_sample_group(folder, actions=("walk",), n_performers=3,
                                                                n_frames=(60, 80), seed=5)]


def test_ctrl_c_ends_in_one_line_status_130_and_writes_nothing(extension, samples, tmp_path):
    out = tmp_path / "out"
    environment = dict(os.environ, BLENDER_USER_RESOURCES=str(extension.profile))
    process = subprocess.Popen([sys.executable, str(SCRIPT), "--bvh", *map(str, samples), "--out", str(out),
                                "--inputs", "median,average,sine"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=environment, cwd=REPO_ROOT)
    for line in process.stdout:  # interrupt the identification, the longest step
        if line.startswith("[  1/"):
            process.send_signal(signal.SIGINT)
            break
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    assert stderr.strip() == "motion_lds_batch: interrupted; nothing was written to the output folder"
    assert not out.exists() and not list(tmp_path.glob(".motion_lds-*"))


@pytest.fixture
def full_disk(tmp_path):
    """A 256 kB tmpfs: room for the reports, not for result.blend (skipped where mounting is not allowed)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def test_a_full_disk_says_so_in_one_line_and_publishes_nothing(extension, samples, full_disk):
    out = full_disk / "out"
    completed = run_batch(["--bvh", *samples, "--out", out, *FAST], extension.profile)
    assert completed.returncode == 2
    message = one_line(completed)
    assert f"output folder '{out}' cannot be written" in message, message
    # which write meets the full disk first depends on the Blender version's file sizes: a report file
    # (the system's ENOSPC) or result.blend (Blender's own error, which the batch explains)
    assert "No space left on device" in message or ("result.blend" in message and "the disk is full" in message), \
        message
    assert not out.exists() and list(full_disk.iterdir()) == []


def test_a_model_file_name_taken_by_a_folder_is_refused_before_anything_is_published(extension, samples, tmp_path):
    models = tmp_path / "models"
    taken = models / f"{samples[0].stem}__sine__reconstruction.json"
    taken.mkdir(parents=True)
    out = tmp_path / "out"
    completed = run_batch(["--bvh", *samples, "--out", out, *FAST, "--save-models", models], extension.profile)
    assert completed.returncode == 2
    message = one_line(completed)
    assert f"'{taken}' exists and is a folder Motion LDS did not write" in message, message
    assert not out.exists() and sorted(p.name for p in models.iterdir()) == [taken.name]


def test_files_blender_would_misread_are_imported_from_a_normalised_copy(extension, samples, tmp_path):
    bom = tmp_path / "bom.bvh"
    bom.write_bytes(b"\xef\xbb\xbf" + samples[0].read_bytes())
    brace = tmp_path / "brace.bvh"
    text = samples[1].read_text()
    root = next(line for line in text.splitlines() if line.startswith("ROOT"))
    brace.write_text(text.replace(f"{root}\n{{", f"{root} {{", 1))
    out = tmp_path / "out"
    completed = run_batch(["--bvh", bom, brace, samples[2], "--out", out, *FAST], extension.profile)
    assert completed.returncode == 0, completed.stderr
    assert "imported 3 clips: bom (" in completed.stdout and "brace (" in completed.stdout
    assert (out / "report.json").is_file()


@pytest.mark.parametrize("arguments, words", [
    (["--amc-fps", "nan"], "--amc-fps: frame rate nan fps is outside 1-1000 fps"),
    (["--amc-fps", "-120"], "--amc-fps: frame rate -120 fps is outside 1-1000 fps"),
    (["--generate", "time:1e12"], "generation mode 'time:1e12' would make "),
    (["--generate", "reference:median:1e14"], "would make 1e+14 frames"),
    (["--generate", "sine:period=40,cycles=1e12"], "would make 4e+13 frames, more than the limit of 1,000,000 frames"),
])
def test_numbers_beyond_their_bounds_exit_2_at_once(extension, samples, tmp_path, arguments, words):
    out = tmp_path / "out"
    completed = run_batch(["--bvh", *samples, "--out", out, *FAST, *arguments], extension.profile, timeout=120)
    assert completed.returncode == 2 and words in one_line(completed), completed.stderr
    assert "imported" not in completed.stdout and not out.exists()


def test_the_same_file_twice_and_a_fifo_are_refused(extension, samples, tmp_path):
    link = tmp_path / "again.bvh"
    link.symlink_to(samples[0])
    completed = run_batch(["--bvh", samples[0], samples[1], link, "--out", tmp_path / "out"], extension.profile)
    assert completed.returncode == 2
    assert f"'{link}' and '{samples[0]}' are the same file" in one_line(completed)
    fifo = tmp_path / "pipe.bvh"
    os.mkfifo(fifo)
    completed = run_batch(["--bvh", samples[0], fifo, "--out", tmp_path / "out"], extension.profile, timeout=60)
    assert completed.returncode == 2 and f"'{fifo}': not a regular file" in one_line(completed)


def test_terminal_escapes_in_names_are_printed_escaped(extension, samples, tmp_path):
    strange = tmp_path / "walk\x1b[2J\nclear.bvh"
    strange.write_bytes(samples[0].read_bytes())
    completed = run_batch(["--bvh", strange, samples[1], "--out", tmp_path / "out", *FAST, "--name", "g\x1b[31m"],
                          extension.profile)
    assert completed.returncode == 0, completed.stderr
    assert "\x1b" not in completed.stdout + completed.stderr
    assert "walk\\x1b[2J\\nclear" in completed.stdout and "g\\x1b[31m:" in completed.stdout
    missing = tmp_path / "gone\x1b[2J.bvh"
    completed = run_batch(["--bvh", missing, samples[1], "--out", tmp_path / "out2"], extension.profile)
    assert completed.returncode == 2 and "gone\\x1b[2J.bvh" in one_line(completed)


def test_an_unstable_model_file_warns_and_its_generation_is_refused(extension, samples, tmp_path):
    models = tmp_path / "models"
    completed = run_batch(["--bvh", *samples, "--out", tmp_path / "first", *FAST, "--save-models", models],
                          extension.profile)
    assert completed.returncode == 0, completed.stderr
    # spectral radius 2: 3.5e73 deg were written before the guard
    for path in (p for p in models.glob("*.json") if p.name != RECORD):
        document = json.loads(path.read_text())
        entry = document["lds"]["A"]
        a = np.array(entry["data"]).reshape(entry["shape"])
        entry["data"] = (a * 2.0 / max(abs(np.linalg.eigvals(a)))).ravel().tolist()
        path.write_text(json.dumps(document))
    out = tmp_path / "out"
    completed = run_batch(["--bvh", *samples, "--out", out, *FAST, "--load-models", models, "--generate", "time:2"],
                          extension.profile)
    assert completed.returncode == 2
    assert re.search(r"^motion_lds_batch: generate time 2: generated frame \d+, bone '\w+': ", one_line(completed))
    assert "warning: ModelWarning:" in completed.stdout and "spectral radius 2 > 1" in completed.stdout
    assert not out.exists()
