"""Operators that edit the motion group and its body-part bone collections."""

import bpy

from ..adapters.action_io import OWNER_PROPERTY as OWNER_KEY
from ..adapters.action_io import channel_count, skeleton_from_armature
from ..core import blocks as body_parts


def _settings(context):
    return context.scene.motion_lds


def group_objects(settings):
    """The armature objects of the group, in list order (empty slots skipped)."""
    return [member.object for member in settings.members if member.object is not None]


def describe_member(member) -> None:
    """Store what the clip list shows of a member (action, frame range, channels), so that
    drawing the list reads no F-Curves; called when members are added or refreshed."""
    obj = member.object
    action = obj.animation_data.action if obj is not None and obj.animation_data else None
    if action is None:
        member.action_name, member.frame_start, member.frame_end, member.n_channels = "", 0, 0, 0
        return
    start, end = action.frame_range
    member.action_name, member.frame_start, member.frame_end = action.name, int(start), int(end)
    member.n_channels = channel_count(obj)


def refresh_block_list(settings):
    """Offer the bone collections of the group's first armature as blocks, keeping each 'use' flag."""
    objects = group_objects(settings)
    names = [c.name for c in objects[0].data.collections_all] if objects else []
    previous = {block.name: block.use for block in settings.blocks}
    settings.blocks.clear()
    for name in names:
        block = settings.blocks.add()
        block.name = name
        block.use = previous.get(name, name in body_parts.BLOCK_NAMES)
    settings.active_block = min(settings.active_block, max(len(names) - 1, 0))


class MOTION_LDS_OT_group_add_selected(bpy.types.Operator):
    """Add the selected armatures to the motion group"""

    bl_idname = "motion_lds.group_add_selected"
    bl_label = "Add Selected"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if not any(obj.type == 'ARMATURE' for obj in context.selected_objects):
            cls.poll_message_set("Select one or more armatures (one per clip)")
            return False
        return True

    def execute(self, context):
        settings = _settings(context)
        present = set(group_objects(settings))
        added = 0
        for obj in sorted(context.selected_objects, key=lambda o: o.name):
            # results of a run are not clips: the next run would delete what it reads
            if obj.type == 'ARMATURE' and obj not in present and OWNER_KEY not in obj:
                member = settings.members.add()
                member.object, member.name = obj, obj.name  # the name lets the list filter and sort
                describe_member(member)
                added += 1
        if not added:
            self.report({'INFO'}, "The selected armatures are already in the group")
            return {'CANCELLED'}
        settings.active_member = len(settings.members) - 1
        refresh_block_list(settings)
        return {'FINISHED'}


class MOTION_LDS_OT_group_remove(bpy.types.Operator):
    """Remove the active clip from the motion group (the armature itself is kept)"""

    bl_idname = "motion_lds.group_remove"
    bl_label = "Remove Clip"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        settings = _settings(context)
        if not 0 <= settings.active_member < len(settings.members):
            cls.poll_message_set("The motion group has no active clip")
            return False
        return True

    def execute(self, context):
        settings = _settings(context)
        settings.members.remove(settings.active_member)
        settings.active_member = max(0, min(settings.active_member, len(settings.members) - 1))
        refresh_block_list(settings)
        return {'FINISHED'}


def body_part_partition(obj) -> dict[str, tuple[str, ...]]:
    """{block: bone names} of armature object ``obj`` by :func:`core.blocks.assign_blocks_for`,
    the same partition an automatic identification run uses.

    Raises ValueError naming the armature when neither its bone names nor its rest pose
    show an arm or a leg.
    """
    skeleton = skeleton_from_armature(obj)
    partition = body_parts.assign_blocks_for(skeleton)
    if skeleton.n_bones > 1 and not body_parts.limbs_found(partition):
        shown = ", ".join(skeleton.bone_names[:6]) + (", ..." if skeleton.n_bones > 6 else "")
        raise ValueError(f"Armature '{obj.name}': no arm or leg recognised in its bone names ({shown}) "
                         "or its rest pose; create the body-part bone collections by hand")
    return partition


def assign_body_part_collections(obj, partition) -> list[str]:
    """Create the bone collections of ``partition`` that armature object ``obj`` lacks.

    Existing collections of those names are kept as the user left them. Returns the
    names of the collections created.
    """
    armature = obj.data
    created = []
    for block_name, bone_names in partition.items():
        if not bone_names or block_name in armature.collections_all:
            continue
        collection = armature.collections.new(block_name)
        for bone_name in bone_names:
            collection.assign(armature.bones[bone_name])
        created.append(block_name)
    return created


class MOTION_LDS_OT_assign_body_parts(bpy.types.Operator):
    """Create the bone collections Torso, Left/Right Arm and Left/Right Leg on every armature
    of the group where they are missing (existing collections are kept)"""

    bl_idname = "motion_lds.assign_body_parts"
    bl_label = "Assign Body Parts"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if not group_objects(_settings(context)):
            cls.poll_message_set("Add the group's armatures first")
            return False
        return True

    def execute(self, context):
        settings = _settings(context)
        armatures = {}
        for obj in group_objects(settings):
            armatures.setdefault(obj.data, obj)  # duplicates may share one armature
        try:  # every partition first, so an unknown rig leaves every armature as it was
            partitions = [(obj, body_part_partition(obj)) for obj in armatures.values()]
        except ValueError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        created = sum(len(assign_body_part_collections(obj, partition)) for obj, partition in partitions)
        refresh_block_list(settings)
        for block in settings.blocks:
            if block.name in body_parts.BLOCK_NAMES:
                block.use = True
        self.report({'INFO'}, f"Created {created} bone collection(s)" if created
                    else "Every armature already has its body-part collections")
        return {'FINISHED'}


class MOTION_LDS_OT_refresh_blocks(bpy.types.Operator):
    """Re-read the bone collections offered as body-part blocks, and each clip's action, frames and channels"""

    bl_idname = "motion_lds.refresh_blocks"
    bl_label = "Refresh"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        settings = _settings(context)
        for member in settings.members:
            describe_member(member)
        refresh_block_list(settings)
        return {'FINISHED'}


classes = (MOTION_LDS_OT_group_add_selected, MOTION_LDS_OT_group_remove,
           MOTION_LDS_OT_assign_body_parts, MOTION_LDS_OT_refresh_blocks)
register, unregister = bpy.utils.register_classes_factory(classes)
