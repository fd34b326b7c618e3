"""The installed extension's sidebar panels and UI lists, drawn in real Blender against every state.

A real ``UILayout`` headless
----------------------------
The bpy module draws no region, so Blender never builds a panel's layout by itself. One
way gives a real layout all the same: ``WindowManager.popover_begin__internal`` (what
``WindowManager.popover`` calls before running its draw function) under a context
override of the 3D viewport's sidebar region of the home file's window. The region is
needed: ``template_list`` keeps its list state in it and segfaults without one. The
popover is never finished: ``popover_end__internal`` places the popup at the mouse and
segfaults headless (there is no event state; seen with bpy 4.2.23 and 5.3.0), so every
drawing leaks its small ``uiBlock``, which Blender reports at exit as "Not freed memory
blocks".

A real layout checks only part of what it is given: a wrong keyword, icon or argument
type raises, but an unknown property or operator, an enum value that is not an item, or
an unregistered UI list only prints a warning, and nothing drawn can be read back. So
the panels draw into :class:`CheckedLayout`, which checks each call against the RNA of
``UILayout``, of the data and of the operators, records it and forwards it to the real
layout; anything Blender prints while drawing (other than the icon warnings of a
headless session) fails the test as well. Each panel is drawn twice, into a checked real
layout and into the recorder alone, and the two records must agree. UI lists are drawn
by the real ``template_list`` (which calls ``draw_item`` per row with real layouts) and
again by the recorder with one checked layout per row, so the rows can be asserted on.
"""

from __future__ import annotations

import ctypes
import re
from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

import bpy

PANELS = ("MOTION_LDS_PT_group", "MOTION_LDS_PT_body_parts", "MOTION_LDS_PT_options", "MOTION_LDS_PT_frame_range",
          "MOTION_LDS_PT_advanced", "MOTION_LDS_PT_research", "MOTION_LDS_PT_results")
UI_LISTS = ("MOTION_LDS_UL_members", "MOTION_LDS_UL_blocks")
PARENTS = {"MOTION_LDS_PT_body_parts": "MOTION_LDS_PT_group", "MOTION_LDS_PT_options": "MOTION_LDS_PT_group",
           "MOTION_LDS_PT_frame_range": "MOTION_LDS_PT_options", "MOTION_LDS_PT_advanced": "MOTION_LDS_PT_options",
           "MOTION_LDS_PT_research": "MOTION_LDS_PT_options", "MOTION_LDS_PT_results": "MOTION_LDS_PT_group"}
HEADERS = ("MOTION_LDS_PT_body_parts", "MOTION_LDS_PT_frame_range")  # panels with a checkbox in the header
BODY_PARTS = {"Torso", "Left Arm", "Right Arm", "Left Leg", "Right Leg"}
INPUTS = {"median", "pose_distance"}
N_CLIPS = 3

UILAYOUT = bpy.types.UILayout.bl_rna
ICONS = frozenset(item.identifier for item in UILAYOUT.functions["label"].parameters["icon"].enum_items)
# What a headless session prints for icons it has no image of (4.2: "ERROR (bke.icons) ...",
# 5.x: "lib.icons | ERROR ..."): not a fault of the panel.
HEADLESS_NOISE = re.compile(r"no icon for icon ID")
BACKINGS = ("real", "recorder")


# ---------------------------------------------------------------------------------------------
# The validating layout recorder
# ---------------------------------------------------------------------------------------------

@dataclass(eq=False)
class Call:
    """One call on a layout: the function, its arguments by parameter name, and what it made."""

    method: str
    params: dict
    layout: "CheckedLayout | None" = None  # sub-layout returned by row(), column(), box() ...
    rows: list = field(default_factory=list)  # template_list: one CheckedLayout per drawn item
    properties: dict = field(default_factory=dict)  # operator: values assigned to its properties
    operator_type: object = None  # operator: its RNA type (``bpy.ops.<module>.<name>.get_rna_type()``)

    @property
    def text(self):
        return self.params.get("text")


def _derives_from(struct_rna, base_rna) -> bool:
    while struct_rna is not None:
        if struct_rna.identifier == base_rna.identifier:
            return True
        struct_rna = struct_rna.base
    return False


def check_value(where: str, prop, value) -> None:
    """Fail unless ``value`` fits RNA property or parameter ``prop``: its type, items and hard bounds."""
    kind = prop.type
    if kind == 'POINTER':
        if value is None:
            assert not prop.is_required, f"{where}: None for a required pointer"
            return
        assert isinstance(value, bpy.types.bpy_struct), f"{where}: expected an RNA struct, got {value!r}"
        if prop.fixed_type.identifier != "AnyType":
            assert _derives_from(value.bl_rna, prop.fixed_type), \
                f"{where}: expected a {prop.fixed_type.identifier}, got a {value.bl_rna.identifier}"
        return
    if getattr(prop, "is_array", False) and prop.array_length > 0:
        assert len(value) == prop.array_length, f"{where}: expected {prop.array_length} values, got {value!r}"
        for element in value:
            _check_scalar(where, prop, element)
        return
    _check_scalar(where, prop, value)


