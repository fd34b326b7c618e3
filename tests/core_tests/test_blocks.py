"""Body-part blocks from real skeletons' bone names, and the hierarchy fallback on renamed bones."""

import numpy as np
import pytest

from core.blocks import BLOCK_NAMES, assign_blocks, block_channels
from core.motion import Channel, Motion, Skeleton

# CMU-Daz BVH (cmu/02_01.bvh): 43 joints, parents, OFFSETs [about cm]
CMU_NAMES = (
    "hip", "abdomen", "chest", "neck", "head", "leftEye", "rightEye", "rCollar", "rShldr", "rForeArm",
    "rHand", "rThumb1", "rThumb2", "rIndex1", "rIndex2", "rMid1", "rMid2", "rRing1", "rRing2", "rPinky1",
    "rPinky2", "lCollar", "lShldr", "lForeArm", "lHand", "lThumb1", "lThumb2", "lIndex1", "lIndex2",
    "lMid1", "lMid2", "lRing1", "lRing2", "lPinky1", "lPinky2", "rButtock", "rThigh", "rShin", "rFoot",
    "lButtock", "lThigh", "lShin", "lFoot")
CMU_PARENTS = (-1, 0, 1, 2, 3, 4, 4, 2, 7, 8, 9, 10, 11, 10, 13, 10, 15, 10, 17, 10, 19, 2, 21, 22, 23, 24,
               25, 24, 27, 24, 29, 24, 31, 24, 33, 0, 35, 36, 37, 0, 39, 40, 41)
CMU_OFFSETS = (
    (0.0, 0.0, 0.0), (0.0, 20.688, -0.732), (0.0, 11.704, -0.488), (0.0, 22.189, -2.195),
    (-0.244, 7.071, 1.219), (4.145, 8.047, 8.047), (-3.658, 8.047, 8.047), (-2.682, 19.263, -4.877),
    (-8.778, -1.951, 1.463), (-28.174, -1.712, 0.488), (-22.588, 0.773, 7.071), (-1.219, -0.488, 3.414),
    (-3.37, -0.524, 3.414), (-7.759, 0.938, 5.608), (-2.541, -0.884, 1.565), (-8.247, 1.182, 3.414),
    (-3.102, -0.59, 1.065), (-8.828, 0.547, 1.517), (-2.609, -0.82, -0.02), (-8.272, -0.048, -0.458),
    (-1.827, -0.647, -0.701), (2.682, 19.263, -4.877), (8.778, -1.951, 1.463), (28.174, -1.712, 0.488),
    (22.588, 0.773, 7.071), (1.219, -0.488, 3.414), (3.37, -0.524, 3.414), (7.759, 0.938, 5.608),
    (2.541, -0.884, 1.565), (8.247, 1.182, 3.414), (3.102, -0.59, 1.065), (8.828, 0.547, 1.517),
    (2.609, -0.82, -0.02), (8.272, -0.048, -0.458), (1.827, -0.647, -0.701), (-8.778, 4.351, 1.219),
    (0.0, -1.707, -2.195), (0.0, -36.82, 0.732), (0.732, -45.11, -5.121), (8.778, 4.351, 1.219),
    (0.0, -1.707, -2.195), (0.0, -36.82, 0.732), (-0.732, -45.11, -5.121))

# HDM05 (ASF bone names, hdm05/bvh/HDM_bd_*.bvh): 31 joints
HDM_NAMES = (
    "root", "lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes", "rhipjoint", "rfemur", "rtibia", "rfoot",
    "rtoes", "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head", "lclavicle", "lhumerus",
    "lradius", "lwrist", "lhand", "lfingers", "lthumb", "rclavicle", "rhumerus", "rradius", "rwrist",
    "rhand", "rfingers", "rthumb")
HDM_PARENTS = (-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 13, 17, 18, 19, 20, 21, 20, 13, 24,
               25, 26, 27, 28, 27)
HDM_OFFSETS = (
    (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.295, -1.788, 0.583), (2.511, -6.898, 0.0), (2.388, -6.562, 0.0),
    (0.319, -0.876, 2.142), (0.0, 0.0, 0.0), (-1.421, -1.788, 0.583), (-2.544, -6.991, 0.0),
    (-2.435, -6.69, 0.0), (-0.333, -0.916, 2.335), (0.0, 0.0, 0.0), (0.052, 2.216, -0.083),
    (0.067, 2.197, -0.163), (0.042, 2.217, -0.125), (-0.207, 1.708, 0.179), (0.434, 1.685, -0.183),
    (0.042, 2.217, -0.125), (3.602, 0.922, -0.821), (4.831, 0.0, 0.0), (3.004, 0.011, -0.006),
    (1.502, 0.006, -0.002), (1.272, 0.0, 0.0), (1.502, 0.006, -0.002), (0.042, 2.217, -0.125),
    (-3.681, 0.71, -0.068), (-4.611, 0.0, 0.0), (-2.915, 0.0, 0.0), (-1.457, 0.0, 0.0), (-1.308, 0.0, 0.0),
    (-1.457, 0.0, 0.0))

