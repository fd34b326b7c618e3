"""core/options.py is the one table of options: Settings, both command lines, the report schema and the docs
read it, and every value it offers means the same everywhere (the panel's side is tests/blender/test_options.py)."""

import dataclasses
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from core import experiment, options

REPO_ROOT = Path(__file__).resolve().parents[2]
CLIPS = ["--bvh", "a.bvh", "--out", "out"]  # parsing alone reads no file


def _script(name: str):
    spec = importlib.util.spec_from_file_location(f"{name}_under_test", REPO_ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # defines only: main() runs under __main__
    return module


BATCH = _script("motion_lds_batch")
LIBRARY = _script("motion_lds_library")
CASES = [(option, value) for option in options.OPTIONS for value in option.examples()]


def _batch_settings(words: list) -> experiment.Settings:
    args = BATCH.parse_arguments(CLIPS + words)
    return experiment.preset_settings(args.preset, **args.chosen)


def _library_settings(words: list) -> experiment.Settings:
    return LIBRARY.group_options(LIBRARY.parse_arguments(["library", "--out", "out"] + words)).settings


@pytest.mark.parametrize("option, value", CASES, ids=[f"{o.name}={v}" for o, v in CASES])
def test_every_choice_of_every_option_means_the_same_in_settings_and_both_command_lines(option, value):
    expected = experiment.Settings(**{option.name: value})
    assert getattr(expected, option.name) == value
    assert expected.as_dict()[option.name] == option.to_json(value)
    words = options.cli_text(option, value)
    if option.kind == "blocks" and value != "auto":  # the batch takes bone collections: a Blender scene's
        assert getattr(_library_settings(words), option.name) == value
        return
    assert _batch_settings(words) == expected, words
    assert _library_settings(words) == expected, words


def test_the_table_is_settings_and_the_report():
    assert [field.name for field in dataclasses.fields(experiment.Settings)] == list(options.BY_NAME)
    assert experiment.Settings() == experiment.Settings(**{o.name: o.default for o in options.OPTIONS})
    assert list(experiment.Settings().as_dict()) == list(options.BY_NAME)
    for option in options.OPTIONS:
        assert option.name in experiment.Settings.__doc__ and option.help[1:] in " ".join(
            experiment.Settings.__doc__.split()), option.name


def test_the_schema_and_the_option_reference_are_generated_from_the_table():
    schema = json.loads(options.REPORT_SCHEMA.read_text(encoding="utf-8"))
    assert schema["properties"]["settings"] == options.settings_schema(), "run: python -m core.options"
    assert options.OPTIONS_DOC.read_text(encoding="utf-8") == options.markdown_table(), "run: python -m core.options"
    assert options.report_schema_text() == options.REPORT_SCHEMA.read_text(encoding="utf-8")


@pytest.mark.parametrize("flag, text", [("--order", "²"), ("--order", "٣"), ("--band", "³"), ("--horizon", " 4"),
                                        ("--warm-frames", "1_0"), ("--max-order", "+3"), ("--order", "3.0"),
                                        ("--ridge", "nan"), ("--ridge", "inf"), ("--ridge", "-1"), ("--ridge", "½"),
                                        ("--horizon", "1"), ("--order", "65"), ("--inputs", ","),
                                        ("--evaluate", "reconstruction,reconstruction")])
def test_numbers_are_ascii_digits_within_bounds_and_errors_are_one_line_exit_2(flag, text, capsys):
    option = next(o for o in options.OPTIONS if o.flag == flag)
    with pytest.raises(BATCH.BatchError) as batch_error:
        BATCH.parse_arguments(CLIPS + [flag, text])
    assert str(batch_error.value) == f"motion_lds_batch: {flag} must be {_valid(option)}, not {text!r}"
    assert LIBRARY.main(["library", "--out", "out", flag, text]) == LIBRARY.EXIT_USAGE
    assert capsys.readouterr().err == f"motion_lds_library: {flag} must be {_valid(option)}, not {text!r}\n"


def _valid(option) -> str:
    if option.kind != "set":
        return option.describe()
    return f"a comma-separated list of {', '.join(option.names)}" + (" (or both)" if option.aliases else "")


def test_what_is_set_explicitly_wins_over_the_preset():
    paper = experiment.preset_settings("paper")
    assert (paper.order, paper.normalize, paper.feedthrough) == ("hankel", "none", False)
    chosen = experiment.preset_settings("paper", order=5, normalize="max", feedthrough=True)
    assert (chosen.order, chosen.normalize, chosen.feedthrough, chosen.stable) == (5, "max", True, False)
    for words in (["--preset", "paper", "--order", "5", "--normalize", "max", "--feedthrough"],):
        assert _batch_settings(words) == chosen
        assert _library_settings(words) == chosen
    assert _batch_settings(["--preset", "paper"]) == paper == _library_settings(["--preset", "paper"])
    with pytest.raises(ValueError, match=r"unknown option 'colour'; choose from \('inputs'"):
        experiment.preset_settings("paper", colour="red")
    with pytest.raises(ValueError, match=r"unknown preset 'matlab'; choose from \('default', 'paper'\)"):
        experiment.preset_settings("matlab")


def test_every_preset_value_is_a_valid_value_of_its_option():
    for preset, values in options.PRESETS.items():
        assert set(values) <= set(options.BY_NAME), preset
        settings = experiment.preset_settings(preset)
        assert all(getattr(settings, name) == value for name, value in values.items())


def test_the_batch_reads_the_table_where_numpy_cannot_be_imported():
    blocked = ("import sys; sys.modules['numpy'] = sys.modules['scipy'] = None; import importlib.util; "
               f"spec = importlib.util.spec_from_file_location('batch', {str(BATCH.__file__)!r}); "
               "batch = importlib.util.module_from_spec(spec); spec.loader.exec_module(batch); "
               "print(batch.parse_arguments(['--bvh', 'a.bvh', '--out', 'o', '--order', '7']).chosen)")
    completed = subprocess.run([sys.executable, "-c", blocked], capture_output=True, text=True, check=False)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout == "{'order': 7}\n"