def _check_scalar(where: str, prop, value) -> None:
    kind = prop.type
    if kind == 'BOOLEAN':
        assert isinstance(value, bool), f"{where}: expected a bool, got {value!r}"
    elif kind in ('INT', 'FLOAT'):
        allowed = int if kind == 'INT' else (int, float)
        assert isinstance(value, allowed) and not isinstance(value, bool), \
            f"{where}: expected {kind.lower()}, got {value!r}"
        assert prop.hard_min <= value <= prop.hard_max, \
            f"{where}: {value!r} outside [{prop.hard_min}, {prop.hard_max}]"
    elif kind == 'STRING':
        assert isinstance(value, str), f"{where}: expected a string, got {value!r}"
    elif kind == 'ENUM':
        items = {item.identifier for item in prop.enum_items}
        if not items:  # items made by a callback at run time: nothing to check against here
            return
        chosen = value if prop.is_enum_flag else {value}
        assert isinstance(chosen, (set, frozenset)) and all(isinstance(v, str) for v in chosen), \
            f"{where}: expected {'a set of ' if prop.is_enum_flag else ''}enum identifiers, got {value!r}"
        assert chosen <= items, f"{where}: {sorted(chosen - items)} not among the items {sorted(items)}"
    else:
        raise AssertionError(f"{where}: cannot pass a value to a {kind} property")


def bind_arguments(function_name: str, args: tuple, kwargs: dict) -> dict:
    """The arguments of ``UILayout.<function_name>`` by parameter name, each checked against its RNA."""
    function = UILAYOUT.functions.get(function_name)
    assert function is not None, f"UILayout has no function {function_name!r}"
    inputs = [p for p in function.parameters if not p.is_output]
    names = [p.identifier for p in inputs]
    where = f"UILayout.{function_name}()"
    assert len(args) <= len(inputs), f"{where} takes at most {len(inputs)} positional arguments, got {len(args)}"
    bound = dict(zip(names, args))
    for key, value in kwargs.items():
        assert key in names, f"{where} has no keyword {key!r} (it has {names})"
        assert key not in bound, f"{where} got {key!r} twice"
        bound[key] = value
    missing = [p.identifier for p in inputs if p.is_required and p.identifier not in bound]
    assert not missing, f"{where} is missing {missing}"
    for parameter in inputs:
        if parameter.identifier in bound:
            value = bound[parameter.identifier]
            if parameter.identifier == "icon":
                assert value in ICONS, f"{where}: icon {value!r} is not a Blender icon"
            check_value(f"{where} {parameter.identifier}=", parameter, value)
    return bound


def _rna_property(where: str, data, name: str):
    prop = data.bl_rna.properties.get(name)
    assert prop is not None and name != "rna_type", \
        f"{where}: {data.bl_rna.identifier} has no property {name!r}"
    return prop


class CheckedOperatorProperties:
    """The properties returned by ``layout.operator()``: accepts only the operator's own properties."""

    def __init__(self, rna_type, real, record: dict):
        object.__setattr__(self, "_rna_type", rna_type)
        object.__setattr__(self, "_real", real)
        object.__setattr__(self, "_record", record)

    def __setattr__(self, name, value):
        where = f"{self._rna_type.identifier}.{name}"
        prop = _rna_property(where, SimpleNamespace(bl_rna=self._rna_type), name)
        assert not prop.is_readonly, f"{where} is read-only"
        check_value(where, prop, value)
        self._record[name] = value
        if self._real is not None:
            setattr(self._real, name, value)  # Blender's own check of the value

    def __getattr__(self, name):
        if name in self._record:
            return self._record[name]
        prop = _rna_property(f"{self._rna_type.identifier}.{name}", SimpleNamespace(bl_rna=self._rna_type), name)
        return getattr(self._real, name) if self._real is not None else prop.default


