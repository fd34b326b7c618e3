"""SVG figures of an experiment, as in the paper: per-frame RMSE (Figs. 5-6, also per preset), inputs (A.3-A.6).

Plain SVG text built from numpy arrays (no plotting library, so it runs inside Blender's
Python as well as outside). Each curve is one ``<polyline>`` with a ``data-series``
attribute naming it, so tests and scripts can find curves without parsing geometry.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import escape

import numpy as np

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf")
# Inputs' channels: one hue per joint, one shade per rotation component (x dark, y middle, z light), so every
# channel has its own colour and a joint's three read as one family.
CHANNEL_SHADES = (("#08519c", "#3182bd", "#9ecae1"), ("#a50f15", "#de2d26", "#fc9272"),
                  ("#006d2c", "#31a354", "#a1d99b"), ("#a63603", "#e6550d", "#fdae6b"),
                  ("#3f007d", "#756bb1", "#bcbddc"), ("#252525", "#737373", "#bdbdbd"))
PANEL_WIDTH, PANEL_HEIGHT = 520, 240
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 64, 175, 34, 46  # right: the legend
LEGEND_FONT, LEGEND_MIN_FONT = 11.0, 7.0  # [px]
GLYPH_WIDTH = 0.55  # average width of a sans-serif glyph [em] (DejaVu Sans, mixed case), to fit legend text
COINCIDE_FRACTION = 0.002  # curves closer than this share of the value range everywhere are drawn as one


@dataclass(frozen=True)
class Series:
    """One curve: ``values`` (n_frames,) over ``frames`` (n_frames,); ``legend`` is its legend text
    when it should say more than ``name`` (which stays the curve's ``data-series``); ``mean`` [deg],
    when given, follows the name in the legend; ``color`` overrides the panel's palette."""

    name: str
    frames: np.ndarray
    values: np.ndarray
    legend: str = ""
    mean: float | None = None
    color: str = ""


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
    colours = [series.color or PALETTE[index % len(PALETTE)] for index, series in enumerate(panel.series)]
    groups = coinciding(panel.series)
    for index, series in enumerate(panel.series):
        colour = colours[next(group[0] for group in groups if index in group)]  # a coinciding curve: one colour
        points = " ".join(f"{x:.1f},{y:.1f}" for x, y in zip(to_x(series.frames), to_y(series.values)))
        out.append(f'<polyline data-series="{escape(series.name)}" fill="none" stroke="{colour}" '
                   f'stroke-width="1.4" points="{points}"/>')
    entries = [(colours[group[0]], legend_text([panel.series[i] for i in group])) for group in groups]
    out.extend(_legend_svg(entries, left + plot_w + 12, top, x0 + PANEL_WIDTH - 2, y0 + PANEL_HEIGHT - 4))
    out.append("</g>")
    return out


def coinciding(series) -> list[list[int]]:
    """Indices of the series grouped by curves that coincide: same frames, and values everywhere within
    ``COINCIDE_FRACTION`` of the panel's value range (drawn on top of one another, they look like one)."""
    span = float(np.ptp(np.concatenate([s.values for s in series]))) if len(series) else 0.0
    limit = COINCIDE_FRACTION * max(span, 1e-12)
    groups: list[list[int]] = []
    for index, curve in enumerate(series):
        for group in groups:
            first = series[group[0]]
            if np.array_equal(first.frames, curve.frames) and np.abs(first.values - curve.values).max() <= limit:
                group.append(index)
                break
        else:
            groups.append([index])
    return groups


def legend_text(group) -> str:
    """The legend of one curve, or of curves that coincide: their names joined by "=" and said to coincide."""
    if len(group) == 1:
        series = group[0]
        if series.legend:
            return series.legend
        return series.name if series.mean is None else f"{series.name} ({series.mean:.2f}°)"
    names = " = ".join(s.name for s in group)
    mean = next((s.mean for s in group if s.mean is not None), None)
    return f"{names} ({'' if mean is None else f'{mean:.2f}°, '}coincide)"


def _wrapped(text: str, width: float, font: float) -> list[str]:
    """``text`` broken at spaces into lines of at most ``width`` px at ``font`` px (a longer word stays whole)."""
    most = max(1, int(width / (GLYPH_WIDTH * font)))
    lines: list[str] = []
    for word in text.split(" "):
        if lines and len(lines[-1]) + 1 + len(word) <= most:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return lines


def _legend_layout(entries, width: float, height: float):
    """(font [px], lines per entry) of the largest font from LEGEND_FONT down to LEGEND_MIN_FONT at which
    every entry, wrapped to ``width``, fits in ``height``. When none does, the entries that fit at the
    smallest font, and a last line saying how many more there are: a legend never runs past its panel."""
    font = LEGEND_FONT
    while True:
        lines = [_wrapped(text, width, font) for _, text in entries]
        if _legend_height(lines, font) <= height:
            return font, lines
        if font <= LEGEND_MIN_FONT:
            break
        font = max(LEGEND_MIN_FONT, font - 0.5)
    kept = len(lines)
    while kept > 0 and _legend_height(lines[:kept] + [["+"]], font) > height:
        kept -= 1
    return font, lines[:kept] + [[f"… and {len(lines) - kept} more"]]


def _legend_height(lines, font: float) -> float:
    """[px] of legend entries of these lines at ``font``: 1.25 em a line, 0.3 em between entries."""
    return sum(len(entry) for entry in lines) * 1.25 * font + 0.3 * font * len(lines)


def _legend_svg(entries, x0: float, y0: float, x1: float, y1: float) -> list[str]:
    """A legend in the box (x0, y0)-(x1, y1): a colour swatch and the (wrapped) text of each entry."""
    swatch = 20
    font, lines = _legend_layout(entries, x1 - x0 - swatch - 4, y1 - y0)
    step = 1.25 * font
    out, y = [], y0 + 0.9 * font
    colours = [colour for colour, _ in entries][:len(lines)] + [None] * (len(lines) - len(entries))
    if len(lines) <= len(entries) and lines and lines[-1][0].startswith("… and "):
        colours[-1] = None  # the line saying how many more entries there are has no curve
    for colour, entry_lines in zip(colours, lines):
        if colour is not None:
            out.append(f'<line x1="{x0:.1f}" y1="{y - 0.35 * font:.1f}" x2="{x0 + swatch:.1f}" '
                       f'y2="{y - 0.35 * font:.1f}" stroke="{colour}" stroke-width="2"/>')
        x = x0 + swatch + 4
        if len(entry_lines) == 1:
            out.append(f'<text x="{x:.1f}" y="{y:.1f}" font-size="{font:g}">{escape(entry_lines[0])}</text>')
        else:
            spans = "".join(f'<tspan x="{x:.1f}" dy="{0 if i == 0 else step:.1f}">{escape(line)}</tspan>'
                            for i, line in enumerate(entry_lines))
            out.append(f'<text x="{x:.1f}" y="{y:.1f}" font-size="{font:g}">{spans}</text>')
        y += len(entry_lines) * step + 0.3 * font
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
    in-sample; generation panels (held-out performer) also draw the no-model baselines. Each
    legend gives the curve's mean [deg]; curves that coincide (e.g. inputs whose blocks all chose
    no model, leaving the prior alone) share one colour and one legend entry that says so.
    """
    panels = []
    for evaluation in result.settings.evaluate:
        label = "reconstruction, in-sample" if evaluation == "reconstruction" else "generation, held-out"
        for clip in result.clips:
            series = []
            for kind in result.settings.inputs:
                item = result.get(clip, kind, evaluation)
                frames = item.reconstruction.frame_start + np.arange(item.reconstruction.n_frames)
                series.append(Series(kind, frames, item.per_frame_rotation_rmse_deg, mean=item.rotation_rmse_deg))
            for name, baseline in result.baselines.get(clip, {}).items() if evaluation == "generation" else ():
                frames = baseline.prediction.frame_start + np.arange(baseline.prediction.n_frames)
                series.append(Series(f"baseline {name}", frames, baseline.per_frame_rotation_rmse_deg,
                                     mean=baseline.rotation_rmse_deg))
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
    [deg] (:func:`plotted_input_columns`), each channel in its own colour (a hue per joint, a
    shade per component), one-channel inputs their single curve.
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
            series = tuple(Series(label, frames, item.input[:, column], color=_channel_colour(label, index))
                           for index, (label, column) in enumerate(columns))
            y_label = "input [1]" if item.input.shape[1] == 1 else "input [deg]"
            panels.append(Panel(f"{clip}: {kind}", series, y_label=y_label))
    if not panels:
        raise ValueError("figure: no input has any channel (only 'zero' inputs were run)")
    return render_svg(panels, columns=max(1, len(result.settings.inputs) - ("zero" in result.settings.inputs)),
                      title="Input signals")


def _channel_colour(label: str, index: int) -> str:
    """The colour of a plotted input channel ``"<joint> <x|y|z>"`` (the ``index``-th plotted): its joint's
    hue in its component's shade; a channel of another name gets the palette's colour."""
    joints = ["root"] + [joint for joint, _ in PLOTTED_JOINTS]
    joint, _, axis = label.rpartition(" ")
    if joint in joints and axis in ("x", "y", "z"):
        return CHANNEL_SHADES[joints.index(joint) % len(CHANNEL_SHADES)]["xyz".index(axis)]
    return PALETTE[index % len(PALETTE)]