# Bandai-Namco-Research-Motiondataset BVH: 22 joints
BANDAI_NAMES = (
    "joint_Root", "Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L", "LowerArm_L",
    "Hand_L", "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R", "UpperLeg_L", "LowerLeg_L", "Foot_L",
    "Toes_L", "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R")
BANDAI_PARENTS = (-1, 0, 1, 2, 3, 4, 3, 6, 7, 8, 3, 10, 11, 12, 1, 14, 15, 16, 1, 18, 19, 20)


def mixamo_skeleton(prefix="mixamorig:"):
    """The standard Mixamo rig: 65 bones, fingers 1-4 on both hands."""
    names, parents = [], []

    def add(name, parent):
        names.append(prefix + name)
        parents.append(-1 if parent is None else names.index(prefix + parent))

    add("Hips", None)
    add("Spine", "Hips"), add("Spine1", "Spine"), add("Spine2", "Spine1")
    add("Neck", "Spine2"), add("Head", "Neck"), add("HeadTop_End", "Head")
    for side in ("Left", "Right"):
        add(f"{side}Shoulder", "Spine2"), add(f"{side}Arm", f"{side}Shoulder")
        add(f"{side}ForeArm", f"{side}Arm"), add(f"{side}Hand", f"{side}ForeArm")
        for finger in ("Thumb", "Index", "Middle", "Ring", "Pinky"):
            for joint in range(1, 5):
                add(f"{side}Hand{finger}{joint}", f"{side}Hand" if joint == 1 else f"{side}Hand{finger}{joint - 1}")
    for side in ("Left", "Right"):
        add(f"{side}UpLeg", "Hips"), add(f"{side}Leg", f"{side}UpLeg"), add(f"{side}Foot", f"{side}Leg")
        add(f"{side}ToeBase", f"{side}Foot"), add(f"{side}ToeEnd", f"{side}ToeBase")
    return tuple(names), tuple(parents)


def heads_from_offsets(offsets, parents):
    heads = np.zeros((len(offsets), 3))
    for bone, parent in enumerate(parents):
        heads[bone] = np.asarray(offsets[bone]) + (heads[parent] if parent >= 0 else 0.0)
    return heads


def check_partition(blocks, names):
    assert tuple(blocks) == BLOCK_NAMES
    assigned = [bone for bones in blocks.values() for bone in bones]
    assert sorted(assigned) == sorted(names)  # every bone exactly once


def test_cmu_daz_bvh_names():
    blocks = assign_blocks(CMU_NAMES, CMU_PARENTS)
    check_partition(blocks, CMU_NAMES)
    assert blocks["Torso"] == ("hip", "abdomen", "chest", "neck", "head", "leftEye", "rightEye")
    assert blocks["Left Arm"] == CMU_NAMES[21:35] and blocks["Right Arm"] == CMU_NAMES[7:21]
    assert blocks["Left Leg"] == ("lButtock", "lThigh", "lShin", "lFoot")
    assert blocks["Right Leg"] == ("rButtock", "rThigh", "rShin", "rFoot")


def test_hdm05_asf_names():
    blocks = assign_blocks(HDM_NAMES, HDM_PARENTS)
    check_partition(blocks, HDM_NAMES)
    assert blocks["Torso"] == ("root", "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head")
    assert blocks["Left Leg"] == ("lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes")
    assert blocks["Right Arm"] == ("rclavicle", "rhumerus", "rradius", "rwrist", "rhand", "rfingers", "rthumb")


def test_asf_names_classify_without_the_hierarchy():
    # no skeleton: every bone a child of the root, so each name must speak for itself
    flat = [-1] + [0] * (len(HDM_NAMES) - 1)
    assert assign_blocks(HDM_NAMES, flat) == assign_blocks(HDM_NAMES, HDM_PARENTS)
    flat = [-1] + [0] * (len(CMU_NAMES) - 1)
    assert assign_blocks(CMU_NAMES, flat) == assign_blocks(CMU_NAMES, CMU_PARENTS)