class CheckedLayout:
    """A UILayout stand-in that checks every call against RNA, records it and forwards it to ``real``.

    ``real`` is a real ``bpy.types.UILayout`` or None (record only).
    """

    def __init__(self, real=None):
        object.__setattr__(self, "_real", real)
        object.__setattr__(self, "calls", [])
        object.__setattr__(self, "attributes", {})

    # attributes: active, enabled, alignment, use_property_split, scale_x ...
    def __setattr__(self, name, value):
        prop = UILAYOUT.properties.get(name)
        assert prop is not None and name != "rna_type", f"UILayout has no property {name!r}"
        assert not prop.is_readonly, f"UILayout.{name} is read-only"
        check_value(f"UILayout.{name}", prop, value)
        self.attributes[name] = value
        if self._real is not None:
            setattr(self._real, name, value)

    def __getattr__(self, name):
        if name in UILAYOUT.properties and name != "rna_type":
            if name in self.attributes:
                return self.attributes[name]
            return getattr(self._real, name) if self._real is not None else UILAYOUT.properties[name].default
        if name in UILAYOUT.functions:
            return self._generic(name)
        raise AttributeError(f"UILayout has no function or property {name!r}")

    def _call(self, name, args, kwargs, check=None):
        """Check and record one call, forward it; returns (call, what the real layout returned)."""
        call = Call(name, bind_arguments(name, args, kwargs))
        if check is not None:
            check(call)
        self.calls.append(call)
        result = getattr(self._real, name)(*args, **kwargs) if self._real is not None else None
        outputs = [p for p in UILAYOUT.functions[name].parameters if p.is_output]
        if len(outputs) == 1 and outputs[0].type == 'POINTER' and outputs[0].fixed_type.identifier == "UILayout":
            call.layout = CheckedLayout(result)
            return call, call.layout
        return call, result

    def _generic(self, name):
        return lambda *args, **kwargs: self._call(name, args, kwargs)[1]

    def prop(self, *args, **kwargs):
        return self._call("prop", args, kwargs, check=_check_prop)[1]

    def prop_enum(self, *args, **kwargs):
        return self._call("prop_enum", args, kwargs, check=_check_prop_enum)[1]

    def operator(self, *args, **kwargs):
        call, real = self._call("operator", args, kwargs, check=_check_operator)
        return CheckedOperatorProperties(call.operator_type, real, call.properties)

    def template_list(self, *args, **kwargs):
        call, result = self._call("template_list", args, kwargs, check=_check_template_list)
        self._draw_list_rows(call)
        return result

    def _draw_list_rows(self, call):
        """Each item of the listed collection through the registered UIList's draw_item."""
        p = call.params
        list_class = getattr(bpy.types, p["listtype_name"])
        stand_in = SimpleNamespace(layout_type='DEFAULT', list_id=p["list_id"], bl_idname=p["listtype_name"])
        for index, item in enumerate(getattr(p["dataptr"], p["propname"])):
            row = CheckedLayout(self._real.column() if self._real is not None else None)
            list_class.draw_item(stand_in, bpy.context, row, p["dataptr"], item, 0, p["active_dataptr"],
                                 p["active_propname"], index)
            call.rows.append(row)


def _check_prop(call):
    _rna_property("UILayout.prop()", call.params["data"], call.params["property"])


def _check_prop_enum(call):
    data, name, value = call.params["data"], call.params["property"], call.params["value"]
    prop = _rna_property("UILayout.prop_enum()", data, name)
    assert prop.type == 'ENUM', f"UILayout.prop_enum(): {data.bl_rna.identifier}.{name} is a {prop.type}"
    items = [item.identifier for item in prop.enum_items]
    assert value in items, f"UILayout.prop_enum(): {value!r} is not an item of {name} {items}"


def _check_operator(call):
    idname = call.params["operator"]
    assert re.fullmatch(r"[a-z0-9_]+\.[a-z0-9_]+", idname), f"UILayout.operator(): bad idname {idname!r}"
    module, name = idname.split(".")
    try:
        call.operator_type = getattr(getattr(bpy.ops, module), name).get_rna_type()
    except KeyError:
        raise AssertionError(f"UILayout.operator(): no operator {idname!r}") from None


def _check_template_list(call):
    p = call.params
    list_class = getattr(bpy.types, p["listtype_name"], None)
    assert isinstance(list_class, type) and issubclass(list_class, bpy.types.UIList), \
        f"template_list(): no registered UIList {p['listtype_name']!r}"
    collection = _rna_property("template_list()", p["dataptr"], p["propname"])
    assert collection.type == 'COLLECTION', f"template_list(): {p['propname']!r} is a {collection.type}"
    active = _rna_property("template_list()", p["active_dataptr"], p["active_propname"])
    assert active.type == 'INT', f"template_list(): {p['active_propname']!r} is a {active.type}"


def walk(layout: CheckedLayout):
    """Every call of ``layout`` and of its sub-layouts and list rows, depth first."""
    for call in layout.calls:
        yield call
        if call.layout is not None:
            yield from walk(call.layout)
        for row in call.rows:
            yield from walk(row)


