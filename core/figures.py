"""SVG figures of an experiment, as in the paper: per-frame RMSE (Figs. 5-6, also per preset), inputs (A.3-A.6).

Plain SVG text built from numpy arrays (no plotting library, so it runs inside Blender's
Python as well as outside). Each curve is one ``<polyline>`` with a ``data-series``
attribute naming it, so tests and scripts can find curves without parsing geometry.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import escape

import numpy as np

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
PANEL_WIDTH, PANEL_HEIGHT = 520, 240
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 64, 175, 34, 46  # right: the legend


@dataclass(frozen=True)
class Series:
    """One curve: ``values`` (n_frames,) over ``frames`` (n_frames,); ``legend`` is its legend text
    when it should say more than ``name`` (which stays the curve's ``data-series``)."""

    name: str
    frames: np.ndarray
    values: np.ndarray
    legend: str = ""


@dataclass(frozen=True)
class Panel:
    title: str
    series: tuple[Series, ...]
    x_label: str = "frame"
    y_label: str = ""


def nice_ticks(low: float, high: float, count: int = 5) -> np.ndarray:
    """Round tick positions covering [low, high] (1, 2, 5 x 10^k steps)."""
    if not np.isfinite(low) or not np.isfinite(high):
        raise ValueError(f"figure: axis range [{low}, {high}] is not finite")
    if high <= low:
        high = low + 1.0
    raw = (high - low) / max(count - 1, 1)
    magnitude = 10.0 ** np.floor(np.log10(raw))
    step = magnitude * min((m for m in (1, 2, 5, 10) if m * magnitude >= raw), default=10)
    return np.arange(np.floor(low / step) * step, np.ceil(high / step) * step + 0.5 * step, step)


def _format_tick(value: float) -> str:
    return f"{value:.4g}"


def _title_size(title: str) -> str:
    """Font size [px] of a panel title: 14, smaller when a long title (e.g. HDM05 clip names) would
    overflow the panel (bold sans-serif glyphs are about 0.62 em wide)."""
    return f"{min(14.0, (PANEL_WIDTH - 12) / (0.62 * max(len(title), 1))):.1f}"


def _panel_svg(panel: Panel, x0: float, y0: float) -> list[str]:
    """SVG elements of one panel whose outer top-left corner is (x0, y0) [px]."""
    plot_w = PANEL_WIDTH - MARGIN_LEFT - MARGIN_RIGHT
    plot_h = PANEL_HEIGHT - MARGIN_TOP - MARGIN_BOTTOM
    left, top = x0 + MARGIN_LEFT, y0 + MARGIN_TOP
    frames = np.concatenate([s.frames for s in panel.series])
    values = np.concatenate([s.values for s in panel.series])
    x_ticks = nice_ticks(frames.min(), frames.max())
    y_ticks = nice_ticks(min(values.min(), 0.0) if values.min() >= 0 else values.min(), values.max())
    x_lo, x_hi, y_lo, y_hi = x_ticks[0], x_ticks[-1], y_ticks[0], y_ticks[-1]
    to_x = lambda x: left + (np.asarray(x) - x_lo) / (x_hi - x_lo) * plot_w  # noqa: E731
    to_y = lambda y: top + plot_h - (np.asarray(y) - y_lo) / (y_hi - y_lo) * plot_h  # noqa: E731
    out = [f'<g class="panel" data-title="{escape(panel.title)}">',
           f'<text x="{x0 + PANEL_WIDTH / 2:.1f}" y="{y0 + 20:.1f}" text-anchor="middle" '
           f'font-size="{_title_size(panel.title)}" font-weight="bold">{escape(panel.title)}</text>',
           f'<rect x="{left:.1f}" y="{top:.1f}" width="{plot_w}" height="{plot_h}" fill="none" stroke="#333"/>']
    for tick in x_ticks:
        x = to_x(tick)
        out.append(f'<line x1="{x:.1f}" y1="{top + plot_h:.1f}" x2="{x:.1f}" y2="{top + plot_h + 4:.1f}" '
                   'stroke="#333"/>'
                   f'<text x="{x:.1f}" y="{top + plot_h + 16:.1f}" text-anchor="middle" font-size="11">'
                   f'{_format_tick(tick)}</text>')
    for tick in y_ticks:
        y = to_y(tick)
        out.append(f'<line x1="{left:.1f}" y1="{y:.1f}" x2="{left + plot_w:.1f}" y2="{y:.1f}" stroke="#ddd"/>'
                   f'<text x="{left - 6:.1f}" y="{y + 4:.1f}" text-anchor="end" font-size="11">'
                   f'{_format_tick(tick)}</text>')
    out.append(f'<text x="{left + plot_w / 2:.1f}" y="{top + plot_h + 34:.1f}" text-anchor="middle" '
               f'font-size="12">{escape(panel.x_label)}</text>')
    out.append(f'<text transform="translate({x0 + 16:.1f},{top + plot_h / 2:.1f}) rotate(-90)" '
               f'text-anchor="middle" font-size="12">{escape(panel.y_label)}</text>')
    for index, series in enumerate(panel.series):
        colour = PALETTE[index % len(PALETTE)]
        points = " ".join(f"{x:.1f},{y:.1f}" for x, y in zip(to_x(series.frames), to_y(series.values)))
        out.append(f'<polyline data-series="{escape(series.name)}" fill="none" stroke="{colour}" '
                   f'stroke-width="1.4" points="{points}"/>')
        legend_y = top + 8 + 16 * index
        out.append(f'<line x1="{left + plot_w + 12:.1f}" y1="{legend_y:.1f}" x2="{left + plot_w + 32:.1f}" '
                   f'y2="{legend_y:.1f}" stroke="{colour}" stroke-width="2"/>'
                   f'<text x="{left + plot_w + 36:.1f}" y="{legend_y + 4:.1f}" font-size="11">'
                   f'{escape(series.legend or series.name)}</text>')
    out.append("</g>")
    return out


def render_svg(panels, columns: int = 2, title: str = "") -> str:
    """Panels in a grid of ``columns``; returns the SVG document text."""
    panels = list(panels)
    if not panels:
        raise ValueError("figure: no panels to draw")
    for panel in panels:
        for series in panel.series:
            if series.frames.shape != series.values.shape or series.values.ndim != 1 or not series.values.size:
                raise ValueError(f"figure: series '{series.name}' of panel '{panel.title}' has frames "
                                 f"{series.frames.shape} and values {series.values.shape}")
            if not np.isfinite(series.values).all():
                raise ValueError(f"figure: series '{series.name}' of panel '{panel.title}' is not finite")
    columns = min(columns, len(panels))
    rows = -(-len(panels) // columns)
    header = 30 if title else 0
    width, height = columns * PANEL_WIDTH, rows * PANEL_HEIGHT + header
    body = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" font-family="sans-serif">',
            f'<rect width="{width}" height="{height}" fill="white"/>']
    if title:
        body.append(f'<text x="{width / 2:.1f}" y="20" text-anchor="middle" font-size="16">{escape(title)}</text>')
    for index, panel in enumerate(panels):
        body.extend(_panel_svg(panel, (index % columns) * PANEL_WIDTH, header + (index // columns) * PANEL_HEIGHT))
    body.append("</svg>")
    return "\n".join(body) + "\n"


def rmse_figure(result) -> str:
    """Per-frame rotation RMSE of every input, one panel per clip and evaluation (the paper's Figs. 5-6).

    ``result`` is a :class:`core.experiment.ExperimentResult`. Reconstruction panels are
    in-sample; generation panels (held-out performer) also draw the no-model baselines.
    """
    panels = []
    for evaluation in result.settings.evaluate:
        label = "reconstruction, in-sample" if evaluation == "reconstruction" else "generation, held-out"
        for clip in result.clips:
            series = []
            for kind in result.settings.inputs:
                item = result.get(clip, kind, evaluation)
                frames = item.reconstruction.frame_start + np.arange(item.reconstruction.n_frames)
                series.append(Series(kind, frames, item.per_frame_rotation_rmse_deg))
            for name, baseline in result.baselines.get(clip, {}).items() if evaluation == "generation" else ():
                frames = baseline.prediction.frame_start + np.arange(baseline.prediction.n_frames)
                series.append(Series(f"baseline {name}", frames, baseline.per_frame_rotation_rmse_deg))
            panels.append(Panel(f"{clip} ({label})", tuple(series), y_label="rotation RMSE [deg]"))
    return render_svg(panels, title="Per-frame rotation RMSE")


EVALUATION_LABELS = {"reconstruction": "reconstruction (in-sample)", "generation": "generation (held-out)"}


def presets_figure(results) -> str:
    """The paper's Figs. 5-6 for each preset side by side: per-frame rotation RMSE of every input.

    Parameters
    ----------
    results : mapping of str to core.experiment.ExperimentResult
        The same group run with each preset, by preset name (e.g. ``{"default": ..., "paper": ...}``),
        with the same clips, inputs and evaluations.

    Returns
    -------
    str
        SVG text: one row per evaluation and clip, one column per preset; each panel has a
        curve per input [deg] over the frames, its legend giving the clip's mean [deg].
        Reconstruction panels say "reconstruction (in-sample)", generation ones "generation (held-out)".
    """
    results = dict(results)
    if not results:
        raise ValueError("figure: no preset results to draw")
    first = next(iter(results.values()))
    for name, result in results.items():
        if (result.clips, result.settings.inputs, result.settings.evaluate) != (
                first.clips, first.settings.inputs, first.settings.evaluate):
            raise ValueError(f"figure: preset '{name}' ran other clips, inputs or evaluations than "
                             f"'{next(iter(results))}'")
    panels = [Panel(f"{clip}: {name}, {EVALUATION_LABELS[evaluation]}", _preset_series(result, clip, evaluation),
                    y_label="rotation RMSE [deg]")
              for evaluation in first.settings.evaluate for clip in first.clips for name, result in results.items()]
    return render_svg(panels, columns=len(results),
                      title="Per-frame rotation RMSE per preset (Figs. 5-6): " + ", ".join(results))


def _preset_series(result, clip: str, evaluation: str) -> tuple[Series, ...]:
    """One curve per input kind of one clip and evaluation, legends with the clip's mean [deg]."""
    series = []
    for kind in result.settings.inputs:
        item = result.get(clip, kind, evaluation)
        frames = item.reconstruction.frame_start + np.arange(item.reconstruction.n_frames)
        series.append(Series(kind, frames, item.per_frame_rotation_rmse_deg,
                             legend=f"{kind} ({item.rotation_rmse_deg:.2f}°)"))
    return tuple(series)


# The joints the paper plots for multi-channel inputs (Figs. A.3-A.6), by common naming schemes:
# CMU-Daz BVH, CMU/HDM05 ASF, Mixamo, Bandai-Namco / Unreal style.
PLOTTED_JOINTS = (
    ("left shoulder", r"^(l_?shldr|lhumerus|left_?arm|upperarm_l|l_?upperarm|left_?shoulder_?joint)$"),
    ("left elbow", r"^(l_?forearm|lradius|left_?forearm|lowerarm_l|l_?lowerarm|forearm_l)$"),
    ("left hip", r"^(l_?thigh|lfemur|left_?up_?leg|upperleg_l|l_?upperleg|thigh_l)$"),
    ("left knee", r"^(l_?shin|ltibia|left_?leg|lowerleg_l|l_?lowerleg|shin_l|calf_l)$"),
)


def plotted_input_columns(input_names, root_bone: str | None) -> list[tuple[str, int]]:
    """[(label, column)] of a multi-channel input to plot: the paper's five joints, three angles each.

    The joints are the root, left shoulder, elbow, hip and knee (Figs. A.3-A.6 show all
    three rotation components of each); labels are ``"<joint> <x|y|z>"`` (the Euler
    component). Joints missing from the input (e.g. the root when it is excluded) are
    skipped, and so are components the input does not have.
    """
    import re

    def bone_of(name: str) -> str:
        return name.rsplit(".", 1)[0].split(":")[-1]

    component = re.compile(r"\.rotation_euler\[([012])\]$")
    chosen = []
    wanted = ([("root", re.compile(re.escape(root_bone) + "$"))] if root_bone else []) + \
        [(label, re.compile(pattern, re.IGNORECASE)) for label, pattern in PLOTTED_JOINTS]
    for label, pattern in wanted:
        bone = next((bone_of(name) for name in input_names if component.search(name)
                     and pattern.match(bone_of(name))), None)
        if bone is None:
            continue
        for column, name in enumerate(input_names):
            match = component.search(name)
            if match and bone_of(name) == bone:
                chosen.append((f"{label} {'xyz'[int(match.group(1))]}", column))
    return chosen


def plotted_inputs(item) -> list[tuple[str, int]]:
    """[(label, column)] of an InputResult's input worth showing: a one-channel input's single
    column, else :func:`plotted_input_columns` of the clip's root (possibly empty)."""
    if item.input.shape[1] == 1:
        return [(item.input_names[0], 0)]
    return plotted_input_columns(item.input_names, item.reconstruction.root_bones[0])


def has_input_channels(result) -> bool:
    """Whether any clip x input kind of ``result`` has an input channel (else there is no inputs figure).

    As :func:`inputs_figure`, it looks at the first evaluation's inputs.
    """
    evaluation = result.settings.evaluate[0]
    return any(result.get(clip, kind, evaluation).input.shape[1]
               for clip in result.clips for kind in result.settings.inputs)


def inputs_figure(result) -> str:
    """The input signal of every clip and input kind (the paper's Figs. A.3-A.6).

    One panel per clip x input kind with an input; multi-channel inputs show the three
    rotation components of the root, left shoulder, left elbow, left hip and left knee
    [deg] (:func:`plotted_input_columns`), one-channel inputs their single curve.
    """
    panels = []
    evaluation = result.settings.evaluate[0]  # the held-out clip's own input in generation
    for clip in result.clips:
        for kind in result.settings.inputs:
            item = result.get(clip, kind, evaluation)
            if item.input.shape[1] == 0:
                continue
            frames = item.reconstruction.frame_start + np.arange(item.input.shape[0])
            columns = plotted_inputs(item) or [(item.input_names[0], 0)]
            series = tuple(Series(label, frames, item.input[:, column]) for label, column in columns)
            y_label = "input [1]" if item.input.shape[1] == 1 else "input [deg]"
            panels.append(Panel(f"{clip}: {kind}", series, y_label=y_label))
    if not panels:
        raise ValueError("figure: no input has any channel (only 'zero' inputs were run)")
    return render_svg(panels, columns=max(1, len(result.settings.inputs) - ("zero" in result.settings.inputs)),
                      title="Input signals")
