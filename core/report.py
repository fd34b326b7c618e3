"""Plain-data reports of an experiment: report.json (schema 2) and report.csv.

The JSON schema is documented in the README and in ``docs/report.schema.json``; kinds
are spelled exactly as the input kinds of :mod:`core.signals`. A report may also hold the
same group run with other presets (``presets``), so the paper's protocol and the project's
defaults can be read, tabled and plotted side by side.
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np

SCHEMA_VERSION = 2
CSV_COLUMNS = ("clip", "evaluation", "input", "frames", "fps", "rotation_rmse_deg", "geodesic_rmse_deg",
               "root_position_error", "order", "stable", "seconds", "preset")
IN_SAMPLE = {"reconstruction": True, "generation": False}


def _finite(value: float, what: str) -> float:
    value = float(value)
    if not math.isfinite(value):  # JSON has no NaN; a NaN here is a bug upstream, never a result
        raise ValueError(f"report: {what} is {value}")
    return value


def build_report(result, group, *, blender: str, files=None, preset: str | None = None,
                 compared=None) -> dict:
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
    preset : str, optional
        Name of the preset ``result`` ran with (:data:`core.experiment.PRESETS`); needed with
        ``compared``.
    compared : mapping of str to ExperimentResult, optional
        The same group run with other presets, by preset name. With it the report gains
        ``presets`` (:func:`preset_section`): ``preset`` first (``primary``), then these.

    Notes
    -----
    ``clips[i].inputs[kind]`` holds the reconstruction (in-sample) figures at its top level when
    reconstruction ran, and ``generation`` (held-out performer) when generation ran; each clip
    then also has ``generation_baselines``, the no-model predictions from the other clips.
    ``summary`` gives the means per evaluation beside the baselines.
    """
    if compared and preset is None:
        raise ValueError("report: name the preset of the primary run to compare it with "
                         f"{', '.join(map(repr, compared))}")
    if preset is not None and preset in (compared or {}):
        raise ValueError(f"report: preset {preset!r} is both the primary run and a compared one")
    evaluations = result.settings.evaluate
    clips = []
    for index, motion in enumerate(group):
        inputs = {}
        for kind in result.settings.inputs:
            where = f"clip '{motion.name}', input '{kind}'"
            entry = {}
            if "reconstruction" in evaluations:
                entry.update(_scores(result.get(motion.name, kind), where))
            if "generation" in evaluations:
                entry["generation"] = _scores(result.get(motion.name, kind, "generation"), f"{where}, generation")
            inputs[kind] = entry
        clip = {"name": motion.name, "frames": int(motion.n_frames), "fps": float(motion.fps), "inputs": inputs}
        if "generation" in evaluations:
            clip["generation_baselines"] = {
                name: {"rotation_rmse_deg": _finite(item.rotation_rmse_deg, f"clip '{motion.name}', {name}"),
                       "per_frame_rotation_rmse_deg": _finite_list(item.per_frame_rotation_rmse_deg,
                                                                   f"clip '{motion.name}', {name}"),
                       "geodesic_rmse_deg": _finite(item.geodesic_rmse_deg, f"clip '{motion.name}', {name}"),
                       "per_frame_geodesic_rmse_deg": _finite_list(item.per_frame_geodesic_rmse_deg,
                                                                   f"clip '{motion.name}', {name}")}
                for name, item in result.baselines[motion.name].items()}
        if files is not None:
            clip["file"] = str(files[index])
        clips.append(clip)
    document = {"schema": SCHEMA_VERSION, "blender": blender, "settings": result.settings.as_dict(),
                "evaluations": {name: {"in_sample": IN_SAMPLE[name]} for name in evaluations},
                "group": {"clips": list(result.clips), "medoid": result.medoid}, "clips": clips,
                "summary": _summary(result)}
    if compared:
        document["presets"] = {preset: preset_section(result, primary=True),
                               **{name: preset_section(other) for name, other in compared.items()}}
    return document


