"""Generate: drive a clip's model with a new input and write the result as a new armature beside the results.

The generated clip is a new action on a copy of the clip's armature, tagged with the results'
owner tag (:mod:`adapters.bridge`), so Clear Results removes it and generating the same thing
again replaces only that object and its action. The original armatures and actions are never
touched.
"""

import bpy

from ..adapters import action_io, bridge
from ..adapters.action_io import GENERATED_FROM_PROPERTY, GENERATED_PROPERTY, write_action
from ..adapters.action_io import OWNER_PROPERTY as OWNER_KEY
from ..core import generate as core_generate
from ..core import locomotion as core_locomotion
from ..props.generate_properties import GenerateOptions
from . import models_io
from .reporting import report_failure

OUTSIDE_PROPERTY = "motion_lds_outside_envelope"  # on generated objects kept outside their envelope: why


def driving_input(options, source, own_input, motions):
    """The :class:`core.generate.DrivingInput` the operator's mode and parameters ask for."""
    mode = options.mode
    if mode == "transfer":
        return core_generate.transfer(source, motions, options.transfer_clip)
    if mode == "reference":
        return core_generate.reference(source, motions, options.reference, options.frames)
    if mode in core_generate.SHAPES:
        return core_generate.periodic_shape(source, motions, mode, period=options.period or None,  # 0: its own cycle
                                            cycles=options.cycles, amplitude=options.amplitude)
    if mode == "scale":
        return core_generate.scaled(source, motions, options.factor, own_input=own_input)
    if mode == "time":
        return core_generate.retimed(source, motions, options.factor, own_input=own_input)
    return core_generate.extended(source, motions, options.extend_cycles, own_input=own_input)


def write_generated(context, gathered, motion, *, owner: str, spacing=None, key_tolerance_deg=None):
    """A new armature (a copy of the source clip's) with ``motion`` as its action, beside the results.

    An object generated before with the same name under ``owner`` is replaced (with its action).
    Generated objects stand in a column right of the clips' columns, one row each. With
    ``key_tolerance_deg`` [deg] the action keeps only the keys that draw it within that rotation
    (:func:`action_io.write_action`).
    """
    source = gathered.objects[[m.name for m in gathered.motions].index(motion.metadata["generated_from"])]
    name = f"{motion.name} (generated)"
    _remove_previous(owner, name)
    collection = _results_collection(context, owner)
    column_step, row_step = bridge._grid_steps(gathered, spacing)
    row = sum(1 for obj in collection.objects if GENERATED_PROPERTY in obj)
    obj = bridge._duplicate(source, name, collection, owner)
    obj[GENERATED_PROPERTY] = motion.metadata["mode"]
    if "outside_envelope" in motion.metadata:
        obj[OUTSIDE_PROPERTY] = motion.metadata["outside_envelope"]
    obj[GENERATED_FROM_PROPERTY] = motion.metadata["generated_from"]
    obj.matrix_world = bridge._offset(len(gathered.objects), row, column_step, row_step) @ source.matrix_world
    write_action(obj, motion, action_name=f"{name} (Motion LDS)", tag=owner, key_tolerance_deg=key_tolerance_deg)
    return obj


def _remove_previous(owner: str, name: str) -> None:
    for datablock in list(bridge.owned_ids(owner)):
        if isinstance(datablock, bpy.types.Object) and datablock.name == name and GENERATED_PROPERTY in datablock:
            action = datablock.animation_data.action if datablock.animation_data else None
            bpy.data.objects.remove(datablock)
            if action is not None and action.get(OWNER_KEY) == owner and action.users == 0:
                bpy.data.actions.remove(action)


def _results_collection(context, owner: str):
    for collection in bpy.data.collections:
        if collection.get(OWNER_KEY) == owner:
            return collection
    collection = bpy.data.collections.new(f"Motion LDS: {context.scene.motion_lds.group_name}")
    collection[OWNER_KEY] = owner
    context.scene.collection.children.link(collection)
    return collection


class MOTION_LDS_OT_generate(GenerateOptions, bpy.types.Operator):
    """Drive a clip's model with a new input and add the generated clip as a new armature beside the results"""

    bl_idname = "motion_lds.generate"
    bl_label = "Generate"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        try:
            obj, measured = self._generate(context)
        except Exception as error:  # noqa: BLE001  (reported; see report_failure)
            return report_failure(self.report, error)
        action = obj.animation_data.action
        frames = action.frame_range
        outside = obj.get(OUTSIDE_PROPERTY)
        keys = action_io.key_report(action)
        skate = (f"; foot skate {measured['foot_skate']:.2f} leg lengths/s, source "
                 f"{measured['source_foot_skate']:.2f}" if measured else "")
        skate += "" if keys is None else f"; {keys.describe()}"
        if outside:  # kept by Allow Outside Envelope: never reported as a clean success
            self.report({'WARNING'}, f"Generated '{obj.name}' outside the envelope{skate}: {outside}")
        else:
            self.report({'INFO'}, f"Generated '{obj.name}' ({frames[1] - frames[0] + 1:.0f} frames{skate})")
        return {'FINISHED'}

    def _generate(self, context):
        owner = models_io.owner(context)
        source, own_input = models_io.find(owner, self.clip, self.kind, self.evaluation)
        gathered = bridge.gather_group(context.scene.motion_lds)
        if source.clip not in [m.name for m in gathered.motions]:
            raise ValueError(f"Clip '{source.clip}' is not in the motion group")
        motion = core_generate.generate(source, driving_input(self, source, own_input, gathered.motions),
                                        gathered.motions, allow_outside_envelope=self.allow_outside_envelope,
                                        keep_feet_planted=self.keep_feet_planted)
        bridge.check_still_there(gathered)
        settings = context.scene.motion_lds
        measured = core_locomotion.beside_source(motion, core_generate.source_clip(source, gathered.motions))
        return write_generated(context, gathered, motion, owner=owner,
                               spacing=None if settings.auto_spacing else settings.spacing,
                               key_tolerance_deg=bridge.key_tolerance(settings)), measured


classes = (MOTION_LDS_OT_generate,)
register, unregister = bpy.utils.register_classes_factory(classes)
