"""The library's parts without a cluster: layout, atomic publishing, index files, progress line, one task."""

import io
import json
import xml.etree.ElementTree as ElementTree

import pytest

from core import owned_output
from core.experiment import Settings
from motion_library import atomic, index, layout
from motion_library.group_task import GroupJob, GroupOptions, group_key, read_entry, run_group
from motion_library.progress import ProgressBar


def test_folder_layout_has_one_group_per_subfolder_with_clips(tmp_path):
    (tmp_path / "walk").mkdir()
    (tmp_path / "walk" / "b.bvh").write_text("x")
    (tmp_path / "walk" / "a.BVH").write_text("x")
    (tmp_path / "walk" / "notes.txt").write_text("x")
    (tmp_path / "squat").mkdir()
    for name in ("HDM_bd.asf", "HDM_bd_squat_1.amc"):
        (tmp_path / "squat" / name).write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden" / "c.bvh").write_text("x")
    groups = layout.groups_from_folder(tmp_path)
    assert [g.name for g in groups] == ["squat", "walk"]
    assert [p.rsplit("/", 1)[1] for p in groups[1].files] == ["a.BVH", "b.bvh"]
    assert groups[0].files_with_suffix(".asf")[0].endswith("HDM_bd.asf")
    with pytest.raises(ValueError, match="no subfolder"):
        layout.groups_from_folder(tmp_path / "empty")
    with pytest.raises(ValueError, match="no such folder"):
        layout.groups_from_folder(tmp_path / "nowhere")


def test_manifest_groups_files_relative_to_it_and_names_bad_lines(tmp_path):
    manifest = tmp_path / "groups.csv"
    manifest.write_text("group,file\nwalk,clips/b.bvh\nwalk,/abs/a.bvh\nrun,clips/c.bvh\n")
    groups = layout.groups_from_manifest(manifest)
    assert [(g.name, g.files) for g in groups] == [("run", (str(tmp_path / "clips" / "c.bvh"),)),
                                                  ("walk", ("/abs/a.bvh", str(tmp_path / "clips" / "b.bvh")))]
    for text, message in (("name,path\nwalk,a.bvh\n", "columns group,file"), ("group,file\n", "lists no file"),
                          ("group,file\nwalk,\n", "line 2: empty file"), ("group,file\n../up,a.bvh\n", "line 2"),
                          ("group,file\n.hidden,a.bvh\n", "folder name")):
        manifest.write_text(text)
        with pytest.raises(ValueError, match=message):
            layout.groups_from_manifest(manifest)
    with pytest.raises(ValueError, match="cannot be read"):
        layout.groups_from_manifest(tmp_path / "missing.csv")


def test_publishing_replaces_a_folder_whole_and_leaves_nothing_behind(tmp_path):
    atomic.publish_folder(tmp_path, "g", {"a.txt": "old", "b.txt": "old"})
    atomic.publish_folder(tmp_path, "g", {"a.txt": "new"})
    assert sorted(p.name for p in (tmp_path / "g").iterdir()) == [owned_output.FOLDER_MARK, "a.txt"]
    assert (tmp_path / "g" / "a.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g"]


ENTRIES = [
    {"name": "walk", "status": "ok", "clips": 3, "frames": 300, "seconds": 1.5, "error": None, "key": "k1",
     "mean_rotation_rmse_deg": {"reconstruction": {"median": 1.0, "sine": 3.0}}},
    {"name": "bad", "status": "failed", "clips": None, "frames": None, "seconds": 0.1, "key": "k2",
     "error": "BVH file 'x.bvh', line 3: truncated <here>", "mean_rotation_rmse_deg": {}},
    {"name": "push", "status": "skipped", "clips": 4, "frames": 400, "seconds": 2.0, "error": None, "key": "k3",
     "mean_rotation_rmse_deg": {"reconstruction": {"median": 2.0, "sine": 2.0}}},
]


def test_index_files_agree(tmp_path):
    document = index.write_index(tmp_path, ENTRIES, {"experiment": {}}, remaining={"later"})
    assert json.loads((tmp_path / "library.json").read_text()) == document
    assert [g["name"] for g in document["groups"]] == ["bad", "push", "walk"]
    assert document["totals"] == {"ok": 1, "failed": 1, "skipped": 1}
    assert not document["complete"] and document["remaining"] == ["later"]
    lines = (tmp_path / "library.csv").read_text().splitlines()
    assert lines[0] == ("name,status,clips,frames,seconds,error,"
                        "rmse_deg.reconstruction.median,rmse_deg.reconstruction.sine")
    assert lines[3] == "walk,ok,3,300,1.500000,,1.000000,3.000000"
    assert lines[1].startswith("bad,failed,,,") and lines[1].endswith(",,")
    svg = ElementTree.parse(tmp_path / "library.svg").getroot()
    rows = {g.get("data-group"): g for g in svg.iter("{http://www.w3.org/2000/svg}g")}
    assert "truncated <here>" in "".join(rows["bad"].itertext())
    fills = {r.get("data-input"): r.get("fill") for r in rows["walk"].iter("{http://www.w3.org/2000/svg}rect")}
    assert fills == {"median": "#2ca02c", "sine": "#d62728"}  # best of the row green, worst red


def test_progress_line_counts_done_failed_remaining_and_an_eta():
    stream = io.StringIO()
    bar = ProgressBar(10, skipped=3, failed=1, stream=stream)
    bar.advance("ok")
    bar.advance("failed")
    line = stream.getvalue().splitlines()[-1]
    assert "4 done (3 skipped), 2 failed, 4 remaining" in line and "ETA" in line and "ETA ?" not in line
    quiet = io.StringIO()
    ProgressBar(2, enabled=False, stream=quiet).advance("ok")
    assert quiet.getvalue() == ""


def test_one_task_in_process_publishes_its_group_and_its_key_follows_bytes_and_settings(helpers, tmp_path):
    library = helpers.write_library(tmp_path / "library", 1, corrupt=True)
    good, bad = layout.groups_from_folder(library)
    options = GroupOptions(Settings(order=4, inputs=("median", "zero")))
    out = tmp_path / "out"
    out.mkdir()
    entry = run_group(GroupJob(good, options, str(out)))
    assert entry["status"] == "ok" and read_entry(out, good.name) == entry
    assert set(entry["mean_rotation_rmse_deg"]["reconstruction"]) == {"median", "zero"}
    failed = run_group(GroupJob(bad, options, str(out)))
    assert failed["status"] == "failed" and "walk_performer2.bvh" in failed["error"]
    assert not (out / bad.name).exists()
    hashes = {path: "0" * 64 for path in good.files}
    assert group_key(hashes, options) != group_key(hashes, GroupOptions(Settings(order=5, inputs=("median", "zero"))))
    assert group_key(hashes, options) != group_key({**hashes, good.files[0]: "1" * 64}, options)
    assert group_key(hashes, options) != group_key(hashes, GroupOptions(options.settings, skip_frames=1))
