"""Every value of every option through the panel in real Blender: the scene property takes it, and the run's
Settings hold it, the same Settings the batch's command line gives the same run (the core and both command
lines: tests/core_tests/test_options.py)."""

import importlib
import importlib.util
from pathlib import Path

import pytest

import bpy

from core import options  # the checkout's table (standard library only): the cases are known before Blender runs

REPO_ROOT = Path(__file__).resolve().parents[2]
CASES = [(option, value) for option in options.OPTIONS for value in option.examples()]


@pytest.fixture(scope="module")
def modules(extension):
    class Modules:
        bridge = importlib.import_module(f"{extension.module}.adapters.bridge")
        properties = importlib.import_module(f"{extension.module}.props.properties")
        preferences = importlib.import_module(f"{extension.module}.preferences")
    spec = importlib.util.spec_from_file_location("motion_lds_batch_options", REPO_ROOT / "scripts" /
                                                  "motion_lds_batch.py")
    Modules.batch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(Modules.batch)  # defines only: main() runs under __main__
    return Modules


@pytest.fixture
def group(empty_scene, tmp_path, import_walk_group):
    objects = import_walk_group(tmp_path, n_performers=3, n_frames=(40, 50), seed=8)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    return objects


def _set_in_panel(modules, option, value) -> None:
    """The user's way to give ``option`` the ``value``: its scene property, or for the two options the scene
    holds elsewhere, the body-part checkbox and the extension's preference."""
    settings = bpy.context.scene.motion_lds
    if option.name == "blocks":
        settings.use_blocks = value != "none"  # no bone collections assigned: the automatic blocks
    elif option.name == "max_order":
        modules.preferences.preferences(bpy.context).max_auto_order = value
    else:
        modules.properties.store_option(settings, option.name, value)


def gathered_settings(modules, chosen=None):
    max_order = modules.preferences.preferences(bpy.context).max_auto_order
    return modules.bridge.gather_group(bpy.context.scene.motion_lds, max_order=max_order, chosen=chosen).settings


@pytest.mark.parametrize("option, value", CASES, ids=[f"{o.name}={v}" for o, v in CASES])
def test_every_choice_of_every_option_reaches_the_run_from_the_panel_and_the_batch(group, modules, core, option,
                                                                                 value):
    preferences = modules.preferences.preferences(bpy.context)
    try:
        _set_in_panel(modules, option, value)
        # what Identify runs (IdentificationJob gathers so; building its experiment would also check the clips
        # are long enough for the largest order and horizon)
        from_panel = gathered_settings(modules)
        expected = core.experiment.Settings(**{"max_order": preferences.max_auto_order, option.name: value})
        assert from_panel == expected
        if option.kind != "blocks":  # the batch's blocks are the scene's bone collections, as the panel's
            chosen = modules.batch.parse_arguments(["--bvh", "a.bvh", "--out", "o",
                                                    *options.cli_text(option, value)]).chosen
            assert gathered_settings(modules, chosen) == expected
    finally:
        preferences.max_auto_order = options.DEFAULT_MAX_AUTO_ORDER


def test_the_panel_properties_are_the_table(empty_scene, modules):
    properties = empty_scene.motion_lds.bl_rna.properties
    for option in modules.properties.PANEL_OPTIONS:
        prop = properties[option.name]
        assert prop.name == option.label, option.name
        if option.kind in ("enum", "set"):
            assert prop.enum_items.keys() == list(option.names), option.name
        mode = modules.properties.mode_property(option)
        if mode:
            assert properties[mode].enum_items.keys() == [*option.names, modules.properties.VALUE]
        if option.kind == "int":
            assert (prop.hard_min, prop.hard_max) == (option.minimum, option.maximum or 2 ** 31 - 1), option.name
    order = modules.preferences.MotionLDSPreferences.bl_rna.properties["max_auto_order"]
    assert (order.default, order.hard_min, order.hard_max) == (options.DEFAULT_MAX_AUTO_ORDER, 1, options.MAX_ORDER)


def test_the_panel_shows_what_a_preset_sets_as_the_presets(group, modules, core):
    settings = bpy.context.scene.motion_lds
    settings.normalize, settings.order_mode, settings.order = "max", "value", 5
    settings.preset = "paper"
    run = gathered_settings(modules)
    assert (run.normalize, run.order, run.max_order) == ("none", "hankel", 10)  # the preset's: drawn as such
    assert run == core.experiment.preset_settings("paper", blocks="auto")
