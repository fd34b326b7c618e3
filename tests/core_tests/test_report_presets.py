"""One report and one figure holding a group run with two presets (the paper's protocol beside the defaults)."""

import csv
import io
import json
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from core import experiment, figures, report, synthetic

SVG = "{http://www.w3.org/2000/svg}"
KINDS = ("median", "pose_distance", "sine")
SHARED = dict(inputs=KINDS, blocks="auto", evaluate=("reconstruction",))  # blocks: short clips


@pytest.fixture(scope="module")
def group():
    return synthetic.make_group("push", 2, n_frames=(90, 100), seed=4)


@pytest.fixture(scope="module")
def runs(group):
    """{preset: ExperimentResult} of the same group, default first (a fixed order: validating one is slow)."""
    return {"default": experiment.run_settings(group, experiment.preset_settings("default", **SHARED, order=2)),
            "paper": experiment.run_settings(group, experiment.preset_settings("paper", **SHARED))}


@pytest.fixture(scope="module")
def document(runs, group):
    return report.build_report(runs["default"], group, blender="none", preset="default",
                               compared={"paper": runs["paper"]})


def test_presets_section_holds_both_runs_with_their_settings(document, runs):
    assert list(document["presets"]) == ["default", "paper"]
    assert [section["primary"] for section in document["presets"].values()] == [True, False]
    assert document["presets"]["paper"]["settings"] == experiment.preset_settings("paper", **SHARED).as_dict()
    assert document["presets"]["default"]["settings"] == document["settings"] == runs["default"].settings.as_dict()
    paper = document["presets"]["paper"]["settings"]
    assert (paper["feedthrough"], paper["order"], paper["max_order"], paper["unwrap"]) == (False, "hankel", 10, False)
    for name, section in document["presets"].items():
        assert section["medoid"] == runs[name].medoid
        assert list(section["evaluations"]) == ["reconstruction"]
        part = section["evaluations"]["reconstruction"]
        assert part["in_sample"] is True
        means = runs[name].mean_rotation_rmse("reconstruction")
        assert part["mean_rotation_rmse_deg"] == means
        assert part["best_input"] == min(means, key=means.get)


def test_presets_section_carries_every_clip_and_input(document, runs, group):
    for name, section in document["presets"].items():
        clips = section["evaluations"]["reconstruction"]["clips"]
        assert [clip["name"] for clip in clips] == [motion.name for motion in group]
        for clip, motion in zip(clips, group):
            assert clip["frames"] == motion.n_frames and list(clip["inputs"]) == list(KINDS)
            for kind, scores in clip["inputs"].items():
                item = runs[name].get(motion.name, kind)
                assert scores["rotation_rmse_deg"] == item.rotation_rmse_deg
                assert scores["per_frame_rotation_rmse_deg"] == item.per_frame_rotation_rmse_deg.tolist()
                assert scores["geodesic_rmse_deg"] == item.geodesic_rmse_deg
                assert scores["block_orders"] == item.block_orders and "generation" not in scores
    block_orders = {name: {n for clip in section["evaluations"]["reconstruction"]["clips"]
                           for scores in clip["inputs"].values() for n in scores["block_orders"].values()}
                    for name, section in document["presets"].items()}
    assert block_orders["default"] == {2} and block_orders["paper"] <= set(range(1, 11))  # hankel rule, 1..10
    assert json.loads(report.report_json(document)) == document


def test_generation_sections_are_held_out():
    third = synthetic.make_group("push", 3, n_frames=(90, 100), seed=4)
    settings = dict(SHARED, inputs=("sine",), evaluate=("reconstruction", "generation"), warm_frames=8)
    runs = {name: experiment.run_settings(third, experiment.preset_settings(name, **settings, order=2))
            for name in ("paper", "default")}
    document = report.build_report(runs["paper"], third, blender="none", preset="paper",
                                   compared={"default": runs["default"]})
    part = document["presets"]["default"]["evaluations"]["generation"]
    assert part["in_sample"] is False and document["presets"]["paper"]["primary"] is True
    scores = part["clips"][0]["inputs"]["sine"]
    assert scores["warm_frames"] == 8 and third[0].name not in scores["trained_on"]
    assert scores["rotation_rmse_deg"] == runs["default"].get(third[0].name, "sine", "generation").rotation_rmse_deg
    rows = list(csv.DictReader(io.StringIO(report.report_csv(document))))
    compared_rows = [(r["clip"], r["evaluation"]) for r in rows if r["preset"] == "default"]
    assert compared_rows == [(clip.name, evaluation) for clip in third
                             for evaluation in ("reconstruction", "generation")]
    assert sum(r["input"].startswith("baseline:") and r["preset"] == "paper" for r in rows) == 3 * len(third)
    titles = [p.get("data-title") for p in
              ElementTree.fromstring(figures.presets_figure(runs)).findall(f"{SVG}g[@class='panel']")]
    evaluations = ("reconstruction (in-sample)", "generation (held-out)")
    assert titles == [f"{clip.name}: {name}, {label}" for label in evaluations
                      for clip in third for name in ("paper", "default")]