def calls_of(layout, method):
    return [call for call in walk(layout) if call.method == method]


def summary(layout: CheckedLayout):
    """A comparable picture of what was drawn (RNA structs by their repr)."""
    def plain(value):
        return repr(value) if isinstance(value, bpy.types.bpy_struct) else value

    return [(call.method, sorted((k, plain(v)) for k, v in call.params.items()), sorted(call.properties.items()),
             summary(call.layout) if call.layout is not None else None, [summary(row) for row in call.rows])
            for call in layout.calls] + [sorted(layout.attributes.items())]


# ---------------------------------------------------------------------------------------------
# Drawing a panel
# ---------------------------------------------------------------------------------------------

def _sidebar_override():
    """Context override of the 3D viewport's sidebar (UI) region, where the panels live."""
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    region = next(r for r in area.regions if r.type == 'UI')
    return bpy.context.temp_override(window=window, screen=window.screen, area=area, region=region)


def _flush_c_streams():
    ctypes.CDLL(None).fflush(None)  # Blender's own warnings go through C stdio


def _draw_once(panel_class, method: str, backing: str) -> CheckedLayout:
    with _sidebar_override():
        if backing == "real":
            popup = bpy.context.window_manager.popover_begin__internal(ui_units_x=20)
            layout = CheckedLayout(popup.layout)  # never ended: see the module docstring
        else:
            layout = CheckedLayout()
        getattr(panel_class, method)(SimpleNamespace(layout=layout, bl_idname=panel_class.bl_idname), bpy.context)
    return layout


@pytest.fixture
def draw(empty_scene, capfd):
    """draw(panel_idname, method="draw") -> CheckedLayout of what the panel drew into a real layout.

    The panel is drawn into a checked real layout and into the recorder alone; both records
    must agree, and Blender must print nothing but headless icon noise meanwhile.
    """
    def draw_panel(panel_idname: str, method: str = "draw") -> CheckedLayout:
        panel_class = getattr(bpy.types, panel_idname)
        poll = getattr(panel_class, "poll", None)
        assert poll is None or poll(bpy.context) is True, f"{panel_idname}.poll() is not True"
        _flush_c_streams()
        capfd.readouterr()
        records = {backing: _draw_once(panel_class, method, backing) for backing in BACKINGS}
        _flush_c_streams()
        out, err = capfd.readouterr()
        printed = [line for line in (out + err).splitlines() if line.strip() and not HEADLESS_NOISE.search(line)]
        assert not printed, f"{panel_idname}.{method} made Blender print:\n" + "\n".join(printed)
        assert summary(records["real"]) == summary(records["recorder"])
        return records["real"]

    return draw_panel


def draw_all(draw) -> dict:
    """{panel idname: layout} of every panel's draw, plus (idname, "header") for each header with a checkbox."""
    layouts = {name: draw(name) for name in PANELS}
    layouts.update({(name, "header"): draw(name, "draw_header") for name in HEADERS})
    return layouts


def labels(layout) -> list:
    return [call.text for call in calls_of(layout, "label")]


def operators(layout) -> list:
    return [call.params["operator"] for call in calls_of(layout, "operator")]


def only(calls):
    assert len(calls) == 1, calls
    return calls[0]


# ---------------------------------------------------------------------------------------------
# States
# ---------------------------------------------------------------------------------------------

@pytest.fixture
def group(empty_scene, tmp_path, import_walk_group):
    """N_CLIPS synthetic walks imported with Blender's BVH importer and added to the motion group."""
    objects = import_walk_group(tmp_path, n_performers=N_CLIPS, n_frames=(60, 80), seed=3)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    settings = empty_scene.motion_lds
    settings.inputs = INPUTS
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    return sorted(objects, key=lambda obj: obj.name)


def member_rows(layouts):
    return only(calls_of(layouts["MOTION_LDS_PT_group"], "template_list")).rows


# ---------------------------------------------------------------------------------------------
# Tests
# ---------------------------------------------------------------------------------------------

def test_a_real_layout_is_available_headless(empty_scene):
    with _sidebar_override():
        popup = bpy.context.window_manager.popover_begin__internal(ui_units_x=20)
        assert isinstance(popup.layout, bpy.types.UILayout)
        assert isinstance(popup.layout.row(), bpy.types.UILayout)