def preset_section(result, *, primary: bool = False) -> dict:
    """One entry of report.json's ``presets``: a group's run with one preset, per evaluation.

    Parameters
    ----------
    result : core.experiment.ExperimentResult
    primary : bool
        Whether this is the run the rest of the report describes.

    Returns
    -------
    dict
        ``{"primary", "settings", "medoid", "evaluations": {evaluation: {"in_sample",
        "mean_rotation_rmse_deg": {kind: deg}, "mean_geodesic_rmse_deg": {kind: deg},
        "best_input", "clips": [{"name", "frames", "inputs": {kind: scores}}]}}}``, the
        scores as in ``clips[i].inputs[kind]`` (one evaluation's, without nesting).
    """
    means = _summary(result)
    evaluations = {}
    for evaluation in result.settings.evaluate:
        rotation = means[evaluation]["mean_rotation_rmse_deg"]
        clips = [{"name": clip, "frames": int(result.get(clip, result.settings.inputs[0], evaluation)
                                              .reconstruction.n_frames),
                  "inputs": {kind: _scores(result.get(clip, kind, evaluation),
                                           f"clip '{clip}', input '{kind}', {evaluation}")
                             for kind in result.settings.inputs}}
                 for clip in result.clips]
        evaluations[evaluation] = {"in_sample": IN_SAMPLE[evaluation], "mean_rotation_rmse_deg": rotation,
                                   "mean_geodesic_rmse_deg": means[evaluation]["mean_geodesic_rmse_deg"],
                                   "best_input": min(rotation, key=rotation.get), "clips": clips}
    return {"primary": primary, "settings": result.settings.as_dict(), "medoid": result.medoid,
            "evaluations": evaluations}


def presets_table(report: dict) -> str:
    """The mean rotation RMSE [deg] per preset and input of every evaluation, as fixed-width text.

    ``report`` is a report.json document with ``presets``; one block per evaluation, one row
    per preset, the lowest of each row marked ``*``.
    """
    presets = report.get("presets")
    if not presets:
        raise ValueError("report: no presets were compared (the report has no 'presets' section)")
    blocks = []
    for evaluation in report["evaluations"]:
        kinds = list(next(iter(presets.values()))["evaluations"][evaluation]["mean_rotation_rmse_deg"])
        where = "in-sample" if IN_SAMPLE[evaluation] else "held-out performer"
        lines = [f"{evaluation} ({where}): mean rotation RMSE [deg] per preset",
                 "preset".ljust(12) + "".join(f"{kind:>16}" for kind in kinds)]
        for name, section in presets.items():
            means = section["evaluations"][evaluation]["mean_rotation_rmse_deg"]
            best = section["evaluations"][evaluation]["best_input"]
            lines.append(name.ljust(12) + "".join(f"{means[k]:>14.3f}°{'*' if k == best else ' '}" for k in kinds))
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n(* the lowest of the row)"


def _scores(item, where: str) -> dict:
    """The figures of one InputResult (reconstruction or generation)."""
    scores = {
        "rotation_rmse_deg": _finite(item.rotation_rmse_deg, f"{where}: rotation RMSE"),
        "per_frame_rotation_rmse_deg": _finite_list(item.per_frame_rotation_rmse_deg, f"{where}: per-frame RMSE"),
        "geodesic_rmse_deg": _finite(item.geodesic_rmse_deg, f"{where}: geodesic RMSE"),
        "per_frame_geodesic_rmse_deg": _finite_list(item.per_frame_geodesic_rmse_deg,
                                                    f"{where}: per-frame geodesic RMSE"),
        "root_position_error": _finite(item.root_position_error, f"{where}: root position error"),
        "order": int(item.order),
        "block_orders": {name: int(n) for name, n in item.block_orders.items()},
        "stable": bool(item.stable),
        "modelled": bool(item.modelled),
        "seconds": _finite(item.seconds, f"{where}: seconds"),
        "trained_on": list(item.trained_on),
        "warnings": model_warnings(item),
    }
    if item.order_validation:
        scores["order_validation"] = item.order_validation
    if item.evaluation == "generation":
        scores["warm_frames"] = int(item.warm_frames)
    return scores