def test_csv_marks_each_row_with_its_preset(document, runs):
    rows = list(csv.DictReader(io.StringIO(report.report_csv(document))))
    assert list(rows[0]) == list(report.CSV_COLUMNS) and report.CSV_COLUMNS[-1] == "preset"
    expected = [(clip, "reconstruction", kind, name) for name in runs for clip in runs[name].clips for kind in KINDS]
    assert [(r["clip"], r["evaluation"], r["input"], r["preset"]) for r in rows] == expected
    for row in rows:
        item = runs[row["preset"]].get(row["clip"], row["input"])
        assert float(row["rotation_rmse_deg"]) == pytest.approx(item.rotation_rmse_deg, abs=1e-6)
        assert int(row["order"]) == item.order
    assert {r["fps"] for r in rows} == {str(float(runs["default"].get(rows[0]["clip"], "sine").reconstruction.fps))}


def test_without_compared_presets_the_report_is_unchanged(runs, group):
    plain = report.build_report(runs["default"], group, blender="none")
    assert "presets" not in plain
    assert {row["preset"] for row in csv.DictReader(io.StringIO(report.report_csv(plain)))} == {""}
    with pytest.raises(ValueError, match="no presets were compared"):
        report.presets_table(plain)


def test_compared_presets_need_a_distinct_primary_name(runs, group):
    with pytest.raises(ValueError, match="name the preset of the primary run"):
        report.build_report(runs["default"], group, blender="none", compared={"paper": runs["paper"]})
    with pytest.raises(ValueError, match="'paper' is both the primary run and a compared one"):
        report.build_report(runs["paper"], group, blender="none", preset="paper", compared={"paper": runs["paper"]})


def test_presets_table_has_a_row_per_preset_and_marks_the_lowest(document, runs):
    lines = report.presets_table(document).splitlines()
    assert lines[0] == "reconstruction (in-sample): mean rotation RMSE [deg] per preset"
    assert lines[1].split() == ["preset", *KINDS]
    for line, name in zip(lines[2:4], runs):
        cells = line.split()
        assert cells[0] == name
        means = runs[name].mean_rotation_rmse()
        values = [float(cell.rstrip("*").rstrip("°")) for cell in cells[1:]]
        np.testing.assert_allclose(values, [means[k] for k in KINDS], atol=5e-4)
        assert [cell.endswith("*") for cell in cells[1:]] == [k == min(means, key=means.get) for k in KINDS]


def test_presets_figure_puts_the_presets_side_by_side(runs):
    root = ElementTree.fromstring(figures.presets_figure(runs))
    panels = root.findall(f"{SVG}g[@class='panel']")
    clips = runs["default"].clips
    assert [p.get("data-title") for p in panels] == [
        f"{clip}: {name}, reconstruction (in-sample)" for clip in clips for name in runs]
    assert root.get("width") == str(2 * figures.PANEL_WIDTH)  # one column per preset
    for panel, (clip, name) in zip(panels, [(c, n) for c in clips for n in runs]):
        curves = panel.findall(f"{SVG}polyline")
        assert [c.get("data-series") for c in curves] == list(KINDS)
        for curve, kind in zip(curves, KINDS):
            assert len(curve.get("points").split()) == runs[name].get(clip, kind).reconstruction.n_frames
        legends = [t.text for t in panel.iter(f"{SVG}text")]
        for kind in KINDS:
            assert f"{kind} ({runs[name].get(clip, kind).rotation_rmse_deg:.2f}°)" in legends


def test_presets_figure_refuses_runs_that_do_not_match(runs, group):
    other = experiment.run_settings(group, experiment.preset_settings("paper", **dict(SHARED, inputs=("sine",))))
    with pytest.raises(ValueError, match="preset 'paper' ran other clips, inputs or evaluations than 'default'"):
        figures.presets_figure({"default": runs["default"], "paper": other})
    with pytest.raises(ValueError, match="no preset results"):
        figures.presets_figure({})


def test_long_panel_titles_shrink_to_fit_their_panel():
    series = (figures.Series("s", np.arange(3.0), np.ones(3)),)
    short, long = "walk: paper", "HDM_bd_jogLeftCircle4StepsRstart_001_120: default, reconstruction (in-sample)"
    root = ElementTree.fromstring(figures.render_svg([figures.Panel(short, series), figures.Panel(long, series)]))
    sizes = {t.text: float(t.get("font-size")) for t in root.iter(f"{SVG}text") if t.get("font-weight") == "bold"}
    assert sizes[short] == 14.0 and sizes[long] < 14.0
    assert sizes[long] * 0.62 * len(long) <= figures.PANEL_WIDTH - 12 + 1e-9
