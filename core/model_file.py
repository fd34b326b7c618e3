"""Saved models: one :class:`core.generate.SourceModel` per JSON file, plain data, never code.

A file holds ``"format": "motion_lds.models"``, ``"schema": 3``, the clip, evaluation, output
channels, body-part block map, the input (kind, normalisation, the channel each column copies),
warm frames, order rule, prior, unwrapping, the rotation representation with its chart reference
(one unit quaternion per bone, or null for euler), whether the clip's references excluded it, the
performer offset's shrink factors (null without one), how the references were DTW-aligned, and the LDS as
:func:`core.lds.to_document` writes it (``docs/model.schema.json``). Schema 1 files (the first release:
euler models, no representation keys) and schema 2 files (no alignment: the closed DTW) are still read.
Loading checks all of it (format, schema, shapes, finiteness, names, unit quaternions) and raises one ``ValueError``
naming the file.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from . import lds as lds_io
from . import signals
from ._files import check_regular, chmod_as_created
from .experiment import EVALUATIONS
from .generate import SourceModel
from .motion import CHANNEL_PROPERTIES, Channel

FORMAT = "motion_lds.models"
SCHEMA = 3
READABLE_SCHEMAS = (1, 2, SCHEMA)
SUFFIX = ".json"
_KEYS = ("format", "schema", "clip", "evaluation", "channels", "blocks", "input", "warm_frames", "order_rule",
         "prior", "unwrap", "lds")
_SCHEMA_2_KEYS = ("representation", "chart_reference", "references_exclude_clip", "offset_shrink")
_SCHEMA_1_DEFAULTS = {"representation": "euler", "chart_reference": None, "references_exclude_clip": False,
                      "offset_shrink": None}
_SCHEMA_3_KEYS = ("alignment",)
_SCHEMA_2_DEFAULTS = {"alignment": "closed"}  # the only alignment before schema 3
_INPUT_KEYS = ("kind", "normalize", "names")


class ModelWarning(UserWarning):
    """A model file that loads but cannot be trusted as it is (an unstable A)."""


def to_document(source: SourceModel) -> dict:
    """The JSON-ready dict of one saved model."""
    return {"format": FORMAT, "schema": SCHEMA, "clip": source.clip, "evaluation": source.evaluation,
            "channels": [[c.bone, c.property, int(c.index)] for c in source.channels],
            "blocks": {name: list(channels) for name, channels in (source.blocks or {}).items()},
            "input": {"kind": source.kind, "normalize": source.normalize, "names": list(source.input_names)},
            "warm_frames": int(source.warm_frames), "order_rule": source.order_rule, "prior": source.prior,
            "unwrap": bool(source.unwrap), "representation": source.representation,
            "chart_reference": None if source.chart_reference is None else source.chart_reference.tolist(),
            "references_exclude_clip": bool(source.references_exclude_clip),
            "offset_shrink": None if source.offset_shrink is None else source.offset_shrink.tolist(),
            "alignment": source.alignment, "lds": lds_io.to_document(source.model),
            "frames": None if source.frames is None else {clip: [int(first), int(last)]
                                                          for clip, (first, last) in source.frames.items()}}


def from_document(document, name: str) -> SourceModel:
    """The :class:`SourceModel` of a :func:`to_document` dict; ValueError naming ``name`` when it is not one."""
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        found = document.get("format") if isinstance(document, dict) else type(document).__name__
        raise ValueError(f"'{name}' is not a Motion LDS model file (format {found!r}, expected {FORMAT!r})")
    schema = document.get("schema")
    if isinstance(schema, bool) or schema not in READABLE_SCHEMAS:
        raise ValueError(f"'{name}' has model schema {schema!r}; this version reads schemas "
                         f"{', '.join(map(str, READABLE_SCHEMAS))}")
    wanted = _KEYS + (_SCHEMA_2_KEYS if schema >= 2 else ()) + (_SCHEMA_3_KEYS if schema >= 3 else ())
    missing = [key for key in wanted if key not in document]
    if missing:
        raise ValueError(f"'{name}' is not a complete model file: missing {', '.join(missing)}")
    if schema == 1:
        document = {**document, **_SCHEMA_1_DEFAULTS}
    if schema <= 2:
        document = {**document, **_SCHEMA_2_DEFAULTS}
    entry = document["input"]
    if not isinstance(entry, dict) or any(key not in entry for key in _INPUT_KEYS):
        raise ValueError(f"'{name}': 'input' must be an object with {', '.join(_INPUT_KEYS)}")
    _check_choice(name, "input kind", entry["kind"], signals.INPUT_KINDS)
    _check_choice(name, "normalisation", entry["normalize"], signals.NORMALIZATIONS)
    _check_choice(name, "evaluation", document["evaluation"], EVALUATIONS)
    _check_choice(name, "representation", document["representation"], signals.REPRESENTATIONS)
    _check_choice(name, "alignment", document["alignment"], signals.ALIGNMENTS)
    try:
        model = lds_io.from_document(document["lds"], name)
    except ValueError as error:
        raise ValueError(f"'{name}': {error}") from None
    channels = _channels(name, document["channels"], model.n_outputs)
    input_names = _strings(name, "input names", entry["names"])
    if len(input_names) != model.n_inputs:
        raise ValueError(f"'{name}': {len(input_names)} input names for a model of {model.n_inputs} inputs")
    if not isinstance(document["warm_frames"], int) or document["warm_frames"] < 1:
        raise ValueError(f"'{name}': warm_frames must be a positive integer, got {document['warm_frames']!r}")
    if not isinstance(document["clip"], str) or not isinstance(document["prior"], str):
        raise ValueError(f"'{name}': clip and prior must be text")
    if not isinstance(document["references_exclude_clip"], bool):
        raise ValueError(f"'{name}': references_exclude_clip must be true or false")
    try:
        return SourceModel(clip=document["clip"], kind=entry["kind"], evaluation=document["evaluation"], model=model,
                           channels=channels, input_names=input_names, normalize=entry["normalize"],
                           warm_frames=document["warm_frames"], blocks=_blocks(name, document["blocks"], channels),
                           order_rule=document["order_rule"], prior=document["prior"],
                           unwrap=bool(document["unwrap"]), representation=document["representation"],
                           chart_reference=_quaternions(name, document["chart_reference"]),
                           references_exclude_clip=document["references_exclude_clip"],
                           offset_shrink=_numbers(name, "offset_shrink", document["offset_shrink"]),
                           alignment=document["alignment"], frames=_frames(name, document.get("frames")))
    except ValueError as error:  # shapes, unit quaternions and choices are checked by SourceModel itself
        raise ValueError(f"'{name}': {error}") from None


def _frames(name: str, frames):
    """{clip: (first, last)} of the optional ``frames`` entry (None stays None); ValueError unless whole frames."""
    if frames is None:
        return None
    valid = isinstance(frames, dict) and all(
        isinstance(pair, list) and len(pair) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in pair)
        and pair[0] <= pair[1] for pair in frames.values())
    if not valid:
        raise ValueError(f"'{name}': frames must map each clip to [first, last] whole frames")
    return {str(clip): (pair[0], pair[1]) for clip, pair in frames.items()}


def _check_choice(name: str, what: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"'{name}': unknown {what} {value!r}; expected one of {choices}")


def _quaternions(name: str, rows):
    """The chart reference as an (n_bones, 4) float array (None stays None); ValueError unless numbers, finite."""
    if rows is None:
        return None
    if not (isinstance(rows, list) and all(isinstance(row, list) and len(row) == 4 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in row) for row in rows)):
        raise ValueError(f"'{name}': chart_reference must be null or a list of [w, x, y, z] numbers per bone")
    reference = np.array(rows, dtype=np.float64).reshape(len(rows), 4)
    if not np.isfinite(reference).all():
        raise ValueError(f"'{name}': chart_reference contains NaN or infinity")
    return reference


def _numbers(name: str, what: str, values):
    """A list of finite numbers as a float array (None stays None); ValueError naming the file otherwise."""
    if values is None:
        return None
    if not (isinstance(values, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                             for v in values)) or not np.isfinite(values).all():
        raise ValueError(f"'{name}': {what} must be null or a list of finite numbers")
    return np.array(values, dtype=np.float64)


def _strings(name: str, what: str, values) -> tuple:
    if not isinstance(values, list) or not all(isinstance(v, str) for v in values):
        raise ValueError(f"'{name}': {what} must be a list of text")
    return tuple(values)


def _channels(name: str, entries, n_outputs: int) -> tuple:
    if not isinstance(entries, list) or len(entries) != n_outputs:
        count = len(entries) if isinstance(entries, list) else "no"
        raise ValueError(f"'{name}': {count} channels for a model of {n_outputs} outputs")
    channels = []
    for entry in entries:
        if not (isinstance(entry, list) and len(entry) == 3 and isinstance(entry[0], str)
                and entry[1] in CHANNEL_PROPERTIES and entry[2] in (0, 1, 2)):
            raise ValueError(f"'{name}': channel {entry!r} is not [bone, 'location'|'rotation_euler', 0..2]")
        channels.append(Channel(entry[0], entry[1], int(entry[2])))
    if len(set(channels)) != len(channels):
        raise ValueError(f"'{name}': channels repeat")
    return tuple(channels)


def _blocks(name: str, blocks, channels) -> dict:
    if not isinstance(blocks, dict):
        raise ValueError(f"'{name}': blocks must be an object of block name -> channel names")
    known = {str(c) for c in channels}
    out = {}
    for block, members in blocks.items():
        members = _strings(name, f"block '{block}'", members)
        unknown = [m for m in members if m not in known]
        if unknown:
            raise ValueError(f"'{name}': block '{block}' names channel {unknown[0]}, which the model lacks")
        out[block] = list(members)
    return out


def file_name(source: SourceModel) -> str:
    """``<clip>__<kind>__<evaluation>.json`` with characters unsafe in file names replaced by '_'."""
    stem = "__".join(re.sub(r"[^A-Za-z0-9._-]+", "_", part) for part in (source.clip, source.kind, source.evaluation))
    return stem + SUFFIX


def save(source: SourceModel, path) -> Path:
    """Write one model file atomically (a temporary file renamed into place); returns the path."""
    return save_all([source], Path(path).parent, names=[Path(path).name])[0]


def save_all(sources: Sequence[SourceModel], folder, *, names: Sequence[str] | None = None) -> list[Path]:
    """Write every model into ``folder`` (created); each file appears whole or not at all.

    Every document is serialised before the first file is written, so a model that cannot be
    written (non-finite numbers) leaves the folder untouched.
    """
    folder = Path(folder)
    names = list(names) if names is not None else [file_name(s) for s in sources]
    if len(set(names)) != len(names):
        raise ValueError("two models would be saved under the same file name")
    texts = [to_text(source) for source in sources]
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in zip(names, texts):
        handle, partial = tempfile.mkstemp(prefix=".motion_lds-", suffix=SUFFIX, dir=folder)
        try:
            with os.fdopen(handle, "w", encoding="utf-8") as stream:
                stream.write(text)
            chmod_as_created(partial)
            os.replace(partial, folder / name)
        except BaseException:
            Path(partial).unlink(missing_ok=True)
            raise
        written.append(folder / name)
    return written


def to_text(source: SourceModel) -> str:
    """The model file's text (one line of JSON); ValueError for non-finite numbers."""
    return json.dumps(to_document(source), allow_nan=False)


