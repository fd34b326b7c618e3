"""docs/report.schema.json names the same choices as the core (it documents report.json for other tools)."""

import dataclasses
import json
from pathlib import Path

from core import choices
from core.experiment import Settings

SCHEMA = json.loads((Path(__file__).resolve().parents[2] / "docs" / "report.schema.json").read_text())
SETTINGS = SCHEMA["properties"]["settings"]["properties"]


def test_every_setting_of_the_report_is_documented():
    assert set(Settings().as_dict()) <= set(SETTINGS)


def test_the_report_holds_every_setting():
    assert set(Settings().as_dict()) == {field.name for field in dataclasses.fields(Settings)}


def test_the_documented_choices_are_the_cores():
    for name, values in (("performer_offset", choices.PERFORMER_OFFSETS), ("scaling", choices.SCALINGS),
                         ("method", choices.METHODS), ("normalize", choices.NORMALIZATIONS),
                         ("alignment", ("auto",) + choices.ALIGNMENTS)):
        assert SETTINGS[name]["enum"] == list(values), name
