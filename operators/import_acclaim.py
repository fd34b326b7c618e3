"""File > Import > Acclaim (.asf/.amc): an ASF skeleton as an armature, each AMC motion as an action.

The parsing and all the maths are in ``core.acclaim``; this module builds the armature
in edit mode and hands the pose channels to ``action_io.write_action``.

Conventions (see ``core.acclaim.armature_rest`` and ``to_motion``)
-----------------------------------------------------------------
* Armature ``<asf name>``: bone ``root`` (head at the root position, a short tail up
  its orientation's Y axis) and one bone per ASF bone, head = bone start, tail = bone
  end, roll such that the rest frame is the ASF ``axis`` frame with relabelled axes
  (Y = the axis nearest the bone direction).
* Scale: with *Metres* (default) one ASF length unit is ``1 / length`` inch (HDM05 and
  CMU: 5.644 cm), times *Scale*; without it, ASF units times *Scale*.
* Axes: like the BVH importer (forward -Z, up Y by default): the ASF's Y-up frame is
  turned into Blender's Z-up one and baked into the rest pose (object transform identity).
* One action per AMC file, named after the file, keyed on every frame from *Start
  Frame* (or every ``scene fps / AMC fps`` frames with *Scale FPS*). The first file's
  action is assigned to the armature; the others get a fake user so they are saved and
  can be picked in the Action Editor. Each action records its file in ``["acclaim_amc"]``.
"""

import os
from dataclasses import replace

import numpy as np

import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper, axis_conversion, orientation_helper

from ..adapters.action_io import fcurve_owner, write_action
from ..core import acclaim
from ..core.motion import Skeleton

IMPORT_TAG = "acclaim_import"
SOURCE_PROPERTY = "acclaim_amc"
_MAX_BONE_NAME_BYTES = 63  # Blender truncates longer bone names
ROTATE_MODES = (('NATIVE', "Euler (Native)",
                 "Per bone, the order of its ASF dofs on the bone's own axes (one channel per dof "
                 "when the bone lies along an ASF axis)"),) + tuple(
    (order, f"Euler ({order})", f"Every bone in Euler order {order}") for order in acclaim.EULER_ORDERS)


def resolve_paths(paths, asf_path: str = "") -> tuple[str, list[str]]:
    """(ASF path, AMC paths) from the selected files.

    The skeleton is ``asf_path`` when given, else the one selected ``.asf``, else the
    ``.asf`` in the first AMC's folder whose name is the longest case-insensitive prefix
    of the AMC's name (``HDM_bd.asf`` for ``HDM_bd_walk_001_120.amc``, ``02.asf`` for
    ``02_01.amc``), else the only ``.asf`` in that folder. Raises ValueError otherwise.
    """
    selected_asf = [p for p in paths if p.lower().endswith(".asf")]
    amc_paths = [p for p in paths if p.lower().endswith(".amc")]
    others = [p for p in paths if p not in selected_asf and p not in amc_paths]
    if others:
        raise ValueError(f"'{os.path.basename(others[0])}' is neither an .asf nor an .amc file")
    if asf_path:
        return asf_path, amc_paths
    if len(selected_asf) > 1:
        raise ValueError(f"{len(selected_asf)} .asf files selected; select one skeleton")
    if selected_asf:
        return selected_asf[0], amc_paths
    if not amc_paths:
        raise ValueError("no .asf or .amc file selected")
    return _guess_asf(amc_paths[0]), amc_paths


def _guess_asf(amc_path: str) -> str:
    folder = os.path.dirname(amc_path) or "."
    stem = os.path.splitext(os.path.basename(amc_path))[0].lower()
    try:
        candidates = sorted(name for name in os.listdir(folder) if name.lower().endswith(".asf"))
    except OSError as exc:
        raise ValueError(f"cannot look for the .asf skeleton in '{folder}' ({exc.strerror or exc})") from exc
    prefixes = [name for name in candidates if stem.startswith(os.path.splitext(name)[0].lower())]
    if prefixes:
        return os.path.join(folder, max(prefixes, key=len))
    if len(candidates) == 1:
        return os.path.join(folder, candidates[0])
    raise ValueError(f"no .asf skeleton found for '{os.path.basename(amc_path)}': select the .asf file "
                     f"together with the .amc files, or set Skeleton")


