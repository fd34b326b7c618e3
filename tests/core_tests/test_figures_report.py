"""core.figures (SVG) and core.report (report.json / report.csv) on a real experiment result."""

import csv
import io
import json
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from core import experiment, figures, report, synthetic

SVG = "{http://www.w3.org/2000/svg}"
KINDS = ("median", "pose_distance", "zero")


@pytest.fixture(scope="module")
def group():
    return synthetic.make_group("push", 2, n_frames=(60, 68), seed=2)


@pytest.fixture(scope="module")
def result(group):
    return experiment.run(group, inputs=KINDS)  # blocks: a median input of the whole body needs 125 frames


def test_nice_ticks_cover_the_range_with_round_steps():
    for low, high in [(1, 70), (0, 0.34), (-3, 2.5), (5, 5), (0, 1e-9)]:
        ticks = figures.nice_ticks(low, high)
        assert ticks[0] <= low and ticks[-1] >= high and len(ticks) >= 2
        steps = np.diff(ticks)
        np.testing.assert_allclose(steps, steps[0])
        mantissa = steps[0] / 10 ** np.floor(np.log10(steps[0]))
        assert any(np.isclose(mantissa, m) for m in (1, 2, 5, 10))
    with pytest.raises(ValueError, match="not finite"):
        figures.nice_ticks(0, np.inf)


def test_rmse_figure_has_a_panel_per_clip_and_a_curve_per_input(result):
    root = ElementTree.fromstring(figures.rmse_figure(result))
    panels = root.findall(f"{SVG}g[@class='panel']")
    assert [p.get("data-title") for p in panels] == [f"{clip} (reconstruction, in-sample)" for clip in result.clips]
    for panel, clip in zip(panels, result.clips):
        curves = panel.findall(f"{SVG}polyline")
        assert [c.get("data-series") for c in curves] == list(KINDS)
        for curve, kind in zip(curves, KINDS):
            n_points = len(curve.get("points").split())
            assert n_points == result.get(clip, kind).reconstruction.n_frames
    texts = [t.text for t in root.iter(f"{SVG}text")]
    assert "rotation RMSE [deg]" in texts and "frame" in texts


def test_curves_stay_inside_their_plot_box(result):
    root = ElementTree.fromstring(figures.rmse_figure(result))
    for panel in root.findall(f"{SVG}g[@class='panel']"):
        box = panel.find(f"{SVG}rect")
        x0, y0 = float(box.get("x")), float(box.get("y"))
        x1, y1 = x0 + float(box.get("width")), y0 + float(box.get("height"))
        for curve in panel.findall(f"{SVG}polyline"):
            points = np.array([p.split(",") for p in curve.get("points").split()], dtype=float)
            assert (points[:, 0] >= x0 - 0.1).all() and (points[:, 0] <= x1 + 0.1).all()
            assert (points[:, 1] >= y0 - 0.1).all() and (points[:, 1] <= y1 + 0.1).all()


def test_inputs_figure_plots_the_papers_joints_and_skips_zero(result):
    root = ElementTree.fromstring(figures.inputs_figure(result))
    titles = [p.get("data-title") for p in root.findall(f"{SVG}g[@class='panel']")]
    assert titles == [f"{clip}: {kind}" for clip in result.clips for kind in ("median", "pose_distance")]
    median = root.find(f"{SVG}g[@data-title='{result.clips[0]}: median']")
    assert [c.get("data-series") for c in median.findall(f"{SVG}polyline")] == [
        f"{joint} {axis}" for joint in ("root", "left shoulder", "left elbow", "left hip", "left knee")
        for axis in "xyz"]


def test_render_svg_rejects_bad_series():
    bad = figures.Panel("p", (figures.Series("s", np.arange(3.0), np.array([0.0, np.nan, 1.0])),))
    with pytest.raises(ValueError, match="series 's' of panel 'p' is not finite"):
        figures.render_svg([bad])
    with pytest.raises(ValueError, match="no panels"):
        figures.render_svg([])


def test_report_carries_the_results_and_round_trips_as_json(result, group):
    data = report.build_report(result, group, blender="none", files=[f"/data/{c.name}.bvh" for c in group])
    again = json.loads(report.report_json(data))
    assert again == data
    assert again["schema"] == 2 and again["group"] == {"clips": list(result.clips), "medoid": result.medoid}
    assert again["settings"]["inputs"] == list(KINDS)
    for clip, motion in zip(again["clips"], group):
        assert clip["name"] == motion.name and clip["frames"] == motion.n_frames and clip["fps"] == motion.fps
        assert clip["file"] == f"/data/{motion.name}.bvh"
        for kind in KINDS:
            item = result.get(motion.name, kind)
            entry = clip["inputs"][kind]
            assert entry["rotation_rmse_deg"] == item.rotation_rmse_deg
            assert entry["per_frame_rotation_rmse_deg"] == item.per_frame_rotation_rmse_deg.tolist()
            assert entry["geodesic_rmse_deg"] == item.geodesic_rmse_deg
            assert entry["per_frame_geodesic_rmse_deg"] == item.per_frame_geodesic_rmse_deg.tolist()
            assert entry["order"] == item.order and entry["block_orders"] == item.block_orders


