"""The library's index: OUT/library.json, library.csv and library.svg (one row per group), written atomically."""

from __future__ import annotations

import csv
import io
import json
import math
from html import escape
from pathlib import Path

from .atomic import write_atomically

INDEX_SCHEMA = 1
STATUSES = ("ok", "failed", "skipped")
ENTRY_FIELDS = ("name", "status", "clips", "frames", "seconds", "error")
INDEX_FILES = ("library.json", "library.csv", "library.svg")


BASELINE_MARK = " [baseline]"


def figures_of(entry: dict) -> dict:
    """``{evaluation: {column: deg}}``: the inputs' figures, and in generation also the no-model baselines
    (columns ``"<name> [baseline]"``), which every generation figure is to be read against."""
    figures = {evaluation: dict(kinds) for evaluation, kinds in entry["mean_rotation_rmse_deg"].items()}
    for name, value in (entry.get("generation_baselines_deg") or {}).items():
        figures.setdefault("generation", {})[name + BASELINE_MARK] = value
    return figures


def columns_of(entries) -> list[tuple[str, str]]:
    """[(evaluation, column)] present in any entry, in first-seen order."""
    seen = {}
    for entry in entries:
        for evaluation, kinds in figures_of(entry).items():
            for kind in kinds:
                seen.setdefault((evaluation, kind), None)
    return list(seen)


def library_document(entries, options: dict, remaining) -> dict:
    """The library.json document. ``entries``: finished groups; ``remaining``: names not finished."""
    groups = sorted(entries, key=lambda e: e["name"])
    totals = {status: sum(e["status"] == status for e in groups) for status in STATUSES}
    return {"schema": INDEX_SCHEMA, "options": options, "complete": not remaining, "remaining": sorted(remaining),
            "totals": totals, "groups": groups}


def library_csv(document: dict) -> str:
    """One row per group: the entry's fields, then one ``rmse_deg.<evaluation>.<column>`` column per figure."""
    columns = columns_of(document["groups"])
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*ENTRY_FIELDS, *(f"rmse_deg.{evaluation}.{kind}" for evaluation, kind in columns)])
    for entry in document["groups"]:
        figures = figures_of(entry)
        cells = [_cell(entry[field]) for field in ENTRY_FIELDS]
        cells += [_cell(figures.get(evaluation, {}).get(kind)) for evaluation, kind in columns]
        writer.writerow(cells)
    return buffer.getvalue()


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6f}"
    return str(value)


# Heat map: per row and evaluation the best (lowest) RMSE is green, the worst red.
_ROW_HEIGHT, _CELL_WIDTH, _NAME_WIDTH, _HEADER = 22, 120, 220, 58
_GOOD, _BAD = (0x2c, 0xa0, 0x2c), (0xd6, 0x27, 0x28)


def library_svg(document: dict) -> str:
    """One row per group, one cell per evaluation x input with its mean rotation RMSE [deg]."""
    groups, columns = document["groups"], columns_of(document["groups"])
    width = _NAME_WIDTH + _CELL_WIDTH * max(1, len(columns)) + 10
    height = _HEADER + _ROW_HEIGHT * len(groups) + 30
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'font-family="sans-serif" font-size="12">',
             f'<rect width="{width}" height="{height}" fill="white"/>',
             '<text x="8" y="18" font-size="14" font-weight="bold">Mean rotation RMSE per group and input [deg] '
             '(green: best of the row per evaluation)</text>']
    for index, (evaluation, kind) in enumerate(columns):
        x = _NAME_WIDTH + index * _CELL_WIDTH + _CELL_WIDTH / 2
        parts.append(f'<text x="{x:.0f}" y="38" text-anchor="middle" fill="#555">{escape(evaluation)}</text>')
        parts.append(f'<text x="{x:.0f}" y="52" text-anchor="middle" font-weight="bold">{escape(kind)}</text>')
    for row, entry in enumerate(groups):
        parts.extend(_row_svg(entry, columns, _HEADER + row * _ROW_HEIGHT))
    parts.append(f'<text x="8" y="{height - 10}" fill="#555">{len(groups)} groups: '
                 + ", ".join(f"{n} {s}" for s, n in document["totals"].items()) + "</text>")
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def _row_svg(entry: dict, columns, y: float) -> list[str]:
    name = escape(entry["name"])
    parts = [f'<g data-group="{name}" data-status="{entry["status"]}">',
             f'<text x="8" y="{y + 15}">{name}</text>']
    if entry["status"] == "failed":
        message = escape(f'failed: {entry["error"]}'[:120])
        parts.append(f'<text x="{_NAME_WIDTH}" y="{y + 15}" fill="{_hex(_BAD)}">{message}</text>')
        return parts + ["</g>"]
    figures = figures_of(entry)
    for index, (evaluation, kind) in enumerate(columns):
        value = figures.get(evaluation, {}).get(kind)
        if value is None:
            continue
        row_values = [v for v in figures[evaluation].values() if v is not None and math.isfinite(v)]
        low, high = min(row_values), max(row_values)
        share = 0.0 if high <= low else (value - low) / (high - low)
        colour = tuple(round(g + share * (b - g)) for g, b in zip(_GOOD, _BAD))
        x = _NAME_WIDTH + index * _CELL_WIDTH
        parts.append(f'<rect x="{x + 1}" y="{y + 1}" width="{_CELL_WIDTH - 2}" height="{_ROW_HEIGHT - 2}" '
                     f'fill="{_hex(colour)}" fill-opacity="0.35" data-input="{escape(kind)}" '
                     f'data-evaluation="{escape(evaluation)}" data-rmse-deg="{value:.6g}"/>')
        parts.append(f'<text x="{x + _CELL_WIDTH / 2:.0f}" y="{y + 15}" text-anchor="middle">{value:.3g}°</text>')
    return parts + ["</g>"]


def _hex(colour) -> str:
    return "#" + "".join(f"{c:02x}" for c in colour)


def write_index(out: Path, entries, options: dict, remaining=()) -> dict:
    """Write the three index files into ``out``; returns the library.json document."""
    document = library_document(entries, options, remaining)
    write_atomically(out / "library.json", json.dumps(document, indent=1, allow_nan=False) + "\n")
    write_atomically(out / "library.csv", library_csv(document))
    write_atomically(out / "library.svg", library_svg(document))
    return document