def load(context, asf_path, amc_paths=(), *, use_metres=True, global_scale=1.0, rotate_mode='NATIVE',
         frame_start=1, use_fps_scale=False, amc_fps=120.0, global_matrix=None, report=print):
    """Import an ASF skeleton as an armature with one action per AMC file; returns the armature object.

    Parameters
    ----------
    context : bpy.types.Context
    asf_path : str
    amc_paths : sequence of str
        Motions of that skeleton; may be empty (rest pose only).
    use_metres : bool
        Lengths in metres (one ASF unit = 1 / ``units.length`` inch), else in ASF units.
    global_scale : float
        Further factor on every length.
    rotate_mode : str
        'NATIVE' or one of ``EULER_ORDERS``: the pose bones' rotation mode.
    frame_start : int
        Scene frame of each motion's first frame.
    use_fps_scale : bool
        Space keys by ``scene fps / amc_fps`` frames instead of one frame per AMC frame.
    amc_fps : float
        Frame rate of the AMC files [Hz] (not stored in them; CMU and HDM05: 120).
    global_matrix : mathutils.Matrix, optional
        Rotation from the ASF frame to Blender's; default: ASF forward -Z, up Y (the
        operator's default) to Blender's Z up, as the BVH importer does.
    report : callable
        ``report(type_set, message)``, e.g. ``Operator.report``.

    Raises
    ------
    ValueError
        From the parsers (file and line named) or for unusable options; raised before any
        Blender data is created, so nothing is left behind.
    """
    if rotate_mode not in ('NATIVE',) + acclaim.EULER_ORDERS:
        raise ValueError(f"rotate_mode {rotate_mode!r} is not one of {('NATIVE',) + acclaim.EULER_ORDERS}")
    if not amc_fps > 0:
        raise ValueError(f"amc_fps must be positive, got {amc_fps}")
    skeleton = acclaim.parse_asf(asf_path)
    scale = global_scale * (acclaim.metres_per_unit(skeleton) if use_metres else 1.0)
    rest = acclaim.armature_rest(skeleton, scale=scale,
                                 rotation_order=None if rotate_mode == 'NATIVE' else rotate_mode)
    _check_bone_names(rest.skeleton)
    if global_matrix is None:
        global_matrix = axis_conversion(from_forward='-Z', from_up='Y').to_4x4()
    turned = _turned(rest, global_matrix)
    clips = []
    for path in amc_paths:
        motion = acclaim.parse_amc(path, skeleton)
        clip = acclaim.to_motion(skeleton, motion, scale=scale, rest=rest, fps=amc_fps, frame_start=frame_start)
        clips.append(replace(clip, skeleton=turned.skeleton))
    name = os.path.splitext(os.path.basename(asf_path))[0]
    obj = _build_armature(context, name, turned)
    _check_rest(obj, turned.skeleton, report)
    step = context.scene.render.fps / context.scene.render.fps_base / amc_fps if use_fps_scale else 1.0
    for clip, path in reversed(list(zip(clips, amc_paths))):  # the first file's action ends up assigned
        action = write_action(obj, clip, action_name=clip.name, tag=IMPORT_TAG)
        action[SOURCE_PROPERTY] = os.fspath(path)
        action.use_fake_user = clip is not clips[0]
        if step != 1.0:
            _space_keys(obj, frame_start, step)
    report({'INFO'}, f"Imported skeleton '{name}' ({len(rest.skeleton.bone_names)} bones) "
                     f"with {len(clips)} motion(s)")
    return obj


def _check_bone_names(skeleton: Skeleton) -> None:
    for name in skeleton.bone_names:
        if len(name.encode("utf-8")) > _MAX_BONE_NAME_BYTES:
            raise ValueError(f"bone name '{name}' is longer than Blender's {_MAX_BONE_NAME_BYTES} bytes")


def _turned(rest: acclaim.AcclaimRest, global_matrix) -> acclaim.AcclaimRest:
    """The rest pose carried into Blender's axes by ``global_matrix``: rest' = G rest, tails' = G tails.

    Pose rotations ``inv(F) L F`` and locations ``inv(F) t`` are unchanged by the turn, so the
    clips' values stay as ``to_motion`` computed them.
    """
    if global_matrix is None:
        return rest
    turn = np.array(global_matrix.to_3x3(), dtype=np.float64)
    matrices = rest.skeleton.rest_matrices.copy()
    matrices[:, :3, :] = turn @ matrices[:, :3, :]
    skeleton = Skeleton(rest.skeleton.bone_names, rest.skeleton.parents, matrices, rest.skeleton.rotation_orders)
    return acclaim.AcclaimRest(skeleton=skeleton, tails=rest.tails @ turn.T, connected=rest.connected)


def _build_armature(context, name: str, rest: acclaim.AcclaimRest):
    """A new armature object in the context collection, made active and selected, in object mode."""
    if context.mode != 'OBJECT' and context.view_layer.objects.active is not None:
        bpy.ops.object.mode_set(mode='OBJECT')
    armature = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, armature)
    context.collection.objects.link(obj)
    for other in context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    skeleton = rest.skeleton
    bones = []
    for index, bone_name in enumerate(skeleton.bone_names):
        bone = armature.edit_bones.new(bone_name)
        bone.head = skeleton.rest_matrices[index, :3, 3]
        bone.tail = rest.tails[index]
        bone.align_roll(skeleton.rest_matrices[index, :3, 2])
        bones.append(bone)
    for index, parent in enumerate(skeleton.parents):
        if parent >= 0:
            bones[index].parent = bones[parent]
            bones[index].use_connect = bool(rest.connected[index])
    bpy.ops.object.mode_set(mode='OBJECT')
    for bone_name, order in zip(skeleton.bone_names, skeleton.rotation_orders):
        obj.pose.bones[bone_name].rotation_mode = order
    return obj