def _summary(result) -> dict:
    """Means over clips per evaluation and kind, the baselines, and whether a model beats them."""
    summary = {evaluation: {"mean_rotation_rmse_deg": result.mean_rotation_rmse(evaluation),
                            "mean_geodesic_rmse_deg": _mean_geodesic(result, evaluation)}
               for evaluation in result.settings.evaluate}
    if "generation" in result.settings.evaluate:
        baseline_means = result.mean_baselines()
        best_kind, best = min(summary["generation"]["mean_rotation_rmse_deg"].items(), key=lambda item: item[1])
        best_baseline, floor = min(baseline_means.items(), key=lambda item: item[1])
        summary["generation"].update({
            "baselines_mean_rotation_rmse_deg": baseline_means, "best_input": best_kind,
            "best_baseline": best_baseline, "best_input_beats_best_baseline": bool(best < floor),
            "improvement_over_best_baseline": float(1.0 - best / floor) if floor > 0 else 0.0})
    return summary


def _mean_geodesic(result, evaluation: str) -> dict:
    """{kind: mean over clips of the geodesic RMSE [deg]} of one evaluation."""
    return {kind: float(np.mean([result.get(clip, kind, evaluation).geodesic_rmse_deg for clip in result.clips]))
            for kind in result.settings.inputs}


def _finite_list(values, what: str) -> list:
    return [_finite(v, what) for v in np.asarray(values).tolist()]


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
    """One row per clip x evaluation x input (mean values), columns :data:`CSV_COLUMNS`.

    Generation rows are followed by the clip's no-model baselines, whose ``input`` is
    ``baseline:NAME`` and whose model columns are empty. With ``presets`` the ``preset``
    column names the primary run's preset, and the rows of every compared preset follow
    (without baselines, which use no model); otherwise it is empty.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    presets = report.get("presets", {})
    primary = next((name for name, section in presets.items() if section["primary"]), "")
    evaluations = list(report["evaluations"])
    for clip in report["clips"]:
        head = [clip["name"]]
        for evaluation in evaluations:
            for kind, values in clip["inputs"].items():
                scores = values if evaluation == "reconstruction" else values["generation"]
                writer.writerow(_score_row(head + [evaluation, kind, clip["frames"], clip["fps"]], scores, primary))
            if evaluation == "generation":
                for name, scores in clip["generation_baselines"].items():
                    writer.writerow(head + [evaluation, f"baseline:{name}", clip["frames"], clip["fps"],
                                            f"{scores['rotation_rmse_deg']:.6f}", f"{scores['geodesic_rmse_deg']:.6f}",
                                            "", "", "", "", primary])
    fps = {clip["name"]: clip["fps"] for clip in report["clips"]}
    for name, section in presets.items():
        if section["primary"]:
            continue
        for index in range(len(report["clips"])):  # clip by clip, as the primary's rows
            for evaluation, part in section["evaluations"].items():
                clip = part["clips"][index]
                for kind, scores in clip["inputs"].items():
                    writer.writerow(_score_row([clip["name"], evaluation, kind, clip["frames"], fps[clip["name"]]],
                                               scores, name))
    return buffer.getvalue()


def _score_row(head: list, scores: dict, preset: str) -> list:
    """A CSV row: ``head`` (clip, evaluation, input, frames, fps), one InputResult's figures, the preset."""
    return head + [f"{scores['rotation_rmse_deg']:.6f}", f"{scores['geodesic_rmse_deg']:.6f}",
                   f"{scores['root_position_error']:.6f}", scores["order"], scores["stable"],
                   f"{scores['seconds']:.3f}", preset]
