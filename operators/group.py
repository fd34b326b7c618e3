"""Operators that edit the motion group and its body-part bone collections."""

import bpy

from ..core import blocks as body_parts
from .action_io import OWNER_PROPERTY as OWNER_KEY
from .action_io import skeleton_from_armature


def _settings(context):
    return context.scene.motion_lds


def group_objects(settings):
    """The armature objects of the group, in list order (empty slots skipped)."""
    return [member.object for member in settings.members if member.object is not None]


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


def assign_body_part_collections(obj):
    """Create the body-part bone collections of armature object ``obj`` that are missing.

    Existing collections of those names are kept as the user left them. Returns the
    names of the collections created.
    """
    armature = obj.data
    skeleton = skeleton_from_armature(obj)
    partition = body_parts.assign_blocks(skeleton.bone_names, skeleton.parents)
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
        created = 0
        seen = set()
        for obj in group_objects(settings):
            if obj.data not in seen:  # duplicates may share one armature
                seen.add(obj.data)
                created += len(assign_body_part_collections(obj))
        refresh_block_list(settings)
        for block in settings.blocks:
            if block.name in body_parts.BLOCK_NAMES:
                block.use = True
        self.report({'INFO'}, f"Created {created} bone collection(s)" if created
                    else "Every armature already has its body-part collections")
        return {'FINISHED'}


class MOTION_LDS_OT_refresh_blocks(bpy.types.Operator):
    """Re-read the bone collections offered as body-part blocks"""

    bl_idname = "motion_lds.refresh_blocks"
    bl_label = "Refresh Body Parts"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        refresh_block_list(_settings(context))
        return {'FINISHED'}


classes = (MOTION_LDS_OT_group_add_selected, MOTION_LDS_OT_group_remove,
           MOTION_LDS_OT_assign_body_parts, MOTION_LDS_OT_refresh_blocks)
register, unregister = bpy.utils.register_classes_factory(classes)