def test_report_csv_has_one_row_per_clip_and_input(result, group):
    rows = list(csv.DictReader(io.StringIO(report.report_csv(report.build_report(result, group, blender="x")))))
    assert [(r["clip"], r["evaluation"], r["input"]) for r in rows] == [
        (c, "reconstruction", k) for c in result.clips for k in KINDS]
    first = result.get(rows[0]["clip"], rows[0]["input"])
    assert float(rows[0]["rotation_rmse_deg"]) == pytest.approx(first.rotation_rmse_deg, abs=1e-6)
    assert float(rows[0]["geodesic_rmse_deg"]) == pytest.approx(first.geodesic_rmse_deg, abs=1e-6)


def test_report_lists_the_identification_warnings_per_block(result, group):
    data = report.build_report(result, group, blender="none")
    entries = [(clip["name"], kind, entry) for clip in data["clips"] for kind, entry in clip["inputs"].items()]
    for name, kind, entry in entries:
        blocks = result.get(name, kind).model.diagnostics["blocks"]
        expected = [f"{block}: {text}" for block, diagnostics in zip(result.get(name, kind).block_orders, blocks)
                    for text in diagnostics["warnings"]]
        assert entry["warnings"] == expected
    assert any(entry["warnings"] for *_, entry in entries)  # 60-frame clips: some block is ill-posed
    assert all(text.split(": ", 1)[0] in result.blocks for *_, e in entries for text in e["warnings"])


def test_rmse_legends_give_each_curves_mean(result):
    root = ElementTree.fromstring(figures.rmse_figure(result))
    for panel, clip in zip(root.findall(f"{SVG}g[@class='panel']"), result.clips):
        legends = [t.text for t in panel.iter(f"{SVG}text")]
        for kind in KINDS:
            assert f"{kind} ({result.get(clip, kind).rotation_rmse_deg:.2f}°)" in legends


def legend_lines(panel) -> list[str]:
    """Every legend line of a panel: a <text> right of the plot, or each of its <tspan> lines."""
    box = panel.find(f"{SVG}rect")
    right = float(box.get("x")) + float(box.get("width"))
    texts = [t for t in panel.iter(f"{SVG}text") if float(t.get("x", 0)) > right]
    return [line for t in texts for line in ([t.text] if t.text else [s.text for s in t.iter(f"{SVG}tspan")])]


def test_curves_that_coincide_share_one_legend_that_says_so():
    frames = np.arange(50.0)
    same = 2.0 + np.sin(frames / 5)
    panel = figures.Panel("p", (figures.Series("median", frames, same, mean=2.0),
                                figures.Series("average", frames, same + 1e-6, mean=2.0),
                                figures.Series("sine", frames, same + 1.0, mean=3.0)))
    root = ElementTree.fromstring(figures.render_svg([panel]))
    curves = root.findall(f".//{SVG}polyline")
    assert [c.get("data-series") for c in curves] == ["median", "average", "sine"]  # every curve is still drawn
    assert curves[0].get("stroke") == curves[1].get("stroke") != curves[2].get("stroke")
    text = " ".join(legend_lines(root.find(f"{SVG}g[@class='panel']")))
    assert "median = average (2.00°, coincide)" in text and "sine (3.00°)" in text
    assert [len(group) for group in figures.coinciding(panel.series)] == [2, 1]


def test_legends_stay_inside_their_panel_whatever_their_number_and_length():
    frames = np.arange(20.0)
    names = [f"a rather long channel name number {k}" for k in range(18)]
    panel = figures.Panel("p", tuple(figures.Series(name, frames, frames * k) for k, name in enumerate(names)))
    root = ElementTree.fromstring(figures.render_svg([panel, panel], columns=2))
    for index, group in enumerate(root.findall(f"{SVG}g[@class='panel']")):
        x0, x1 = index * figures.PANEL_WIDTH, (index + 1) * figures.PANEL_WIDTH
        texts = [t for t in group.iter(f"{SVG}text")
                 if float(t.get("x", 0)) > x0 + figures.PANEL_WIDTH - figures.MARGIN_RIGHT + 5]  # the legend's
        for text in texts:
            font = float(text.get("font-size"))
            lines = [text.text] if text.text else [s.text for s in text.iter(f"{SVG}tspan")]
            assert all(float(text.get("x")) + figures.GLYPH_WIDTH * font * len(line) <= x1 for line in lines)
        baselines = [float(t.get("y")) + sum(float(span.get("dy")) for span in t.iter(f"{SVG}tspan")) for t in texts]
        assert max(baselines) < figures.PANEL_HEIGHT  # nothing below the panel: no overlap with the next row
        assert np.all(np.diff(baselines) > 0)  # entries one below the other
    shown = " ".join(legend_lines(root.find(f"{SVG}g[@class='panel']")))
    assert shown.count("number") + int(shown.split("… and ")[1].split()[0]) == len(names)  # the rest counted


def test_inputs_figure_gives_every_channel_its_own_colour(result):
    root = ElementTree.fromstring(figures.inputs_figure(result))
    median = root.find(f"{SVG}g[@data-title='{result.clips[0]}: median']")
    colours = [c.get("stroke") for c in median.findall(f"{SVG}polyline")]
    assert len(colours) == 15 and len(set(colours)) == 15