def from_text(text: str, name: str) -> SourceModel:
    """The model of a model file's text; ValueError naming ``name`` for anything that is not a valid model."""
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"'{name}' is not a Motion LDS model file (invalid JSON at line {error.lineno})") from None
    except RecursionError:  # json nests one Python call per level
        raise ValueError(f"'{name}' is not a Motion LDS model file (JSON nested too deeply)") from None
    return from_document(document, name)


def load(path) -> SourceModel:
    """Read one model file; ValueError naming the file for anything that is not a valid model.

    Warns (:class:`ModelWarning`) when the model is unstable (spectral radius of A above 1): its
    output grows without bound, so long generated clips are refused by :mod:`core.guard`.
    """
    path = Path(path)
    try:
        check_regular(path)
        with open(path, encoding="utf-8") as stream:
            text = stream.read()
    except UnicodeDecodeError:
        raise ValueError(f"'{path.name}' is not a Motion LDS model file (not text)") from None
    except OSError as error:
        raise ValueError(f"'{path.name}': cannot be read ({error.strerror or error})") from None
    except ValueError as error:
        raise ValueError(f"'{path.name}': {error}") from None
    source = from_text(text, path.name)
    radius = source.model.spectral_radius
    if radius > 1.0:
        warnings.warn(f"'{path.name}': the model is unstable (spectral radius {radius:.4g} > 1); its output grows "
                      "without bound over long clips", ModelWarning, stacklevel=2)
    return source


def load_all(folder) -> list[SourceModel]:
    """Every ``*.json`` model file of ``folder``, sorted by file name; ValueError if there is none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"'{folder}' is not a folder of model files")
    paths = sorted(p for p in folder.iterdir() if p.suffix == SUFFIX and not p.name.startswith("."))
    if not paths:
        raise ValueError(f"'{folder}' holds no {SUFFIX} model files")
    return [load(path) for path in paths]
