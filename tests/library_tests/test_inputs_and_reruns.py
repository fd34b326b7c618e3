"""The library against odd inputs and machine faults: reserved group names, FIFOs and devices, bad scheduler
addresses and rates, a full disk a rerun retries, warnings counted per group, names printed escaped."""

import os
import subprocess
import threading

import pytest

from core.experiment import Settings
from motion_library import layout, runner
from motion_library.group_task import GroupJob, GroupOptions, file_sha256, run_group

OPTIONS = GroupOptions(Settings(order=4, inputs=("median", "zero")))


@pytest.mark.parametrize("name", ["library.json", "library.csv", "Library.SVG"])
def test_a_group_named_like_an_index_file_is_refused_in_folders_and_manifests(helpers, tmp_path, name):
    library = helpers.write_library(tmp_path / "library", 1, corrupt=False)
    os.rename(next(library.iterdir()), library / name)
    with pytest.raises(ValueError, match=rf"group name '{name}' is the name of one of the library's index files"):
        layout.groups_from_folder(library)
    manifest = tmp_path / "groups.csv"
    manifest.write_text(f"group,file\n{name},x.bvh\n")
    with pytest.raises(ValueError, match=rf"line 2: group name '{name}' is the name"):
        layout.groups_from_manifest(manifest)


def _finishes(function, *arguments, timeout=10.0):
    """The result of ``function(*arguments)``, asserting it returns within ``timeout`` [s] (a FIFO would block)."""
    result = []
    worker = threading.Thread(target=lambda: result.append(function(*arguments)), daemon=True)
    worker.start()
    worker.join(timeout)
    assert result, f"{function.__name__}{arguments} did not return within {timeout} s"
    return result[0]


def test_fifos_and_devices_in_a_manifest_fail_their_group_at_once(helpers, tmp_path):
    library = helpers.write_library(tmp_path / "library", 1, corrupt=False)
    clips = sorted(str(p) for p in next(library.iterdir()).iterdir())
    fifo = tmp_path / "pipe.bvh"
    os.mkfifo(fifo)
    assert _finishes(file_sha256, fifo) == _finishes(file_sha256, "/dev/zero") == "not a regular file"
    device = tmp_path / "zero.bvh"
    device.symlink_to("/dev/zero")
    out = tmp_path / "out"
    out.mkdir()
    for odd in (str(fifo), str(device)):
        group = layout.Group("odd", tuple(sorted([*clips[:2], odd])))
        entry = _finishes(run_group, GroupJob(group, OPTIONS, str(out)))
        assert entry["status"] == "failed" and "is not a regular file" in entry["error"], entry["error"]
        assert not entry["transient"]
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("address, words", [
    ("garbage", "missing port number"), ("tcp://host:notaport", "notaport"), ("http://host:1", "unknown scheme"),
    ("tcp://127.0.0.1:99999", "port 99999 is not in 1-65535"), ("tcp://:8786", "no host"),
])
def test_a_malformed_scheduler_address_is_one_line(address, words):
    with pytest.raises(runner.LibraryError, match=rf"^--scheduler '{address}' is not a scheduler address .*{words}"):
        runner.check_address(address)


def test_bad_scheduler_addresses_and_rates_exit_2_with_one_line(library, helpers, tmp_path):
    for arguments, expected in (
            (["--scheduler", "tcp://host:notaport"], "is not a scheduler address"),
            (["--amc-fps", "nan"], "--amc-fps: frame rate nan fps is outside 1-1000 fps"),
            (["--amc-fps", "-120"], "frame rate -120 fps is outside")):
        completed = helpers.run_cli([library, "--out", tmp_path / "out", *arguments], timeout=90)
        message = completed.stderr.strip()
        assert completed.returncode == 2 and len(message.splitlines()) == 1 and expected in message, message
        assert "Traceback" not in message


@pytest.fixture
def full_disk(tmp_path):
    """A 64 kB tmpfs: room for a group's reports, not for all of them (skipped where mounting is not allowed)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def test_a_full_disk_fails_the_group_as_transient_and_the_next_run_retries_it(helpers, tmp_path, full_disk):
    library = helpers.write_library(tmp_path / "library", 1, corrupt=True)
    good, bad = layout.groups_from_folder(library)
    (full_disk / "ballast").write_bytes(b"\0" * (60 << 10))  # fill the disk but a few kB
    out = full_disk / "out"
    out.mkdir()
    full = run_group(GroupJob(good, OPTIONS, str(out)))
    assert full["status"] == "failed" and full["transient"], full
    assert "No space left on device" in full["error"] and "the next run retries this group" in full["error"]
    broken = run_group(GroupJob(bad, OPTIONS, str(out)))
    assert broken["status"] == "failed" and not broken["transient"]
    (full_disk / "ballast").unlink()
    runner.index.write_index(out, [full, broken], OPTIONS.as_dict())
    jobs, kept = runner.plan([good, bad], OPTIONS, out)
    assert [job.group.name for job in jobs] == [good.name]  # the full disk is retried, the broken file is not
    assert [entry["name"] for entry in kept] == [bad.name]


def test_warnings_are_counted_per_group_with_the_first_of_each_kind_and_printed_only_when_verbose(
        helpers, tmp_path, capfd):
    library = helpers.write_library(tmp_path / "library", 1, corrupt=False)
    group = layout.groups_from_folder(library)[0]
    out = tmp_path / "out"
    out.mkdir()
    options = GroupOptions(Settings(order=4, inputs=("median",)))  # short clips: ill-posed identifications
    entry = run_group(GroupJob(group, options, str(out)))
    assert capfd.readouterr().err == ""
    counts = {item["category"]: item for item in entry["warnings"]}
    assert counts["IdentificationWarning"]["count"] >= 2 and counts["IdentificationWarning"]["first"]
    assert entry["status"] == "ok" and helpers.read_group_entry(out / group.name)["warnings"] == entry["warnings"]
    again = run_group(GroupJob(group, options, str(out)), verbose=True)
    printed = [line for line in capfd.readouterr().err.splitlines() if "IdentificationWarning" in line]
    assert len(printed) == counts["IdentificationWarning"]["count"] == again["warnings"][0]["count"]
    assert printed[0] == f"group '{group.name}': IdentificationWarning: {counts['IdentificationWarning']['first']}"


def test_group_names_with_terminal_escapes_are_printed_escaped(helpers, tmp_path):
    library = helpers.write_library(tmp_path / "library", 0, corrupt=True)
    os.rename(library / "zz_corrupt", library / "bad\x1b[2J")
    completed = helpers.run_cli([library, "--out", tmp_path / "out", "--workers", 1, *helpers.FAST, "--quiet"])
    assert completed.returncode == 3, completed.stderr
    assert "\x1b" not in completed.stderr and "group 'bad\\x1b[2J' failed" in completed.stderr, completed.stderr
