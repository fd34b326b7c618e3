"""scripts/motion_lds_library.py end to end on real Dask: index, reports, exit codes, resuming, a scheduler."""

import json
import shutil
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

GOOD = ("lift_2", "lift_5", "push_1", "push_4", "walk_0", "walk_3")


def test_the_index_lists_every_group_and_the_corrupt_one_failed(first_run, helpers):
    out, completed = first_run
    assert completed.returncode == 3, completed.stderr
    document = helpers.read_index(out)
    groups = helpers.by_name(document)
    assert sorted(groups) == [*GOOD, "zz_corrupt"]
    assert document["complete"] and document["remaining"] == []
    assert document["totals"] == {"ok": 6, "failed": 1, "skipped": 0}
    bad = groups["zz_corrupt"]
    assert bad["status"] == "failed" and "walk_performer2.bvh" in bad["error"] and "\n" not in bad["error"]
    assert not (out / "zz_corrupt").exists()
    assert "zz_corrupt" in completed.stderr and "walk_performer2.bvh" in completed.stderr
    for name in GOOD:
        entry = groups[name]
        assert entry["status"] == "ok" and entry["error"] is None and entry["clips"] == 3
        figures = entry["mean_rotation_rmse_deg"]["reconstruction"]
        assert set(figures) == {"median", "average", "pose_distance", "sine"}
        report = helpers.assert_group_complete(out / name)
        assert entry["frames"] == sum(clip["frames"] for clip in report["clips"])
        for kind, value in figures.items():
            means = [clip["inputs"][kind]["rotation_rmse_deg"] for clip in report["clips"]]
            assert value == pytest.approx(sum(means) / len(means))
    helpers.assert_no_leftovers(out)