def test_the_recorder_rejects_what_blender_would_only_warn_about(empty_scene):
    settings = empty_scene.motion_lds
    layout = CheckedLayout()
    for bad in (lambda: layout.prop(settings, "no_such_property"),
                lambda: layout.prop_enum(settings, "inputs", "no_such_input"),
                lambda: layout.prop_enum(settings, "group_name", "x"),
                lambda: layout.operator("motion_lds.no_such_operator"),
                lambda: layout.label(text="x", icon='NO_SUCH_ICON'),
                lambda: layout.label(text="x", no_such_keyword=1),
                lambda: layout.row(align="yes"),
                lambda: layout.template_list("NO_SUCH_UL_list", "", settings, "members", settings, "active_member"),
                lambda: layout.template_list("MOTION_LDS_UL_members", "", settings, "group_name", settings,
                                             "active_member"),
                lambda: layout.template_list("MOTION_LDS_UL_members", "", settings, "members", settings,
                                             "group_name"),
                lambda: setattr(layout, "no_such_attribute", True),
                lambda: setattr(layout, "active", 1),
                lambda: setattr(layout, "alignment", 'SIDEWAYS'),
                lambda: setattr(layout.operator("motion_lds.select_result"), "no_such_property", 1),
                lambda: setattr(layout.operator("motion_lds.select_result"), "index", "1"),
                lambda: setattr(layout.operator("motion_lds.select_result"), "index", -1)):
        with pytest.raises(AssertionError):
            bad()


def test_panels_and_lists_are_registered_in_the_sidebar(extension):
    for name in PANELS + UI_LISTS:
        assert isinstance(getattr(bpy.types, name, None), type), f"{name} is not registered"
    for name in PANELS:
        panel = getattr(bpy.types, name)
        assert issubclass(panel, bpy.types.Panel)
        assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == ('VIEW_3D', 'UI', "Motion LDS")
    assert set(PARENTS) == set(PANELS) - {"MOTION_LDS_PT_group"}
    for name, parent in PARENTS.items():
        assert getattr(bpy.types, name).bl_parent_id == parent
    for name in UI_LISTS:
        assert issubclass(getattr(bpy.types, name), bpy.types.UIList)


def test_empty_group(draw):
    layouts = draw_all(draw)
    group = layouts["MOTION_LDS_PT_group"]
    assert [c.params["property"] for c in calls_of(group, "prop")] == ["group_name"]
    assert member_rows(layouts) == []
    assert operators(group) == ["motion_lds.group_add_selected", "motion_lds.group_remove", "motion_lds.identify"]
    identify = calls_of(group, "operator")[-1]
    assert identify.params.get("icon") == 'PLAY' and identify.text is None  # the operator's own label

    body = layouts["MOTION_LDS_PT_body_parts"]
    assert body.attributes["active"] is True
    assert operators(body) == ["motion_lds.assign_body_parts", "motion_lds.refresh_blocks"]
    assert only(calls_of(body, "template_list")).rows == []
    header = only(calls_of(layouts["MOTION_LDS_PT_body_parts", "header"], "prop"))
    assert (header.params["property"], header.text) == ("use_blocks", "")

    options = layouts["MOTION_LDS_PT_options"]
    inputs = bpy.context.scene.motion_lds.bl_rna.properties["inputs"].enum_items
    research = ["phase", "principal", "block_pose_distance"]
    assert [c.params["value"] for c in calls_of(options, "prop_enum")] == [
        key for key in inputs.keys() if key not in research] + ["reconstruction", "generation"]
    research_panel = layouts["MOTION_LDS_PT_research"]
    assert [c.params["value"] for c in calls_of(research_panel, "prop_enum")] == research
    assert [c.params["property"] for c in calls_of(research_panel, "prop")] == [
        "ridge_mode", "ridge", "null_candidate"]
    assert [c.params["property"] for c in calls_of(options, "prop")] == [
        "preset", "method", "order_mode", "order", "feedthrough", "stable", "normalize", "exclude_root",
        "references_exclude_clip", "model", "representation", "prior", "alignment", "auto_spacing", "spacing",
        "reduce_keys", "key_tolerance"]
    assert options.attributes == {"use_property_split": True, "use_property_decorate": False}
    order_row = calls_of(options, "row")[0]
    assert order_row.params["heading"] == "Order" and order_row.layout.calls[1].layout.attributes == {"active": False}

    header = only(calls_of(layouts["MOTION_LDS_PT_frame_range", "header"], "prop"))
    assert (header.params["property"], header.text) == ("use_frame_range", "")
    frame_range = layouts["MOTION_LDS_PT_frame_range"]
    assert frame_range.attributes == {"use_property_split": True, "use_property_decorate": False, "active": False}
    assert [(c.params["property"], c.text) for c in calls_of(frame_range, "prop")] == [
        ("frame_start", "Frame Start"), ("frame_end", "End")]
    assert labels(frame_range) == []

    advanced = layouts["MOTION_LDS_PT_advanced"]
    assert [c.params["property"] for c in calls_of(advanced, "prop")] == [
        "band_mode", "band", "horizon_mode", "horizon", "scaling", "unwrap", "reference_pose"]
    assert advanced.attributes == {"use_property_split": True, "use_property_decorate": False}
    assert _value_rows_active(advanced) == {"DTW Band": False, "Horizon": False}  # Auto and Auto

    results = layouts["MOTION_LDS_PT_results"]
    assert [(c.text, c.params.get("icon")) for c in calls_of(results, "label")] == [("No results yet", 'INFO')]
    assert operators(results) == []