@pytest.mark.parametrize("prefix", ["mixamorig:", "mixamorig1:", ""])
def test_mixamo_names(prefix):
    names, parents = mixamo_skeleton(prefix)
    assert len(names) == 65
    blocks = assign_blocks(names, parents)
    check_partition(blocks, names)
    strip = {block: {n[len(prefix):] for n in bones} for block, bones in blocks.items()}
    assert strip["Torso"] == {"Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End"}
    assert "LeftHandIndex1" in strip["Left Arm"] and "LeftShoulder" in strip["Left Arm"]
    assert len(strip["Left Arm"]) == len(strip["Right Arm"]) == 24
    assert strip["Right Leg"] == {"RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "RightToeEnd"}


def test_bandai_namco_names():
    blocks = assign_blocks(BANDAI_NAMES, BANDAI_PARENTS)
    check_partition(blocks, BANDAI_NAMES)
    assert blocks["Torso"] == ("joint_Root", "Hips", "Spine", "Chest", "Neck", "Head")
    assert blocks["Left Arm"] == ("Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L")
    assert blocks["Right Leg"] == ("UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R")


@pytest.mark.parametrize("names, parents, offsets", [(CMU_NAMES, CMU_PARENTS, CMU_OFFSETS),
                                                     (HDM_NAMES, HDM_PARENTS, HDM_OFFSETS)])
def test_hierarchy_fallback_on_renamed_bones_gives_the_same_partition(names, parents, offsets):
    heads = heads_from_offsets(offsets, parents)
    by_name = assign_blocks(names, parents)
    renamed = tuple(f"bone{i:02d}" for i in range(len(names)))
    fallback = assign_blocks(renamed, parents, heads=heads)
    check_partition(fallback, renamed)
    for block in BLOCK_NAMES:
        assert [names[int(b[4:])] for b in fallback[block]] == list(by_name[block]), block


def test_hierarchy_fallback_in_blender_axes_and_sides_by_lateral_offset():
    # CMU rest pose converted to Blender's Z-up (x, y, z) -> (x, -z, y): same partition
    heads = heads_from_offsets(CMU_OFFSETS, CMU_PARENTS)[:, [0, 2, 1]] * [1, -1, 1]
    renamed = tuple(f"b{i}" for i in range(len(CMU_NAMES)))
    fallback = assign_blocks(renamed, CMU_PARENTS, heads=heads)
    assert [CMU_NAMES[int(b[1:])] for b in fallback["Left Leg"]] == ["lButtock", "lThigh", "lShin", "lFoot"]
    assert [CMU_NAMES[int(b[1:])] for b in fallback["Left Arm"]][0] == "lCollar"
    # mirrored skeleton: sides swap
    mirrored = assign_blocks(renamed, CMU_PARENTS, heads=heads * [-1, 1, 1])
    assert mirrored["Left Arm"] == fallback["Right Arm"] and mirrored["Left Leg"] == fallback["Right Leg"]


def test_unknown_names_without_heads_is_an_error():
    with pytest.raises(ValueError, match="no limb recognised.*heads="):
        assign_blocks(("a", "b", "c"), (-1, 0, 1))


def test_bad_hierarchy_is_an_error():
    with pytest.raises(ValueError, match="bone 'b' has parent index 5"):
        assign_blocks(("a", "b"), (-1, 5))


def hdm_like_motion():
    channels = [Channel("root", "location", i) for i in range(3)]
    channels += [Channel(name, "rotation_euler", i) for name in HDM_NAMES for i in range(3)]
    return Motion("hdm", np.zeros((2, len(channels))), tuple(channels))


def test_block_channels_columns_in_block_order_root_location_in_torso():
    motion = hdm_like_motion()
    columns = block_channels(motion, assign_blocks(HDM_NAMES, HDM_PARENTS))
    assert tuple(columns) == BLOCK_NAMES
    np.testing.assert_array_equal(columns["Torso"][:6], [0, 1, 2, 3, 4, 5])
    left_leg_bones = ("lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes")
    left_leg = [c for c, ch in enumerate(motion.channels) if ch.bone in left_leg_bones]
    np.testing.assert_array_equal(columns["Left Leg"], left_leg)
    all_columns = np.sort(np.concatenate(list(columns.values())))
    np.testing.assert_array_equal(all_columns, np.arange(motion.n_channels))


def test_block_channels_leaves_out_empty_blocks_and_rejects_uncovered_channels():
    motion = hdm_like_motion()
    blocks = {"Torso": HDM_NAMES, "Left Arm": ()}
    assert list(block_channels(motion, blocks)) == ["Torso"]
    with pytest.raises(ValueError, match=r"clip 'hdm': channel lfemur\.rotation_euler\[0\] belongs to no block"):
        block_channels(motion, {"Torso": tuple(n for n in HDM_NAMES if n != "lfemur")})
    with pytest.raises(ValueError, match="block names must be non-empty strings"):
        block_channels(motion, {"": HDM_NAMES})
    custom = block_channels(motion, {"Tail": HDM_NAMES[:1], "Torso": HDM_NAMES[1:]})  # user collections
    assert list(custom) == ["Torso", "Tail"]
    assert sorted(np.concatenate(list(custom.values())).tolist()) == list(range(motion.n_channels))
    with pytest.raises(ValueError, match="bone 'root' is in blocks"):
        block_channels(motion, {"Torso": HDM_NAMES, "Left Arm": ("root",)})


def test_skeleton_rest_heads_feed_the_fallback():
    heads = heads_from_offsets(HDM_OFFSETS, HDM_PARENTS)
    rest = np.tile(np.eye(4), (len(HDM_NAMES), 1, 1))
    rest[:, :3, 3] = heads
    skeleton = Skeleton(HDM_NAMES, np.array(HDM_PARENTS), rest, ("ZYX",) * len(HDM_NAMES))
    from_skeleton = assign_blocks(skeleton.bone_names, skeleton.parents, heads=skeleton.rest_matrices[:, :3, 3])
    assert from_skeleton == assign_blocks(HDM_NAMES, HDM_PARENTS)
