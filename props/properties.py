"""Scene settings of Motion LDS: the motion group, identification options and the results table."""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..core.choices import KEY_TOLERANCE_DEG
from ..core.options import BY_NAME, OPTIONS, PRESET_TEXT

# Every option of core.options.OPTIONS is a property of MotionLDSSettings, but for the blocks (the bone
# collections below) and max_order (the extension's preference).
PANEL_OPTIONS = tuple(option for option in OPTIONS if option.name not in ("blocks", "max_order"))
VALUE = "value"  # the mode of a number option whose number property holds the value
INPUT_ITEMS = tuple((choice.name, choice.label, choice.help) for choice in BY_NAME["inputs"].choices)


def mode_property(option) -> str | None:
    """The enum property choosing between a number option's named choices and its number (else None)."""
    return f"{option.name}_mode" if option.kind in ("int", "number") and option.choices else None


def _items(option) -> tuple:
    return tuple((choice.name, choice.label + (" (research)" if choice.research else ""), choice.help)
                 for choice in option.choices)


def _option_properties() -> dict:
    """{property name: bpy property} of every panel option, bounds and choices from the table."""
    made = {}
    for option in PANEL_OPTIONS:
        common = {"name": option.label, "description": option.help[0].upper() + option.help[1:]}
        if option.kind == "enum":
            made[option.name] = EnumProperty(items=_items(option), default=option.default, **common)
        elif option.kind == "set":
            made[option.name] = EnumProperty(items=_items(option), options={'ENUM_FLAG'}, default=set(option.default),
                                             **common)
        elif option.kind == "bool":
            made[option.name] = BoolProperty(default=option.default, **common)
        else:
            bounds = {"min": option.minimum, **({} if option.maximum is None else {"max": option.maximum})}
            kind = IntProperty if option.kind == "int" else FloatProperty
            if mode_property(option):
                items = _items(option) + ((VALUE, "Value", f"The {option.label} set beside"),)
                default = option.default if isinstance(option.default, str) else VALUE
                made[mode_property(option)] = EnumProperty(items=items, default=default, **common)
                made[option.name] = kind(default=option.panel_value, **bounds, **common)
            else:
                made[option.name] = kind(default=option.default, **bounds, **common)
    return made


def option_values(settings) -> dict:
    """{option name: value} of every panel option, as :class:`core.experiment.Settings` takes them."""
    values = {}
    for option in PANEL_OPTIONS:
        value = getattr(settings, option.name)
        if option.kind == "set":  # in the table's order
            value = tuple(name for name in option.names if name in value)
        elif mode_property(option):
            mode = getattr(settings, mode_property(option))
            if mode != VALUE:
                value = option.settings_values[option.names.index(mode)]
        values[option.name] = value
    return values


def store_option(settings, name: str, value) -> None:
    """Set option ``name`` of the panel to ``value`` (a valid Settings value), the inverse of :func:`option_values`."""
    option = BY_NAME[name]
    if option.kind == "set":
        setattr(settings, name, set(value))
    elif mode_property(option):
        named = {choice.setting: choice.name for choice in option.choices}
        is_named = value is None or isinstance(value, str)
        setattr(settings, mode_property(option), named[value] if is_named else VALUE)
        if not is_named:
            setattr(settings, name, value)
    else:
        setattr(settings, name, value)


def _frame_range_from_scene(settings, _context):
    """Switching the range on while it was never set starts from the scene's frame range
    (as Blender's own preview range does), so a range the user chose is kept."""
    if settings.use_frame_range and settings.frame_start == settings.frame_end == 0:
        scene = settings.id_data
        settings.frame_start, settings.frame_end = scene.frame_start, scene.frame_end


def _end_not_before_start(settings, _context):
    if settings.frame_end < settings.frame_start:
        settings.frame_end = settings.frame_start


def _start_not_after_end(settings, _context):
    if settings.frame_start > settings.frame_end:
        settings.frame_start = settings.frame_end


def _is_armature(_settings, obj):
    return obj.type == 'ARMATURE'


class MotionLDSMember(bpy.types.PropertyGroup):
    """One clip of the motion group: an armature object with an action."""

    object: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature,
                            description="Armature whose action is a clip of the group")
    # What the list row shows, stored when the member is added (drawing must not read actions)
    action_name: StringProperty(name="Action", description="Action of the armature when it was added")
    frame_start: IntProperty(name="First Frame")
    frame_end: IntProperty(name="Last Frame")
    n_channels: IntProperty(name="Channels", description="Channels the clip gives (0: it cannot be read)")


class MotionLDSBlock(bpy.types.PropertyGroup):
    """A bone collection offered as a body-part block (name is the collection's name)."""

    use: BoolProperty(name="Use", default=True, description="Identify this body part as its own block")