def _check_rest(obj, skeleton: Skeleton, report) -> None:
    """Warn when Blender's rest frames differ from the intended ones (degenerate roll)."""
    bones = obj.data.bones
    flat = np.empty(len(bones) * 16, dtype=np.float32)
    bones.foreach_get("matrix_local", flat)
    actual = {bone.name: m.T for bone, m in zip(bones, flat.reshape(-1, 4, 4))}
    worst = max(float(np.abs(actual[name][:3, :3] - skeleton.rest_matrices[i, :3, :3]).max())
                for i, name in enumerate(skeleton.bone_names))
    if worst > 1e-4:
        report({'WARNING'}, f"rest orientations differ from the ASF frames by up to {worst:.2g}")


def _space_keys(obj, frame_start: int, step: float) -> None:
    """Key times of the assigned action moved to ``frame_start + step * (frame - frame_start)``."""
    for fcurve in fcurve_owner(obj).fcurves:
        points = fcurve.keyframe_points
        co = np.empty(2 * len(points), dtype=np.float32)
        points.foreach_get("co", co)
        co[0::2] = frame_start + step * (co[0::2] - frame_start)
        points.foreach_set("co", co)
        fcurve.update()


@orientation_helper(axis_forward='-Z', axis_up='Y')
class IMPORT_ANIM_OT_motion_lds_acclaim(bpy.types.Operator, ImportHelper):
    """Load an Acclaim skeleton (.asf) and motions (.amc) as an armature with one action per motion"""

    bl_idname = "import_anim.motion_lds_acclaim"
    bl_label = "Import Acclaim ASF/AMC"
    bl_options = {'REGISTER', 'UNDO'}

    filename_ext = ".asf"
    filter_glob: StringProperty(default="*.asf;*.amc", options={'HIDDEN'})
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={'HIDDEN', 'SKIP_SAVE'})
    directory: StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE'})

    asf_filepath: StringProperty(
        name="Skeleton",
        description="ASF skeleton of the selected AMC files. Empty: the selected .asf file, else the .asf "
                    "in the same folder whose name starts the AMC file name",
        subtype='FILE_PATH',
        options={'SKIP_SAVE'},
    )
    use_metres: BoolProperty(
        name="Metres",
        description="Convert ASF length units to metres (one unit is 1/length inch, from the ASF :units); "
                    "off: keep ASF units",
        default=True,
    )
    global_scale: FloatProperty(
        name="Scale",
        description="Further scale factor on every length",
        min=0.0001, max=1000000.0, soft_min=0.001, soft_max=100.0,
        default=1.0,
    )
    rotate_mode: EnumProperty(
        name="Rotation",
        description="Rotation mode of the pose bones",
        items=ROTATE_MODES,
        default='NATIVE',
    )
    frame_start: IntProperty(
        name="Start Frame",
        description="Scene frame of each motion's first frame",
        default=1,
    )
    use_fps_scale: BoolProperty(
        name="Scale FPS",
        description="Fit the AMC frame rate to the scene's; otherwise each AMC frame is one scene frame",
        default=False,
    )
    amc_fps: FloatProperty(
        name="AMC Frame Rate",
        description="Frame rate of the AMC files, which do not store it (CMU and HDM05: 120)",
        min=1.0, max=10000.0,
        default=120.0,
    )

    def invoke(self, context, event):
        return self.invoke_popup(context)

    def execute(self, context):
        keywords = self.as_keywords(ignore=("axis_forward", "axis_up", "filter_glob", "files", "directory",
                                            "filepath", "asf_filepath"))
        global_matrix = axis_conversion(from_forward=self.axis_forward, from_up=self.axis_up).to_4x4()
        try:
            asf_path = bpy.path.abspath(self.asf_filepath) if self.asf_filepath else ""
            asf_path, amc_paths = resolve_paths(self._selected_paths(), asf_path)
            load(context, asf_path, amc_paths, global_matrix=global_matrix, report=self.report, **keywords)
        except ValueError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        return {'FINISHED'}

    def _selected_paths(self) -> list[str]:
        directory = self.directory or os.path.dirname(self.filepath)
        names = [item.name for item in self.files if item.name]
        return [os.path.join(directory, name) for name in names] if names else [self.filepath]


class IO_FH_motion_lds_acclaim(bpy.types.FileHandler):
    """Drop .asf/.amc files on the 3D Viewport to import them"""

    bl_idname = "IO_FH_motion_lds_acclaim"
    bl_label = "Acclaim ASF/AMC"
    bl_import_operator = IMPORT_ANIM_OT_motion_lds_acclaim.bl_idname
    bl_file_extensions = ".asf;.amc"

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == 'VIEW_3D'


def menu_func_import(self, context):
    self.layout.operator(IMPORT_ANIM_OT_motion_lds_acclaim.bl_idname, text="Acclaim (.asf/.amc)")


classes = (IMPORT_ANIM_OT_motion_lds_acclaim, IO_FH_motion_lds_acclaim)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.TOPBAR_MT_file_import.append(menu_func_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_func_import)
    _unregister_classes()
