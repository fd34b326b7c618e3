"""Plain-data reports of an experiment: report.json (schema 1) and report.csv.

The JSON schema is documented in the README and in ``docs/report.schema.json``; kinds
are spelled exactly as the input kinds of :mod:`core.signals`.
"""

from __future__ import annotations

import csv
import io
import json
import math

SCHEMA_VERSION = 1
CSV_COLUMNS = ("clip", "input", "frames", "fps", "rotation_rmse_deg", "root_position_error", "order", "stable",
               "seconds")


def _finite(value: float, what: str) -> float:
    value = float(value)
    if not math.isfinite(value):  # JSON has no NaN; a NaN here is a bug upstream, never a result
        raise ValueError(f"report: {what} is {value}")
    return value


def build_report(result, group, *, blender: str, files=None) -> dict:
    """The report.json document of ``result`` (ExperimentResult) for ``group`` (Motions, same order).

    Parameters
    ----------
    result : core.experiment.ExperimentResult
    group : sequence of Motion
        The clips as identified (names match ``result.clips``).
    blender : str
        Blender version string ("4.2.23 LTS"), or "none" outside Blender.
    files : sequence of str, optional
        Source file of each clip, recorded as ``clips[i].file``.
    """
    clips = []
    for index, motion in enumerate(group):
        inputs = {}
        for kind in result.settings.inputs:
            item = result.get(motion.name, kind)
            where = f"clip '{motion.name}', input '{kind}'"
            inputs[kind] = {
                "rotation_rmse_deg": _finite(item.rotation_rmse_deg, f"{where}: rotation RMSE"),
                "per_frame_rotation_rmse_deg": [_finite(v, f"{where}: per-frame RMSE")
                                                for v in item.per_frame_rotation_rmse_deg.tolist()],
                "root_position_error": _finite(item.root_position_error, f"{where}: root position error"),
                "order": int(item.order),
                "block_orders": {name: int(n) for name, n in item.block_orders.items()},
                "stable": bool(item.stable),
                "seconds": _finite(item.seconds, f"{where}: seconds"),
                "warnings": model_warnings(item),
            }
        entry = {"name": motion.name, "frames": int(motion.n_frames), "fps": float(motion.fps), "inputs": inputs}
        if files is not None:
            entry["file"] = str(files[index])
        clips.append(entry)
    return {"schema": SCHEMA_VERSION, "blender": blender, "settings": result.settings.as_dict(),
            "group": {"clips": list(result.clips), "medoid": result.medoid}, "clips": clips}


def model_warnings(item) -> list[str]:
    """The identification warnings of an InputResult's model, each prefixed with its block's name."""
    diagnostics = item.model.diagnostics
    if "blocks" not in diagnostics:  # one model, not recombined blocks
        return list(diagnostics.get("warnings", []))
    return [f"{block}: {text}" for block, block_diagnostics in zip(item.block_orders, diagnostics["blocks"])
            for text in block_diagnostics.get("warnings", [])]


def report_json(report: dict) -> str:
    return json.dumps(report, indent=1, allow_nan=False) + "\n"


def report_csv(report: dict) -> str:
    """One row per clip x input (mean values), columns :data:`CSV_COLUMNS`."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for clip in report["clips"]:
        for kind, values in clip["inputs"].items():
            writer.writerow([clip["name"], kind, clip["frames"], clip["fps"], f"{values['rotation_rmse_deg']:.6f}",
                             f"{values['root_position_error']:.6f}", values["order"], values["stable"],
                             f"{values['seconds']:.3f}"])
    return buffer.getvalue()