def test_csv_and_svg_hold_the_same_figures(first_run, helpers):
    out, _ = first_run
    groups = helpers.by_name(helpers.read_index(out))
    lines = (out / "library.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:6] == ["name", "status", "clips", "frames", "seconds", "error"]
    rows = {line.split(",")[0]: dict(zip(header, line.split(","))) for line in lines[1:] if ".bvh" not in line}
    for name in GOOD:
        assert float(rows[name]["rmse_deg.reconstruction.sine"]) == pytest.approx(
            groups[name]["mean_rotation_rmse_deg"]["reconstruction"]["sine"], abs=1e-6)
    svg = ElementTree.parse(out / "library.svg").getroot()
    rows_svg = {g.get("data-group"): g for g in svg.iter("{http://www.w3.org/2000/svg}g")}
    assert sorted(rows_svg) == sorted(groups)
    assert rows_svg["zz_corrupt"].get("data-status") == "failed"
    cells = rows_svg["walk_0"].findall("{http://www.w3.org/2000/svg}rect")
    assert {cell.get("data-input") for cell in cells} == {"median", "average", "pose_distance", "sine"}
    median = next(cell for cell in cells if cell.get("data-input") == "median")
    assert float(median.get("data-rmse-deg")) == pytest.approx(
        groups["walk_0"]["mean_rotation_rmse_deg"]["reconstruction"]["median"], rel=1e-5)


def test_a_second_run_skips_everything_and_a_changed_file_recomputes_one_group(first_run, helpers, tmp_path):
    out, _ = first_run
    resumed = tmp_path / "out"
    shutil.copytree(out, resumed)
    before = {name: (resumed / name / "report.json").stat().st_mtime_ns for name in GOOD}
    clip_file = json.loads((resumed / "walk_0" / "report.json").read_text())["clips"][0]["file"]
    library_root = Path(clip_file).parents[1]
    completed = helpers.run_cli([library_root, "--out", resumed, "--workers", 2, *helpers.FAST])
    assert completed.returncode == 3, completed.stderr
    assert "0 computed, 6 skipped" in completed.stdout and "(0 tasks run)" in completed.stdout
    document = helpers.read_index(resumed)
    assert document["totals"] == {"ok": 0, "failed": 1, "skipped": 6}
    first = helpers.by_name(helpers.read_index(out))
    for name, entry in helpers.by_name(document).items():
        if name in GOOD:  # a skipped group keeps its earlier figures
            assert entry["mean_rotation_rmse_deg"] == first[name]["mean_rotation_rmse_deg"]
            assert (resumed / name / "report.json").stat().st_mtime_ns == before[name]
    changed = tmp_path / "library"  # a copy elsewhere: keys hold file names and bytes, not folders
    shutil.copytree(library_root, changed)
    clip = changed / "push_1" / "push_performer1.bvh"
    clip.write_text(clip.read_text() + "\n")
    completed = helpers.run_cli([changed, "--out", resumed, "--workers", 2, *helpers.FAST])
    assert completed.returncode == 3, completed.stderr
    assert "1 computed, 5 skipped" in completed.stdout and "(1 tasks run)" in completed.stdout
    for name in GOOD:
        changed_group = name == "push_1"
        assert ((resumed / name / "report.json").stat().st_mtime_ns != before[name]) == changed_group
    completed = helpers.run_cli([changed, "--out", resumed, "--workers", 2, "--order", "3"])
    assert "6 computed, 0 skipped" in completed.stdout, completed.stderr  # another setting: everything again


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _start(arguments, environment):
    return subprocess.Popen([sys.executable, "-m", "dask", *arguments], env=environment,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_an_existing_scheduler_and_worker_give_the_same_index(first_run, library, helpers, tmp_path,
                                                              environment_with_checkout):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    processes = [_start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                        environment_with_checkout)]
    try:
        time.sleep(1.0)
        processes.append(_start(["worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
                                environment_with_checkout))
        out = tmp_path / "out"
        completed = helpers.run_cli([library, "--out", out, "--scheduler", address, *helpers.FAST])
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in reversed(processes):
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
    assert completed.returncode == 3, completed.stderr
    embedded, external = helpers.by_name(helpers.read_index(first_run[0])), helpers.by_name(helpers.read_index(out))
    assert sorted(embedded) == sorted(external)
    for name, entry in embedded.items():
        other = external[name]
        for field in ("status", "clips", "frames", "error", "key"):
            assert other[field] == entry[field], (name, field)
        for evaluation, kinds in entry["mean_rotation_rmse_deg"].items():
            assert other["mean_rotation_rmse_deg"][evaluation] == pytest.approx(kinds, rel=1e-9)


def test_an_unreachable_scheduler_and_bad_arguments_exit_2_with_one_line(library, helpers, tmp_path):
    cases = [
        ([library, "--out", tmp_path / "a", "--scheduler", f"tcp://127.0.0.1:{_free_port()}"], "cannot connect"),
        ([library, "--out", tmp_path / "a", "--inputs", "median,bogus"], "bogus"),
        ([library, "--out", tmp_path / "a", "--order", "x"], "order"),
        ([library, "--out", tmp_path / "a", "--evaluate", "guess"], "guess"),
        (["--out", tmp_path / "a"], "LIBRARY"),
        ([tmp_path / "nowhere", "--out", tmp_path / "a"], "nowhere"),
        ([library, "--out", tmp_path / "a", "--workers", "0"], "--workers"),
    ]
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    cases.append(([library, "--out", blocker / "sub"], "a-file"))
    for arguments, expected in cases:
        completed = helpers.run_cli(arguments, timeout=90)
        message = completed.stderr.strip()
        assert completed.returncode == 2, (arguments, message)
        assert len(message.splitlines()) == 1 and expected in message, (arguments, message)
    completed = helpers.run_cli(["--help"])
    assert completed.returncode == 0 and "--scheduler" in completed.stdout and "--evaluate" in completed.stdout


def test_generation_figures_sit_beside_the_no_model_baselines(library, helpers, tmp_path):
    out = tmp_path / "out"
    completed = helpers.run_cli([library, "--out", out, "--workers", 2, *helpers.FAST,
                                 "--evaluate", "both", "--warm-frames", 5])
    assert completed.returncode == 3, completed.stderr
    walk = helpers.by_name(helpers.read_index(out))["walk_0"]
    assert set(walk["mean_rotation_rmse_deg"]) == {"reconstruction", "generation"}
    assert set(walk["mean_rotation_rmse_deg"]["generation"]) == {"median", "average", "pose_distance", "sine"}
    assert set(walk["generation_baselines_deg"]) == {"mean_pose", "warped_median", "warped_average"}
    report = json.loads((out / "walk_0" / "report.json").read_text())
    assert report["evaluations"] == {"reconstruction": {"in_sample": True}, "generation": {"in_sample": False}}
    header = (out / "library.csv").read_text().splitlines()[0].split(",")
    assert "rmse_deg.generation.sine" in header and "rmse_deg.generation.mean_pose [baseline]" in header
