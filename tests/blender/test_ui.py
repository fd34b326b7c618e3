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
import importlib
import re
from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

import bpy

PANELS = ("MOTION_LDS_PT_group", "MOTION_LDS_PT_body_parts", "MOTION_LDS_PT_options", "MOTION_LDS_PT_results")
UI_LISTS = ("MOTION_LDS_UL_members", "MOTION_LDS_UL_blocks")
CHILD_PANELS = PANELS[1:]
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
        return CheckedOperatorProperties(call.params["rna_type"], real, call.properties)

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
        call.params["rna_type"] = getattr(getattr(bpy.ops, module), name).get_rna_type()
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