def test_the_options_a_preset_sets_are_drawn_as_the_presets(draw):
    settings = bpy.context.scene.motion_lds
    settings.preset = "paper"
    options = draw("MOTION_LDS_PT_options")
    drawn = [c.params["property"] for c in calls_of(options, "prop")]
    assert drawn == ["preset", "method", "references_exclude_clip", "auto_spacing", "spacing", "reduce_keys",
                     "key_tolerance"]
    assert labels(options)[1:5] == ["Order: Hankel (paper preset)", "Feedthrough (D): Off (paper preset)",
                                    "Enforce Stability: Off (paper preset)", "Normalisation: None (paper preset)"]
    assert "DTW Alignment: Closed Ends (paper preset)" in labels(options)


def _value_rows_active(layout) -> dict:
    """{row heading: whether the value beside the row's choice is active (not greyed out)}."""
    return {row.params["heading"]: row.layout.calls[1].layout.attributes["active"]
            for row in calls_of(layout, "row") if row.params.get("heading")}


@pytest.mark.parametrize("band_mode", ["auto", "none", "value"])
@pytest.mark.parametrize("horizon_mode", ["auto", "value"])
def test_advanced_settings_in_every_state(draw, group, band_mode, horizon_mode):
    settings = bpy.context.scene.motion_lds
    settings.band_mode, settings.band = band_mode, 12
    settings.horizon_mode, settings.horizon = horizon_mode, 5
    advanced = draw("MOTION_LDS_PT_advanced")
    assert _value_rows_active(advanced) == {"DTW Band": band_mode == "value", "Horizon": horizon_mode == "value"}
    band, radius, auto, horizon, scaling, unwrap, reference_pose = calls_of(advanced, "prop")
    assert (band.params["property"], band.text, radius.text, auto.text, horizon.text) == (
        "band_mode", "", "", "", "")
    assert (scaling.params["property"], unwrap.params["property"], reference_pose.params["property"]) == (
        "scaling", "unwrap", "reference_pose")
    assert all(call.params["data"] == settings for call in (band, radius, auto, horizon, scaling, unwrap,
                                                            reference_pose))


def test_frame_range_in_every_state(draw, group):
    scene = bpy.context.scene
    settings = scene.motion_lds
    shortest = min(group, key=lambda obj: obj.animation_data.action.frame_range[1])
    clip_end = int(shortest.animation_data.action.frame_range[1])
    scene.frame_start, scene.frame_end = 1, clip_end
    assert draw("MOTION_LDS_PT_frame_range").attributes["active"] is False

    settings.use_frame_range = True
    assert (settings.frame_start, settings.frame_end) == (1, clip_end)  # from the scene
    within = draw("MOTION_LDS_PT_frame_range")
    assert within.attributes["active"] is True and labels(within) == []
    header = only(calls_of(draw("MOTION_LDS_PT_frame_range", "draw_header"), "prop"))
    assert header.params["data"] == settings and header.params["property"] == "use_frame_range"

    settings.frame_end = clip_end + 1
    outside = draw("MOTION_LDS_PT_frame_range")
    assert [(c.text, c.params.get("icon")) for c in calls_of(outside, "label")] == [
        (f"Not within '{shortest.name}' (1-{clip_end})", 'ERROR')]
    with pytest.raises(RuntimeError, match=f"clip '{shortest.name}': frame range 1..{clip_end + 1} is not within"):
        bpy.ops.motion_lds.identify()

    settings.use_frame_range = False  # a range outside the clips is kept but not used, and not flagged
    assert labels(draw("MOTION_LDS_PT_frame_range")) == []
    draw_all(draw)


def test_operator_polls_and_their_messages_on_an_empty_group(empty_scene):
    assert bpy.ops.motion_lds.identify.poll() is False
    with pytest.raises(RuntimeError, match="Add the armatures of the clips to the motion group first"):
        bpy.ops.motion_lds.identify()
    assert bpy.ops.motion_lds.group_remove.poll() is False
    with pytest.raises(RuntimeError, match="The motion group has no active clip"):
        bpy.ops.motion_lds.group_remove()
    assert bpy.ops.motion_lds.assign_body_parts.poll() is False
    assert bpy.ops.motion_lds.clear_results.poll() is False
    assert bpy.ops.motion_lds.group_add_selected.poll() is False  # nothing selected
    with pytest.raises(RuntimeError, match="Select one or more armatures"):
        bpy.ops.motion_lds.group_add_selected()