class MotionLDSResult(bpy.types.PropertyGroup):
    """One cell of the results table: a clip reconstructed with one input kind."""

    clip: StringProperty(name="Clip")
    kind: StringProperty(name="Input")
    evaluation: StringProperty(name="Evaluation", description="reconstruction (in-sample) or generation (held out)")
    rotation_rmse_deg: FloatProperty(name="Rotation RMSE", unit='NONE', precision=3,
                                     description="Mean over frames of the per-frame rotation RMSE [deg]")
    geodesic_rmse_deg: FloatProperty(name="Geodesic RMSE", unit='NONE', precision=3,
                                     description="Mean over frames of the RMS over bones of the angle between "
                                                 "original and reconstructed rotations [deg]; the same for "
                                                 "every Euler branch")
    order: IntProperty(name="Order", description="Total number of states of the recombined model")
    modelled: BoolProperty(name="Modelled", default=True,
                           description="False when the order validation chose no model for every body part: "
                                       "the result is the prior and the performer offset alone")
    stable: BoolProperty(name="Stable")
    object: PointerProperty(name="Result", type=bpy.types.Object)
    original: PointerProperty(name="Original", type=bpy.types.Object,
                              description="The copy of the clip shown above its reconstructions")


class MotionLDSSettings(bpy.types.PropertyGroup):
    """Everything the panel edits, stored on the scene (scene.motion_lds)."""

    group_name: StringProperty(name="Group", default="Motion Group",
                               description="Name of the motion group; results are collected under it")
    members: CollectionProperty(type=MotionLDSMember)
    active_member: IntProperty(name="Active Clip", default=0)
    blocks: CollectionProperty(type=MotionLDSBlock)
    active_block: IntProperty(name="Active Body Part", default=0)
    use_blocks: BoolProperty(name="Body-Part Blocks", default=True,
                             description="One model per chosen bone collection (off: one model for the whole body)")
    preset: EnumProperty(name="Preset", default="default", items=tuple(
        (name, label, text + ("" if name == "default" else "; the options it sets are drawn as the preset's"))
        for name, (label, text) in PRESET_TEXT.items()))
    use_frame_range: BoolProperty(name="Use Frame Range", default=False, update=_frame_range_from_scene,
                                  description="Identify only the scene frames Start to End of every clip (the "
                                              "first time: the scene's frame range); the range must lie within "
                                              "every clip's frames")
    frame_start: IntProperty(name="Start", default=0, min=0, update=_end_not_before_start,
                             description="First scene frame of every clip that is identified [frames]")
    frame_end: IntProperty(name="End", default=0, min=0, update=_start_not_after_end,
                           description="Last scene frame of every clip that is identified (inclusive) [frames]")
    auto_spacing: BoolProperty(name="Automatic Spacing", default=True,
                               description="Space the result rows and columns by the armatures' size")
    spacing: FloatProperty(name="Spacing", default=2.0, min=0.0, subtype='DISTANCE',
                           description="Distance between result columns (clips) and rows (inputs)")
    # How results are keyed: each drawn within a rotation tolerance by a few linear keys, so a
    # result adds less to the .blend than its original action does.
    reduce_keys: BoolProperty(name="Reduce Keys", default=True,
                              description="Write results and generated clips with only the keys that draw every "
                                          "frame within Key Tolerance (a fraction of the .blend file's size); off: "
                                          "a key on every frame")
    key_tolerance: FloatProperty(name="Key Tolerance", default=KEY_TOLERANCE_DEG, min=0.001, max=45.0,
                                 soft_max=2.0, precision=3, step=1,
                                 description="Largest change key reduction may make to a rotation curve [deg]; "
                                             "locations within the distance this angle moves the end of a leg. "
                                             "Identify reports the change it made to the rotation RMSE")
    results: CollectionProperty(type=MotionLDSResult)
    results_owner: StringProperty(name="Results Tag", options={'HIDDEN'},
                                  description="Tag of the datablocks the last run created (scene/group)")
    medoid: StringProperty(name="Medoid", description="Clip chosen as the group's DTW medoid")
    results_scope: StringProperty(name="Scope",
                                  description="Frames, DTW band and horizon of the last run's results")
    sheet_path: StringProperty(name="Sheet", subtype='FILE_PATH', default="//motion_lds_sheet.png",
                               description="PNG file of the comparison sheet (// is the .blend file's folder)")
    sheet_every: IntProperty(name="Every", default=30, min=1, soft_max=240,
                             description="Frames between the poses of the comparison sheet [frames]")
    baselines: StringProperty(name="Baselines",
                              description="Mean rotation RMSE [deg] of the no-model baselines of the last generation")


MotionLDSSettings.__annotations__.update(_option_properties())  # read by register_class
classes = (MotionLDSMember, MotionLDSBlock, MotionLDSResult, MotionLDSSettings)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.motion_lds = PointerProperty(type=MotionLDSSettings)


def unregister():
    del bpy.types.Scene.motion_lds
    _unregister_classes()
