"""core.owned_output: what a run may replace, where it stages, and one run per output folder."""

import os
import subprocess
import sys

import pytest

from core import owned_output


def test_an_output_apart_from_the_inputs_passes_and_every_overlap_is_refused(tmp_path):
    clips = tmp_path / "clips"
    clips.mkdir()
    clip = clips / "a.bvh"
    clip.write_text("x")
    owned_output.check_apart({"--out": tmp_path / "out"}, [clip, clips])
    for out, relation in ((clips, "is the input"), (clips / "res", "lies inside the input"),
                          (tmp_path, "holds the input"), (clip, "is the input")):
        with pytest.raises(owned_output.OutputError, match=relation) as raised:
            owned_output.check_apart({"--out": out}, [clip] if out == clip else [clips])
        assert str(out.resolve()) in str(raised.value)


def test_only_recorded_unchanged_files_and_marked_unchanged_folders_may_be_replaced(tmp_path):
    owned_output.write_owned(tmp_path, "report.json", b"{}")
    owned_output.check_replaceable(tmp_path, ["report.json", "absent.svg"])
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(owned_output.OutputError, match="notes.txt' exists and was not written by Motion LDS"):
        owned_output.check_replaceable(tmp_path, ["notes.txt"])
    (tmp_path / "report.json").write_text('{"edited": 1}')
    with pytest.raises(owned_output.OutputError, match="was changed since Motion LDS wrote it"):
        owned_output.write_owned(tmp_path, "report.json", b"{}")
    assert (tmp_path / "report.json").read_text() == '{"edited": 1}'
    group = tmp_path / "walk"
    group.mkdir()
    (group / "a.txt").write_bytes(b"a")
    with pytest.raises(owned_output.OutputError, match="a folder Motion LDS did not write"):
        owned_output.check_replaceable(tmp_path, ["walk"])
    (group / owned_output.FOLDER_MARK).write_bytes(owned_output.folder_mark({"a.txt": b"a"}))
    owned_output.check_replaceable(tmp_path, ["walk"])
    (group / "b.txt").write_text("added by the user")
    with pytest.raises(owned_output.OutputError, match="holds 'b.txt'"):
        owned_output.check_replaceable(tmp_path, ["walk"])


def test_a_foreign_or_broken_record_owns_nothing(tmp_path):
    (tmp_path / "report.json").write_text("{}")
    for text in ('{"program": "other", "files": {"report.json": "x"}}', "[" * 100000, "not json",
                 '{"program": "motion_lds", "files": ["report.json"]}'):
        (tmp_path / owned_output.RECORD_FILE).write_text(text)
        assert owned_output.read_record(tmp_path) == {}
        with pytest.raises(owned_output.OutputError):
            owned_output.check_replaceable(tmp_path, ["report.json"])


def test_moved_files_are_checked_first_and_recorded_with_their_hashes(tmp_path):
    staging, out = tmp_path / "staging", tmp_path / "out"
    staging.mkdir()
    out.mkdir()
    (out / "b.txt").write_text("user's")
    staged = [staging / "a.txt", staging / "b.txt"]
    for path in staged:
        path.write_text(path.name)
    with pytest.raises(owned_output.OutputError, match="b.txt"):
        owned_output.move_owned(staged, out)
    assert not (out / "a.txt").exists()  # nothing moved: the check came first
    (out / "b.txt").unlink()
    owned_output.move_owned(staged, out)
    assert owned_output.read_record(out) == {p.name: [owned_output.sha256_of(p.name.encode())] for p in staged}


def test_a_write_stopped_between_its_record_and_its_rename_still_owns_either_version(tmp_path):
    owned_output.write_owned(tmp_path, "library.json", b"old")
    owned_output.record_written(tmp_path, {"library.json": owned_output.sha256_of(b"new")}, pending=True)
    owned_output.check_replaceable(tmp_path, ["library.json"])  # stopped before the rename: the old bytes
    (tmp_path / "library.json").write_bytes(b"new")
    owned_output.check_replaceable(tmp_path, ["library.json"])  # stopped after it: the new bytes
    owned_output.write_owned(tmp_path, "library.json", b"newer")
    assert owned_output.read_record(tmp_path) == {"library.json": [owned_output.sha256_of(b"newer")]}


def test_staging_names_carry_the_process_and_only_dead_marked_staging_is_removed(tmp_path):
    mine = owned_output.make_staging(tmp_path, "batch")
    assert f"-{os.getpid()}-" in mine.name and (mine / owned_output.STAGING_MARK).is_file()
    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True).stdout)
    stale = tmp_path / mine.name.replace(f"-{os.getpid()}-", f"-{dead}-")
    stale.mkdir()
    (stale / owned_output.STAGING_MARK).write_text("")
    unmarked = tmp_path / (stale.name[:-8] + "fedcba98")
    unmarked.mkdir()
    users = [tmp_path / ".tmp-my-notes", tmp_path / ".old-thesis.tex", tmp_path / ".motion_lds-notes"]
    users[0].mkdir()
    users[1].write_text("thesis")
    users[2].write_text("mine")
    assert owned_output.remove_stale_staging(tmp_path) == [stale.name]
    assert mine.is_dir() and unmarked.is_dir() and all(p.exists() for p in users)


def test_one_run_holds_a_folder_and_the_second_is_told_which(tmp_path):
    out = tmp_path / "new" / "out"
    with owned_output.hold(out, "first_program"):
        with pytest.raises(owned_output.OutputError, match=rf"in use by first_program \(process {os.getpid()}"):
            with owned_output.hold(out, "second"):
                pass
    assert out.is_dir() and not any(out.iterdir())  # the lock goes with the run
    with owned_output.hold(out, "third"):
        pass
    failed = tmp_path / "failed"
    with pytest.raises(RuntimeError), owned_output.hold(failed, "x"):
        raise RuntimeError
    assert not failed.exists()  # created by a run that failed before writing: removed again