def test_group_with_clips(draw, group, action_io):
    assert bpy.ops.motion_lds.identify.poll() is True
    assert bpy.ops.motion_lds.group_remove.poll() is True
    assert bpy.ops.motion_lds.assign_body_parts.poll() is True
    layouts = draw_all(draw)
    rows = member_rows(layouts)
    assert len(rows) == N_CLIPS
    for obj, row in zip(group, rows):
        action = obj.animation_data.action
        start, end = (int(v) for v in action.frame_range)
        n_channels = action_io.read_motion(obj).n_channels
        assert [(c.text, c.params.get("icon")) for c in calls_of(row, "label")] == [
            (obj.name, 'ARMATURE_DATA'), (action.name, 'ACTION'), (f"{start}-{end}  {n_channels} ch", None)]
    assert labels(layouts["MOTION_LDS_PT_results"]) == ["No results yet"]

    bpy.context.scene.motion_lds.inputs = set()
    assert bpy.ops.motion_lds.identify.poll() is False
    with pytest.raises(RuntimeError, match="Choose at least one input kind"):
        bpy.ops.motion_lds.identify()


def test_clips_without_action_or_object(draw, group):
    group[0].animation_data_clear()
    group[1].animation_data.action = None
    bpy.data.objects.remove(group[2])
    settings = bpy.context.scene.motion_lds
    assert settings.members[2].object is None
    rows = member_rows(draw_all(draw))
    for obj, row in zip(group[:2], rows):
        assert [(c.text, c.params.get("icon")) for c in calls_of(row, "label")] == [
            (obj.name, 'ARMATURE_DATA'), ("no action", 'ERROR')]
    assert [(c.text, c.params.get("icon")) for c in calls_of(rows[2], "label")] == [("(missing object)", 'ERROR')]
    assert bpy.ops.motion_lds.identify.poll() is True  # gather_group names the clip without action


def test_body_parts_assigned(draw, group):
    assert bpy.ops.motion_lds.assign_body_parts() == {'FINISHED'}
    settings = bpy.context.scene.motion_lds
    body = draw("MOTION_LDS_PT_body_parts")
    rows = only(calls_of(body, "template_list")).rows
    assert [block.name for block in settings.blocks] == [c.text for row in rows for c in calls_of(row, "label")]
    assert BODY_PARTS <= {block.name for block in settings.blocks}
    for block, row in zip(settings.blocks, rows):
        checkbox = only(calls_of(row, "prop"))
        assert checkbox.params["data"] == block and (checkbox.params["property"], checkbox.text) == ("use", "")
        assert only(calls_of(row, "label")).params["icon"] == 'GROUP_BONE'
    settings.use_blocks = False
    assert draw("MOTION_LDS_PT_body_parts").attributes["active"] is False


def _result_buttons(layout):
    return [c for c in calls_of(layout, "operator") if c.params["operator"] == "motion_lds.select_result"]


def test_results_table(draw, group):
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    settings = bpy.context.scene.motion_lds
    kinds = list(dict.fromkeys(row.kind for row in settings.results))
    assert set(kinds) == INPUTS and len(settings.results) == N_CLIPS * len(INPUTS)
    bpy.context.view_layer.objects.active = settings.results[1].object

    results = draw("MOTION_LDS_PT_results")
    grid = only(calls_of(results, "grid_flow"))
    assert grid.params["columns"] == len(kinds) + 1
    assert labels(grid.layout)[:len(kinds) + 1] == ["Clip", *(kind.replace("_", " ") for kind in kinds)]
    buttons = _result_buttons(results)
    assert len(buttons) == N_CLIPS * len(INPUTS)
    for index, (button, row) in enumerate(zip(buttons, settings.results)):
        assert button.properties == {"index": index}
        assert button.text == (f"{row.rotation_rmse_deg:.2f} / {row.geodesic_rmse_deg:.2f} n{row.order}"
                               + ("" if row.stable else " !"))
        assert button.params["depress"] is (index == 1)
    assert labels(results)[:2] == [f"Medoid: {settings.medoid}", f"Run on {settings.results_scope}"]
    assert settings.results_scope == "whole clips, full DTW (auto), horizon auto"
    assert operators(results)[-1] == "motion_lds.clear_results"
    assert bpy.ops.motion_lds.clear_results.poll() is True


