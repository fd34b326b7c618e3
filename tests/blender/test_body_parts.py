"""Assign Body Parts creates exactly the blocks an automatic run uses, and refuses rigs it cannot read.

Skeletons: a Bandai-Namco-style rig and the HDM05 (ASF names) rig, written by the test as
BVH files and imported with Blender's BVH importer; a real HDM05 clip from
../shared/mocap when it is present (skipped otherwise); and a rig whose bone names and
rest pose say nothing (one chain), which must be reported, not raised.
"""

import importlib
from pathlib import Path

import numpy as np
import pytest

import bpy

REPO_ROOT = Path(__file__).resolve().parents[2]
# the real clips sit beside the checkout (or beside the folder of worktrees)
MOCAP = next((folder / "shared" / "mocap" for folder in (REPO_ROOT.parent, REPO_ROOT.parent.parent)
              if (folder / "shared" / "mocap").is_dir()), None)

# name, parent, offset (Y up, cm)
BANDAI = (
    ("joint_Root", None, (0, 0, 0)), ("Hips", "joint_Root", (0, 90, 0)), ("Spine", "Hips", (0, 10, 0)),
    ("Chest", "Spine", (0, 15, 0)), ("Neck", "Chest", (0, 20, 0)), ("Head", "Neck", (0, 10, 0)),
    ("Shoulder_L", "Chest", (5, 15, 0)), ("UpperArm_L", "Shoulder_L", (12, 0, 0)),
    ("LowerArm_L", "UpperArm_L", (28, 0, 0)), ("Hand_L", "LowerArm_L", (25, 0, 0)),
    ("Shoulder_R", "Chest", (-5, 15, 0)), ("UpperArm_R", "Shoulder_R", (-12, 0, 0)),
    ("LowerArm_R", "UpperArm_R", (-28, 0, 0)), ("Hand_R", "LowerArm_R", (-25, 0, 0)),
    ("UpperLeg_L", "Hips", (9, -5, 0)), ("LowerLeg_L", "UpperLeg_L", (0, -42, 0)),
    ("Foot_L", "LowerLeg_L", (0, -40, 0)), ("Toes_L", "Foot_L", (0, -5, 12)),
    ("UpperLeg_R", "Hips", (-9, -5, 0)), ("LowerLeg_R", "UpperLeg_R", (0, -42, 0)),
    ("Foot_R", "LowerLeg_R", (0, -40, 0)), ("Toes_R", "Foot_R", (0, -5, 12)))
HDM05 = (
    ("root", None, (0, 0, 0)), ("lhipjoint", "root", (0, 0, 0)), ("lfemur", "lhipjoint", (1.3, -1.8, 0.6)),
    ("ltibia", "lfemur", (2.5, -6.9, 0)), ("lfoot", "ltibia", (2.4, -6.6, 0)), ("ltoes", "lfoot", (0.3, -0.9, 2.1)),
    ("rhipjoint", "root", (0, 0, 0)), ("rfemur", "rhipjoint", (-1.4, -1.8, 0.6)),
    ("rtibia", "rfemur", (-2.5, -7.0, 0)), ("rfoot", "rtibia", (-2.4, -6.7, 0)),
    ("rtoes", "rfoot", (-0.3, -0.9, 2.3)), ("lowerback", "root", (0, 0, 0)),
    ("upperback", "lowerback", (0.05, 2.2, -0.1)), ("thorax", "upperback", (0.07, 2.2, -0.16)),
    ("lowerneck", "thorax", (0.04, 2.2, -0.13)), ("upperneck", "lowerneck", (-0.2, 1.7, 0.18)),
    ("head", "upperneck", (0.4, 1.7, -0.2)), ("lclavicle", "thorax", (0.04, 2.2, -0.13)),
    ("lhumerus", "lclavicle", (3.6, 0.9, -0.8)), ("lradius", "lhumerus", (4.8, 0, 0)),
    ("lwrist", "lradius", (3.0, 0, 0)), ("lhand", "lwrist", (1.5, 0, 0)), ("lfingers", "lhand", (1.3, 0, 0)),
    ("lthumb", "lwrist", (1.5, 0, 0.1)), ("rclavicle", "thorax", (0.04, 2.2, -0.13)),
    ("rhumerus", "rclavicle", (-3.7, 0.7, -0.07)), ("rradius", "rhumerus", (-4.6, 0, 0)),
    ("rwrist", "rradius", (-2.9, 0, 0)), ("rhand", "rwrist", (-1.5, 0, 0)), ("rfingers", "rhand", (-1.3, 0, 0)),
    ("rthumb", "rwrist", (-1.5, 0, 0.1)))
CHAIN = tuple((f"b{i}", f"b{i - 1}" if i else None, (0, 0, 0) if i == 0 else (0, 5, 0)) for i in range(5))


