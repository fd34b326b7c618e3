"""scripts/motion_lds_batch.py end to end: a real bpy process per run, real files in and out.

The script runs as its own process (``python scripts/motion_lds_batch.py`` with this
venv's bpy module). With BLENDER_USER_RESOURCES pointing at the test profile it finds
the installed extension; with an empty profile it loads the checkout.
"""

import csv
import importlib.util
import io
import json
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import bpy

from tests.blender.batch_process import RECORD, SCRIPT, run_batch

REPO_ROOT = Path(__file__).resolve().parents[2]
SCHEMA = json.loads((REPO_ROOT / "docs" / "report.schema.json").read_text())
INPUTS = ("median", "average", "pose_distance", "sine")
SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def samples(core, tmp_path_factory):
    folder = tmp_path_factory.mktemp("samples")
    return [Path(p) for p in core.synthetic.write_sample_group(folder, actions=("walk",), n_performers=3,
                                                                n_frames=(60, 80), seed=5)]


@pytest.fixture(scope="module")
def batch_run(extension, samples, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch") / "results"
    completed = run_batch(["--bvh", *samples, "--out", out, "--sheet", "--every", "20"], extension.profile)
    assert completed.returncode == 0, completed.stderr
    return out, completed


def test_every_output_is_written(batch_run):
    out, completed = batch_run
    outputs = ["report.json", "report.csv", "rmse.svg", "inputs.svg", "result.blend", "sheet.png"]
    assert sorted(p.name for p in out.iterdir()) == sorted([*outputs, ".motion_lds-owned.json"])
    record = json.loads((out / ".motion_lds-owned.json").read_text())
    assert record["program"] == "motion_lds" and sorted(record["files"]) == sorted(outputs)
    assert "installed extension bl_ext.user_default.motion_lds" in completed.stdout
    for kind in INPUTS:
        assert f"walk_performer1: {kind}" in completed.stdout  # a progress line per clip and input
    assert completed.stdout.rstrip().splitlines()[-1].startswith("done in")


def test_report_validates_and_agrees_with_the_core(batch_run, samples, core, action_io, empty_scene):
    out, _ = batch_run
    report = json.loads((out / "report.json").read_text())
    jsonschema.validate(report, SCHEMA)
    assert report["blender"] == bpy.app.version_string
    assert report["group"]["clips"] == [p.stem for p in samples]
    # the same files through Blender's importer in this process, then the core directly
    motions = []
    for path in samples:
        assert bpy.ops.import_anim.bvh(filepath=str(path), update_scene_fps=True) == {'FINISHED'}
        obj = bpy.context.view_layer.objects.active
        obj.name = path.stem
        motions.append(action_io.read_motion(obj, name=path.stem))
    expected = core.experiment.run(motions, inputs=INPUTS)
    assert report["group"]["medoid"] == expected.medoid
    for clip in report["clips"]:
        assert clip["frames"] == expected.get(clip["name"], "median").reconstruction.n_frames
        for kind in INPUTS:
            item = expected.get(clip["name"], kind)
            entry = clip["inputs"][kind]
            assert entry["rotation_rmse_deg"] == pytest.approx(item.rotation_rmse_deg, rel=1e-6)
            np.testing.assert_allclose(entry["per_frame_rotation_rmse_deg"], item.per_frame_rotation_rmse_deg,
                                       rtol=1e-6, atol=1e-9)
            assert entry["geodesic_rmse_deg"] == pytest.approx(item.geodesic_rmse_deg, rel=1e-6)
            np.testing.assert_allclose(entry["per_frame_geodesic_rmse_deg"], item.per_frame_geodesic_rmse_deg,
                                       rtol=1e-6, atol=1e-9)
            assert entry["order"] == item.order and entry["stable"] == item.stable
    rows = (out / "report.csv").read_text().splitlines()
    assert rows[0].startswith("clip,evaluation,input,") and len(rows) == 1 + len(samples) * len(INPUTS)


def test_figures_are_svg_with_one_curve_per_clip_and_input(batch_run, samples):
    out, _ = batch_run
    rmse = ElementTree.parse(out / "rmse.svg").getroot()
    curves = rmse.findall(f".//{SVG}polyline")
    assert len(curves) == len(samples) * len(INPUTS)
    assert sorted({c.get("data-series") for c in curves}) == sorted(INPUTS)
    texts = " ".join(t.text or "" for t in rmse.iter(f"{SVG}text"))
    assert "rotation RMSE [deg]" in texts and "frame" in texts
    inputs = ElementTree.parse(out / "inputs.svg").getroot()
    panels = inputs.findall(f".//{SVG}g[@class='panel']")
    assert len(panels) == len(samples) * len(INPUTS)
    median_panel = next(p for p in panels if p.get("data-title").endswith(": median"))
    series = {c.get("data-series") for c in median_panel.iter(f"{SVG}polyline")}
    assert series == {f"{joint} {axis}" for joint in ("root", "left shoulder", "left elbow", "left hip", "left knee")
                      for axis in "xyz"}


def test_sheet_is_a_picture_of_the_poses(batch_run, empty_scene):
    out, _ = batch_run
    image = bpy.data.images.load(str(out / "sheet.png"))
    width, height = image.size
    pixels = np.empty(width * height * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    rgb = pixels.reshape(height, width, 4)[..., :3]
    cell_width, cell_height = 160, 240  # adapters.sheet's default cell; one label column on the left
    columns = len(range(1, 81, 20))  # poses every 20 frames over the longest clip (at most 80 frames)
    assert width in {(n + 1) * cell_width for n in range(columns - 1, columns + 1)}
    assert cell_height * (1 + len(INPUTS)) <= height < cell_height * (2 + len(INPUTS))
    assert rgb.std() > 0.05  # not blank
    bpy.data.images.remove(image)


def test_checkout_is_used_when_no_extension_is_installed(samples, tmp_path):
    out = tmp_path / "out"
    completed = run_batch(["--bvh", *samples[:2], "--out", out, "--inputs", "pose_distance", "--quiet",
                           "--blocks", "none"], tmp_path / "empty-profile")
    assert completed.returncode == 0, completed.stderr
    assert "installed extension" not in completed.stdout
    assert completed.stdout.strip().splitlines()[-1].startswith("mean")  # --quiet: only the table
    assert json.loads((out / "report.json").read_text())["settings"]["blocks"] == "none"


def test_generation_is_reported_beside_the_baselines(extension, samples, tmp_path):
    out = tmp_path / "generation"
    completed = run_batch(["--bvh", *samples, "--out", out, "--inputs", "average,sine", "--order", "2",
                           "--evaluate", "reconstruction,generation", "--warm-frames", "8", "--model", "group"],
                          extension.profile)
    assert completed.returncode == 0, completed.stderr
    assert "generation (held-out performer)" in completed.stdout and "reconstruction (in-sample)" in completed.stdout
    report = json.loads((out / "report.json").read_text())
    jsonschema.validate(report, SCHEMA)
    assert report["evaluations"] == {"reconstruction": {"in_sample": True}, "generation": {"in_sample": False}}
    for clip in report["clips"]:
        assert set(clip["generation_baselines"]) == {"mean_pose", "warped_median", "warped_average"}
        for kind in ("average", "sine"):
            generated = clip["inputs"][kind]["generation"]
            assert generated["warm_frames"] == 8 and clip["name"] not in generated["trained_on"]
            assert len(generated["per_frame_rotation_rmse_deg"]) == clip["frames"]
    summary = report["summary"]["generation"]
    assert set(summary["baselines_mean_rotation_rmse_deg"]) == {"mean_pose", "warped_median", "warped_average"}
    rows = (out / "report.csv").read_text().splitlines()
    assert sum(",generation,baseline:" in row for row in rows) == 3 * len(samples)
    panels = ElementTree.parse(out / "rmse.svg").getroot().findall(f".//{SVG}g[@class='panel']")
    assert sum(p.get("data-title").endswith("(generation, held-out)") for p in panels) == len(samples)


def test_compare_preset_puts_both_presets_in_one_report(extension, samples, tmp_path):
    out = tmp_path / "compare"
    completed = run_batch(["--bvh", *samples, "--out", out, "--inputs", "median,pose_distance", "--order", "2",
                           "--normalize", "max", "--compare-preset", "paper"], extension.profile)
    assert completed.returncode == 0, completed.stderr
    assert sorted(p.name for p in out.iterdir() if p.name != RECORD) == sorted(
        ["report.json", "report.csv", "rmse.svg", "inputs.svg", "presets.svg", "result.blend"])
    report = json.loads((out / "report.json").read_text())
    jsonschema.validate(report, SCHEMA)
    default, paper = report["presets"]["default"], report["presets"]["paper"]
    assert (default["primary"], paper["primary"]) == (True, False) and default["settings"] == report["settings"]
    assert (default["settings"]["normalize"], default["settings"]["order"]) == ("max", 2)  # the user's flags
    assert {key: paper["settings"][key] for key in ("normalize", "order", "max_order", "feedthrough", "unwrap")} == {
        "normalize": "none", "order": "hankel", "max_order": 10, "feedthrough": False, "unwrap": False}
    for shared in ("inputs", "blocks", "evaluate", "band", "horizon"):
        assert paper["settings"][shared] == report["settings"][shared]
    for section in (default, paper):
        part = section["evaluations"]["reconstruction"]
        assert part["in_sample"] is True and list(section["evaluations"]) == ["reconstruction"]
        assert [clip["name"] for clip in part["clips"]] == [p.stem for p in samples]
        for clip, top in zip(part["clips"], report["clips"]):
            assert all(len(scores["per_frame_rotation_rmse_deg"]) == top["frames"]
                       for scores in clip["inputs"].values())
    for clip, top in zip(default["evaluations"]["reconstruction"]["clips"], report["clips"]):
        for kind, scores in clip["inputs"].items():
            assert scores["rotation_rmse_deg"] == top["inputs"][kind]["rotation_rmse_deg"]
    rows = list(csv.DictReader(io.StringIO((out / "report.csv").read_text())))
    assert [(r["preset"], r["clip"], r["input"]) for r in rows] == [
        (name, p.stem, kind) for name in ("default", "paper") for p in samples for kind in ("median", "pose_distance")]
    paper_rows = {(r["clip"], r["input"]): float(r["rotation_rmse_deg"]) for r in rows if r["preset"] == "paper"}
    for clip in paper["evaluations"]["reconstruction"]["clips"]:
        for kind, scores in clip["inputs"].items():
            assert paper_rows[(clip["name"], kind)] == pytest.approx(scores["rotation_rmse_deg"], abs=1e-6)
    panels = ElementTree.parse(out / "presets.svg").getroot().findall(f".//{SVG}g[@class='panel']")
    assert [p.get("data-title") for p in panels] == [
        f"{path.stem}: {name}, reconstruction (in-sample)" for path in samples for name in ("default", "paper")]
    assert "mean rotation RMSE [deg] per preset" in completed.stdout
    table = completed.stdout.split("per preset\n", 1)[1].splitlines()
    assert [line.split()[0] for line in table[1:3]] == ["default", "paper"]


def test_batch_offers_every_core_preset(core):
    spec = importlib.util.spec_from_file_location("motion_lds_batch_script", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)  # defines only: main() runs under __main__
    assert script.PRESET_NAMES == tuple(core.experiment.PRESETS)
    assert script.OPTIONS.PRESETS == core.experiment.PRESETS


def test_compare_preset_must_differ_from_the_preset(extension, samples, tmp_path):
    completed = run_batch(["--bvh", *samples, "--out", tmp_path / "out", "--preset", "paper",
                           "--compare-preset", "paper"], extension.profile)
    assert completed.returncode == 2 and "--compare-preset paper is the --preset already" in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


@pytest.mark.parametrize("arguments, words", [
    (["--evaluate", "forecast"], "--evaluate must be a comma-separated list of reconstruction, generation (or both), "
                                 "not 'forecast'"),
    (["--evaluate", "generation", "--warm-frames", "0"], "--warm-frames must be an integer from 1 to 1000, not '0'"),
    (["--evaluate", "generation", "--warm-frames", "500"], "warm frames (500) must be fewer"),
])
def test_bad_generation_options_exit_2_with_one_line(extension, samples, tmp_path, arguments, words):
    completed = run_batch(["--bvh", *samples, "--out", tmp_path / "out", "--inputs", "sine", "--order", "2",
                           *arguments], extension.profile)
    assert completed.returncode == 2 and words in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_research_performer_offset_runs_from_the_command_line(extension, samples, tmp_path):
    out = tmp_path / "out"
    completed = run_batch(["--bvh", *samples, "--out", out, "--inputs", "sine", "--order", "2", "--quiet",
                           "--evaluate", "generation", "--performer-offset", "warm_channel"], extension.profile)
    assert completed.returncode == 0, completed.stderr
    report = json.loads((out / "report.json").read_text())
    jsonschema.validate(report, SCHEMA)
    assert report["settings"]["performer_offset"] == "warm_channel"


def test_generation_needs_three_clips(extension, samples, tmp_path):
    completed = run_batch(["--bvh", *samples[:2], "--out", tmp_path / "out", "--inputs", "sine",
                           "--evaluate", "generation"], extension.profile)
    assert completed.returncode == 2 and "needs at least 3" in completed.stderr


def _bvh_variants(good: Path, folder: Path):
    text = good.read_text()
    header, motion = text.split("MOTION\n")
    lines = motion.splitlines()
    frames = len(lines) - 2
    variants = {
        "missing.bvh": None,
        "empty.bvh": "",
        "binary.bvh": b"\x00\x01\x02BVH\xff\xfe" * 20,
        "truncated.bvh": header + "MOTION\n" + "\n".join(lines[:2 + frames // 2]) + "\n",
        "count.bvh": header + "MOTION\n" + f"Frames: {frames + 3}\n" + "\n".join(lines[1:]) + "\n",
        "nan.bvh": header + "MOTION\n" + "\n".join(lines[:4] + [lines[4].replace(lines[4].split()[5], "nan", 1)]
                                                  + lines[5:]) + "\n",
    }
    paths = {}
    for name, content in variants.items():
        path = folder / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is not None:
            path.write_text(content)
        paths[name] = path
    return paths


@pytest.mark.parametrize("case, expected", [
    ("missing.bvh", "no such file"),
    ("empty.bvh", "empty"),
    ("binary.bvh", "binary"),
    ("truncated.bvh", "frame"),
    ("count.bvh", "frame"),
    ("nan.bvh", "nan"),
])
def test_bad_files_exit_2_with_one_line_and_leave_the_folder_alone(case, expected, samples, extension, tmp_path):
    bad = _bvh_variants(samples[0], tmp_path)[case]
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("the user's file")
    completed = run_batch(["--bvh", samples[1], bad, "--out", out], extension.profile)
    assert completed.returncode == 2
    message = completed.stderr.strip()
    assert len(message.splitlines()) == 1 and "Traceback" not in message, message
    assert case in message and expected in message.lower(), message
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert not list(tmp_path.glob(".motion_lds-*"))  # no staging folder left behind


def test_too_short_clip_and_mixed_skeletons_exit_2(samples, extension, tmp_path, core):
    short = tmp_path / "short.bvh"
    motion = core.bvh.read_bvh(samples[0])
    core.bvh.write_bvh(motion.with_values(motion.values[:3]), short)
    completed = run_batch(["--bvh", samples[1], short, "--out", tmp_path / "a"], extension.profile)
    assert completed.returncode == 2 and "at least" in completed.stderr and "frames" in completed.stderr
    other = tmp_path / "other.bvh"
    other.write_text(samples[0].read_text().replace("lForeArm", "lElbow"))
    completed = run_batch(["--bvh", samples[1], other, "--out", tmp_path / "b"], extension.profile)
    assert completed.returncode == 2 and "other.bvh" in completed.stderr and "skeleton" in completed.stderr
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_unwritable_output_and_bad_arguments_exit_2(samples, extension, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for out in (blocker, blocker / "sub"):
        completed = run_batch(["--bvh", *samples[:2], "--out", out], extension.profile)
        assert completed.returncode == 2 and "a-file" in completed.stderr, completed.stderr
    taken = tmp_path / "taken"
    (taken / "report.json").mkdir(parents=True)  # an output name already used by a folder
    completed = run_batch(["--bvh", *samples[:2], "--out", taken, "--inputs", "pose_distance"], extension.profile)
    assert completed.returncode == 2, completed.stderr
    assert f"'{taken / 'report.json'}' exists and is a folder Motion LDS did not write" in completed.stderr
    assert ".motion_lds-" not in completed.stderr, completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1
    assert (taken / "report.json").is_dir() and sorted(p.name for p in taken.iterdir()) == ["report.json"]
    completed = run_batch(["--bvh", *samples[:2], "--out", tmp_path / "c", "--inputs", "median,bogus"],
                          extension.profile)
    assert completed.returncode == 2 and "bogus" in completed.stderr
    completed = run_batch(["--bvh", *samples[:2], "--out", tmp_path / "d", "--representation", "quaternion"],
                          extension.profile)
    assert completed.returncode == 2 and "quaternion" in completed.stderr and len(completed.stderr.splitlines()) == 1
    completed = run_batch(["--bvh", *samples[:2], "--out", tmp_path / "e", "--alignment", "sideways"],
                          extension.profile)
    assert completed.returncode == 2 and "sideways" in completed.stderr and len(completed.stderr.splitlines()) == 1
    completed = run_batch(["--help"], extension.profile)
    assert completed.returncode == 0 and "--exclude-root" in completed.stdout and "--representation" in completed.stdout


def test_rotation_vector_representation_reaches_the_report(samples, extension, tmp_path):
    out = tmp_path / "rv"
    completed = run_batch(["--bvh", *samples[:2], "--out", out, "--inputs", "median,pose_distance",
                           "--representation", "rotation_vector", "--prior", "median", "--scaling", "block",
                           "--performer-offset", "none", "--alignment", "centred"], extension.profile)
    assert completed.returncode == 0, completed.stderr
    report = json.loads((out / "report.json").read_text())
    jsonschema.validate(report, SCHEMA)
    assert report["settings"]["representation"] == "rotation_vector"
    assert (report["settings"]["prior"], report["settings"]["scaling"]) == ("median", "block")
    assert (report["settings"]["performer_offset"], report["settings"]["alignment"]) == ("none", "centred")
    median = report["clips"][0]["inputs"]["median"]
    assert median["geodesic_rmse_deg"] >= 0
    assert len(median["per_frame_geodesic_rmse_deg"]) == report["clips"][0]["frames"]
    header = (out / "report.csv").read_text().splitlines()[0].split(",")
    assert header[header.index("rotation_rmse_deg") + 1] == "geodesic_rmse_deg"


def _acclaim_test_data():
    """The ASF text and AMC generator of test_import_acclaim.py (a 7-bone skeleton)."""
    spec = importlib.util.spec_from_file_location("acclaim_test_data", Path(__file__).with_name(
        "test_import_acclaim.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ASF, module.amc_text


def test_acclaim_group_with_one_skeleton_per_performer(extension, tmp_path):
    asf, amc_text = _acclaim_test_data()
    for performer in ("ann", "bob"):
        (tmp_path / f"{performer}.asf").write_text(asf)
    motions = {"ann_reach_1": 1, "ann_reach_2": 2, "bob_reach_1": 3}
    for name, seed in motions.items():
        (tmp_path / f"{name}.amc").write_text(amc_text(60, seed))
    out = tmp_path / "out"
    completed = run_batch(["--asf", tmp_path / "ann.asf", tmp_path / "bob.asf",
                           "--amc", *(tmp_path / f"{name}.amc" for name in motions),
                           "--inputs", "median,pose_distance", "--blocks", "none", "--out", out], extension.profile)
    assert completed.returncode == 0, completed.stderr
    report = json.loads((out / "report.json").read_text())
    jsonschema.validate(report, SCHEMA)
    assert report["group"]["clips"] == list(motions)
    assert [clip["frames"] for clip in report["clips"]] == [60, 60, 60]
    (tmp_path / "cat_reach_1.amc").write_text(amc_text(60, 4))
    completed = run_batch(["--asf", tmp_path / "ann.asf", tmp_path / "bob.asf", "--amc",
                           tmp_path / "ann_reach_1.amc", tmp_path / "cat_reach_1.amc", "--out", tmp_path / "x"],
                          extension.profile)
    assert completed.returncode == 2 and "cat_reach_1.amc" in completed.stderr and "prefix" in completed.stderr


def test_clips_at_different_frame_rates_exit_2(samples, extension, tmp_path):
    text = samples[0].read_text()
    frame_time = next(line for line in text.splitlines() if line.startswith("Frame Time:"))
    faster = tmp_path / "faster.bvh"
    faster.write_text(text.replace(frame_time, "Frame Time: 0.008333"))
    completed = run_batch(["--bvh", samples[1], faster, "--out", tmp_path / "out"], extension.profile)
    assert completed.returncode == 2 and "faster.bvh" in completed.stderr and "fps" in completed.stderr
    assert not (tmp_path / "out").exists()


def test_band_horizon_and_frame_range_reach_the_core(samples, extension, tmp_path):
    out = tmp_path / "out"
    completed = run_batch(["--bvh", *samples[:2], "--out", out, "--inputs", "median,pose_distance", "--quiet",
                           "--band", "3", "--horizon", "2", "--frame-range", "5", "54", "--sheet", "--every", "10"],
                          extension.profile)
    assert completed.returncode == 0, completed.stderr
    report = json.loads((out / "report.json").read_text())
    jsonschema.validate(report, SCHEMA)
    assert (report["settings"]["band"], report["settings"]["horizon"]) == (3, 2)
    assert [clip["frames"] for clip in report["clips"]] == [50, 50]
    assert all(len(entry["per_frame_rotation_rmse_deg"]) == 50 for clip in report["clips"]
               for entry in clip["inputs"].values())
    # the sheet shows the frames the results cover (5 columns of 5..54 every 10), not the whole clips
    whole = tmp_path / "whole"
    completed = run_batch(["--bvh", *samples[:2], "--out", whole, "--inputs", "sine", "--quiet", "--sheet",
                           "--every", "10"], extension.profile)
    assert completed.returncode == 0, completed.stderr
    ranged_width, whole_width = (bpy.data.images.load(str(folder / "sheet.png")).size[0] for folder in (out, whole))
    assert ranged_width < whole_width
    completed = run_batch(["--bvh", samples[0], "--out", tmp_path / "x", "--inputs", "sine",
                           "--frame-range", "5", "5000"], extension.profile)
    assert completed.returncode == 2 and "frame range 5..5000 is not within" in completed.stderr, completed.stderr
    assert samples[0].stem in completed.stderr.strip().splitlines()[-1]