def test_results_table_shows_generation_beside_the_baselines(draw, group):
    settings = bpy.context.scene.motion_lds
    settings.evaluate = {"reconstruction", "generation"}
    settings.order_mode, settings.order = "value", 2
    try:
        assert bpy.ops.motion_lds.identify() == {'FINISHED'}
        assert {row.evaluation for row in settings.results} == {"reconstruction", "generation"}
        assert len(settings.results) == 2 * N_CLIPS * len(INPUTS)
        generated = [row for row in settings.results if row.evaluation == "generation"]
        assert all(row.object.name.startswith(f"{row.clip} generated {row.kind}") for row in generated)
        options = [c.params["property"] for c in calls_of(draw("MOTION_LDS_PT_options"), "prop")]
        assert options[options.index("prior") + 1:][:2] == ["warm_frames", "performer_offset"]
        results = draw("MOTION_LDS_PT_results")
        assert len(calls_of(results, "grid_flow")) == 2
        texts = labels(results)
        assert any(t.startswith("Reconstruction (in-sample)") for t in texts)
        assert any(t.startswith("Generation (held-out performer)") for t in texts)
        assert "mean pose" in settings.baselines and "warped average" in settings.baselines
        assert len(_result_buttons(results)) == len(settings.results)
    finally:
        settings.evaluate = {"reconstruction"}
        settings.order_mode = "auto"


def test_results_whose_objects_or_rows_are_gone(draw, group):
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    settings = bpy.context.scene.motion_lds
    bpy.data.objects.remove(settings.results[1].object)
    assert settings.results[1].object is None
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="That result no longer exists"):
        bpy.ops.motion_lds.select_result(index=1)
    missing = (settings.results[2].clip, settings.results[2].kind)
    settings.results.remove(2)

    results = draw("MOTION_LDS_PT_results")
    buttons = _result_buttons(results)
    assert len(buttons) == N_CLIPS * len(INPUTS) - 1
    assert [b.properties["index"] for b in buttons] == list(range(len(settings.results)))
    assert not any(b.params["depress"] for b in buttons)
    grid = only(calls_of(results, "grid_flow")).layout
    cells = [c.text if c.method == "label" else c.params["operator"] for c in grid.calls]
    assert cells.count("-") == 1
    clips = list(dict.fromkeys(row.clip for row in settings.results))
    kinds = list(dict.fromkeys(row.kind for row in settings.results))
    position = (1 + len(kinds)) * (1 + clips.index(missing[0])) + 1 + kinds.index(missing[1])
    assert cells[position] == "-"
    draw_all(draw)  # and every other panel still draws


def test_disable_and_enable_twice_keeps_the_scene_settings(extension, draw, group, capfd):
    scene = bpy.context.scene
    scene.motion_lds.group_name = "Kept"
    scene.motion_lds.inputs = {"sine"}
    try:
        for _ in range(2):
            capfd.readouterr()
            assert bpy.ops.preferences.addon_disable(module=extension.module) == {'FINISHED'}
            assert extension.module not in bpy.context.preferences.addons
            assert not hasattr(bpy.types.Scene, "motion_lds")
            assert not any(hasattr(bpy.types, name) for name in PANELS + UI_LISTS)
            with pytest.raises(KeyError):
                bpy.ops.motion_lds.identify.get_rna_type()
            # The values stay in the scene as ID properties no class describes: user-visible ones on
            # 4.x (scene["motion_lds"]), "system" ones on 5.0+, which scene[...] no longer reaches.
            if bpy.app.version < (5, 0, 0):
                assert scene["motion_lds"]["group_name"] == "Kept"
            else:
                assert "motion_lds" not in scene.keys()
                assert scene.bl_system_properties_get()["motion_lds"]["group_name"] == "Kept"

            assert bpy.ops.preferences.addon_enable(module=extension.module) == {'FINISHED'}
            _flush_c_streams()
            out, err = capfd.readouterr()
            assert "Traceback" not in out + err and "Error" not in out + err, out + err
            assert extension.module in bpy.context.preferences.addons
            assert hasattr(bpy.types.Scene, "motion_lds")
            assert all(isinstance(getattr(bpy.types, name, None), type) for name in PANELS + UI_LISTS)
            settings = scene.motion_lds
            assert (settings.group_name, settings.inputs) == ("Kept", {"sine"})
            assert [member.object for member in settings.members] == group
            assert bpy.ops.motion_lds.identify.poll() is True
            assert len(member_rows(draw_all(draw))) == N_CLIPS
    finally:
        if extension.module not in bpy.context.preferences.addons:
            bpy.ops.preferences.addon_enable(module=extension.module)