def write_bvh(path: Path, joints, n_frames: int = 40) -> Path:
    """A BVH of ``joints`` (parents first) with a small smooth motion on every joint."""
    children = {name: [child for child, parent, _ in joints if parent == name] for name, _, _ in joints}
    offsets = {name: offset for name, _, offset in joints}
    lines = ["HIERARCHY"]

    def joint(name, depth):
        pad = "  " * depth
        root = depth == 0
        lines.append(f"{pad}{'ROOT' if root else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{v:.4f}' for v in offsets[name])}")
        lines.append(f"{pad}  CHANNELS {'6 Xposition Yposition Zposition ' if root else '3 '}"
                     "Zrotation Xrotation Yrotation")
        for child in children[name]:
            joint(child, depth + 1)
        if not children[name]:
            tip = np.asarray(offsets[name], dtype=float)
            tip = tip / np.linalg.norm(tip) if np.linalg.norm(tip) > 0 else np.array([0.0, 1.0, 0.0])
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET {' '.join(f'{v:.4f}' for v in 2.0 * tip)}")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    joint(joints[0][0], 0)
    t = np.arange(n_frames)[:, None] / 10.0
    phases = np.arange(3 + 3 * len(joints))[None, :]
    values = 5.0 * np.sin(t + phases)
    values[:, :3] += (0.0, 90.0 if joints is BANDAI else 0.0, 0.0)
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.0333333"]
    lines += [" ".join(f"{v:.4f}" for v in row) for row in values]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def group_operators(extension):
    return importlib.import_module(f"{extension.module}.operators.group")


def import_group(paths):
    objects = []
    for path in paths:
        assert bpy.ops.import_anim.bvh(filepath=str(path), update_scene_duration=True) == {'FINISHED'}
        objects.append(bpy.context.view_layer.objects.active)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    return objects


def collections_partition(obj, core):
    return {name: tuple(b for b in (bone.name for bone in obj.data.bones)
                        if b in obj.data.collections_all[name].bones)
            for name in core.blocks.BLOCK_NAMES if name in obj.data.collections_all}


def check_same_as_automatic_run(objects, core, action_io):
    """Assign Body Parts' collections give the channel blocks of the experiment's blocks="auto"."""
    assert bpy.ops.motion_lds.assign_body_parts() == {'FINISHED'}
    motions = [action_io.read_motion(obj, name=obj.name) for obj in objects]
    automatic = core.experiment.Experiment(motions, core.experiment.Settings(inputs=("pose_distance",))).block_columns
    for obj, motion in zip(objects, motions):
        partition = collections_partition(obj, core)
        assigned = core.blocks.block_channels(motion, {k: v for k, v in partition.items() if v})
        assert list(assigned) == list(automatic)
        for block in automatic:
            np.testing.assert_array_equal(assigned[block], automatic[block], err_msg=f"{obj.name}: {block}")
    return collections_partition(objects[0], core)


def test_bandai_namco_rig(empty_scene, tmp_path, core, action_io):
    objects = import_group([write_bvh(tmp_path / f"bandai_{i}.bvh", BANDAI, 40 + i) for i in range(2)])
    partition = check_same_as_automatic_run(objects, core, action_io)
    assert partition["Left Arm"] == ("Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L")
    assert partition["Right Leg"] == ("UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R")
    assert set(partition["Torso"]) == {"joint_Root", "Hips", "Spine", "Chest", "Neck", "Head"}


def test_hdm05_rig(empty_scene, tmp_path, core, action_io):
    objects = import_group([write_bvh(tmp_path / f"hdm_{i}.bvh", HDM05, 40 + i) for i in range(2)])
    partition = check_same_as_automatic_run(objects, core, action_io)
    assert partition["Left Leg"] == ("lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes")
    assert partition["Right Arm"] == ("rclavicle", "rhumerus", "rradius", "rwrist", "rhand", "rfingers", "rthumb")


@pytest.mark.skipif(MOCAP is None, reason="the real clips (../shared/mocap) are not beside this checkout")
def test_real_hdm05_clips(empty_scene, core, action_io):
    folder = MOCAP / "hdm05" / "bvh"
    objects = import_group(sorted(folder.glob("HDM_*_squat1Reps_*.bvh"))[:2])
    partition = check_same_as_automatic_run(objects, core, action_io)
    assert "lfemur" in partition["Left Leg"] and "rhumerus" in partition["Right Arm"]


def test_unknown_rig_is_reported_and_nothing_is_created(empty_scene, tmp_path):
    objects = import_group([write_bvh(tmp_path / "chain.bvh", CHAIN)])
    with pytest.raises(RuntimeError, match=r"no arm or leg recognised in its bone names \(b0, b1, b2, b3, b4\)"):
        bpy.ops.motion_lds.assign_body_parts()
    assert len(objects[0].data.collections_all) == 0
    assert bpy.ops.motion_lds.assign_body_parts.poll() is True  # nothing stuck
