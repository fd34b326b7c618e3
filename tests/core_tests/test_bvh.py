"""core.bvh: hand-written files parse to exact values, write -> read round trips, every bad input is a ValueError."""

import glob
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core import bvh, kinematics, synthetic
from core.bvh import format_bvh, parse_bvh, read_bvh, with_identity_rest, write_bvh
from core.motion import Channel, Motion, Skeleton

TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 1.0 2.0 3.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0.0 10.0 0.0
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 0.0 5.0 0.0
    }
  }
  JOINT Leg
  {
    OFFSET 2 -4 0.5
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 -8 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1.5 2.5 3.5 10 20 30 0 90 -45 1 2 3
-1 0 4 0 0 0 5 6 7 -170 0.5 180
"""
TINY_LINES = TINY.splitlines()
MOCAP = str(Path(__file__).resolve().parents[3] / "shared" / "mocap")  # beside the checkout, if present
# Frames and joints per file, from ../shared/mocap/README.md.
README_COUNTS = {"02_01": (344, 43), "05_01": (599, 43), "06_01": (495, 43), "07_01": (317, 43),
                 "HDM_bd_grabHighR_001_120": (253, 31), "HDM_bd_jogLeftCircle4StepsRstart_001_120": (244, 31),
                 "HDM_bd_squat1Reps_001_120": (140, 31), "HDM_bk_grabHighR_005_120": (223, 31),
                 "HDM_bk_jogLeftCircle4StepsRstart_003_120": (241, 31), "HDM_bk_squat1Reps_013_120": (181, 31),
                 "HDM_dg_grabHighR_011_120": (253, 31), "HDM_dg_jogLeftCircle4StepsRstart_008_120": (203, 31),
                 "HDM_dg_squat1Reps_025_120": (179, 31)}


def _rotation(axis, degrees):
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    matrix = np.eye(3)
    matrix[i, i] = matrix[j, j] = c
    matrix[i, j], matrix[j, i] = -s, s
    return matrix


def _bvh_product(letters, degrees_by_letter):
    """BVH semantics: rotations multiplied in the order the channels are listed."""
    matrix = np.eye(3)
    for letter in letters:
        matrix = matrix @ _rotation("XYZ".index(letter), degrees_by_letter[letter])
    return matrix


def _write_text(tmp_path, text, name="clip.bvh"):
    path = tmp_path / name
    path.write_text(text)
    return path


# --- the tiny hand-written file -----------------------------------------------------------------

def test_tiny_file_parses_to_exact_values(tmp_path):
    motion = read_bvh(_write_text(tmp_path, TINY, "tiny.bvh"))
    assert motion.name == "tiny"
    assert motion.fps == 25.0 and motion.metadata["frame_time"] == 0.04
    assert motion.channels == (
        Channel("Hips", "location", 0), Channel("Hips", "location", 1), Channel("Hips", "location", 2),
        Channel("Hips", "rotation_euler", 0), Channel("Hips", "rotation_euler", 1),
        Channel("Hips", "rotation_euler", 2),
        Channel("Spine", "rotation_euler", 0), Channel("Spine", "rotation_euler", 1),
        Channel("Spine", "rotation_euler", 2),
        Channel("Leg", "rotation_euler", 0), Channel("Leg", "rotation_euler", 1),
        Channel("Leg", "rotation_euler", 2))
    # location = position - OFFSET; rotations by axis (X, Y, Z) in radians.
    expected = np.array([[0.5, 0.5, 0.5, 20, 30, 10, 0, -45, 90, 2, 1, 3],
                         [-2, -2, 1, 0, 0, 0, 5, 7, 6, 0.5, -170, 180]], dtype=float)
    expected[:, 3:] = np.radians(expected[:, 3:])
    np.testing.assert_allclose(motion.values, expected, rtol=0, atol=1e-15)
    skeleton = motion.skeleton
    assert skeleton.bone_names == ("Hips", "Spine", "Leg")
    np.testing.assert_array_equal(skeleton.parents, [-1, 0, 0])
    assert skeleton.rotation_orders == ("YXZ", "YZX", "ZXY")
    rest = np.tile(np.eye(4), (3, 1, 1))
    rest[:, :3, 3] = [[1, 2, 3], [1, 12, 3], [3, -2, 3.5]]
    np.testing.assert_array_equal(skeleton.rest_matrices, rest)
    assert motion.metadata["end_sites"] == {"Spine": ((0.0, 5.0, 0.0),), "Leg": ((0.0, -8.0, 0.0),)}


def test_tiny_file_forward_kinematics_is_bvh_forward_kinematics():
    kinematics = pytest.importorskip("core.kinematics")
    motion = parse_bvh(TINY, "tiny")
    heads = kinematics.joint_positions(motion)
    for frame, row in enumerate(TINY_LINES[-2:]):
        numbers = np.array(row.split(), dtype=float)
        position = numbers[:3]
        root = _bvh_product("ZXY", dict(zip("ZXY", numbers[3:6])))
        spine_head = position + root @ [0.0, 10.0, 0.0]
        leg_head = position + root @ [2.0, -4.0, 0.5]
        np.testing.assert_allclose(heads[frame], [position, spine_head, leg_head], atol=1e-12)


@pytest.mark.parametrize("letters, order", [("XYZ", "ZYX"), ("XZY", "YZX"), ("YXZ", "ZXY"),
                                            ("YZX", "XZY"), ("ZXY", "YXZ"), ("ZYX", "XYZ")])
def test_channel_order_maps_to_blender_order(letters, order):
    kinematics = pytest.importorskip("core.kinematics")
    channels = " ".join(f"{letter}rotation" for letter in letters)
    angles = {"X": 25.0, "Y": -40.0, "Z": 70.0}
    text = (f"HIERARCHY\nROOT a\n{{\nOFFSET 0 0 0\nCHANNELS 3 {channels}\nEnd Site\n{{\nOFFSET 0 1 0\n}}\n}}\n"
            f"MOTION\nFrames: 1\nFrame Time: 0.5\n{' '.join(str(angles[letter]) for letter in letters)}\n")
    motion = parse_bvh(text, "orders")
    assert motion.skeleton.rotation_orders == (order,)
    np.testing.assert_allclose(motion.values[0], np.radians([25.0, -40.0, 70.0]))
    np.testing.assert_allclose(kinematics.euler_to_matrix(motion.values[0], order), _bvh_product(letters, angles),
                               atol=1e-12)


def test_partial_channels_and_lowercase_names():
    text = ("HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 2 yposition zrotation\n JOINT c\n {\n  OFFSET 1 0 0\n"
            "  CHANNELS 0\n  End Site\n  {\n   OFFSET 1 0 0\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n3 90\n")
    motion = parse_bvh(text, "partial")
    assert motion.channels == (Channel("r", "location", 1), Channel("r", "rotation_euler", 2))
    np.testing.assert_allclose(motion.values, [[3.0, np.pi / 2]])
    assert motion.skeleton.rotation_orders == ("XYZ", "XYZ")
    assert motion.fps == 10.0


def test_skip_frames_and_line_endings():
    motion = parse_bvh(TINY.replace("\n", "\r\n"), "crlf", skip_frames=1)
    assert motion.n_frames == 1 and motion.metadata["skip_frames"] == 1
    np.testing.assert_allclose(motion.values[0, :3], [-2, -2, 1])
    with pytest.raises(ValueError, match="skip_frames=2"):
        parse_bvh(TINY, "tiny", skip_frames=2)


@pytest.mark.parametrize("frame_time, fps", [("0.00833333", 120.0), ("0.0083333333", 120.0),
                                             ("0.033333", 30.0), ("0.04", 25.0), ("0.0334", 1 / 0.0334)])
def test_fps_snaps_to_integer_within_printed_precision(frame_time, fps):
    motion = parse_bvh(TINY.replace("Frame Time: 0.04", f"Frame Time: {frame_time}"), "fps")
    assert motion.fps == pytest.approx(fps, rel=1e-15)
    assert motion.metadata["frame_time"] == float(frame_time)


# --- round trips ----------------------------------------------------------------------------------

def _random_motion(seed, orders=("XYZ", "YXZ", "ZXY", "ZYX", "XZY", "YZX")):
    rng = np.random.default_rng(seed)
    names = ("root", "spine", "head", "arm", "hand", "leg")
    parents = np.array([-1, 0, 1, 1, 3, 0])
    offsets = rng.uniform(-10, 10, size=(6, 3))
    heads = np.zeros((6, 3))
    for bone, parent in enumerate(parents):
        heads[bone] = offsets[bone] + (heads[parent] if parent >= 0 else 0)
    rest = np.tile(np.eye(4), (6, 1, 1))
    rest[:, :3, 3] = heads
    skeleton = Skeleton(names, parents, rest, orders)
    channels = [Channel("root", "location", i) for i in range(3)]
    channels += [Channel(name, "rotation_euler", i) for name in names for i in range(3)]
    values = rng.uniform(-3, 3, size=(17, len(channels)))
    values[:, :3] *= 50
    return Motion("random", values, channels, fps=60.0, skeleton=skeleton)


def test_write_read_round_trip(tmp_path):
    motion = _random_motion(0)
    path = tmp_path / "round.bvh"
    write_bvh(motion, path)
    back = read_bvh(path)
    assert back.channels == motion.channels
    assert back.fps == 60.0
    assert back.skeleton.bone_names == motion.skeleton.bone_names
    assert back.skeleton.rotation_orders == motion.skeleton.rotation_orders
    np.testing.assert_array_equal(back.skeleton.parents, motion.skeleton.parents)
    np.testing.assert_allclose(back.skeleton.rest_matrices, motion.skeleton.rest_matrices, atol=1e-8)
    np.testing.assert_allclose(back.values[:, :3], motion.values[:, :3], atol=1e-6)
    np.testing.assert_allclose(np.degrees(back.values[:, 3:]), np.degrees(motion.values[:, 3:]), atol=1e-6)
    # Reading and writing again reproduces the file exactly.
    assert format_bvh(back) == path.read_text()


def test_round_trip_precision_and_fps(tmp_path):
    motion = _random_motion(1)
    for fps in (24.0, 29.97, 120.0):
        text = format_bvh(_with_fps(motion, fps), precision=9)
        back = parse_bvh(text, "fps")
        assert back.fps == pytest.approx(fps, rel=1e-9)
        np.testing.assert_allclose(np.degrees(back.values[:, 3:]), np.degrees(motion.values[:, 3:]), atol=1e-9)


def _with_fps(motion, fps):
    return Motion(motion.name, motion.values, motion.channels, fps=fps, skeleton=motion.skeleton)


def test_tiny_file_round_trip_keeps_end_sites():
    motion = parse_bvh(TINY, "tiny")
    back = parse_bvh(format_bvh(motion), "tiny")
    assert back.metadata["end_sites"] == motion.metadata["end_sites"]
    np.testing.assert_allclose(back.values, motion.values, atol=1e-8)
    np.testing.assert_allclose(back.skeleton.rest_matrices, motion.skeleton.rest_matrices)


def test_writer_fills_missing_channels_and_default_end_sites():
    rest = np.tile(np.eye(4), (2, 1, 1))
    rest[1, :3, 3] = [0, 4, 0]
    skeleton = Skeleton(("a", "b"), [-1, 0], rest, ("ZXY", "XYZ"))
    motion = Motion("m", [[1.0, 0.5]], [Channel("a", "location", 2), Channel("a", "rotation_euler", 1)],
                    skeleton=skeleton)
    text = format_bvh(motion)
    assert "CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation" in text
    assert "CHANNELS 3 Zrotation Yrotation Xrotation" in text
    assert re.search(r"End Site\s*\{\s*OFFSET 0 1 0\s*\}", text)  # a quarter of b's offset (0, 4, 0)
    data = text.strip().splitlines()[-1].split()
    np.testing.assert_allclose(np.array(data, dtype=float), [0, 0, 1, np.degrees(0.5), 0, 0, 0, 0, 0])
    back = parse_bvh(text, "m")
    np.testing.assert_allclose(back.values[0, back.channel_indices(motion.channels)], [1.0, 0.5])


def test_writer_rejects_rest_rotation_and_missing_skeleton(tmp_path):
    motion = _random_motion(2)
    rest = motion.skeleton.rest_matrices.copy()
    rest[3, :3, :3] = _rotation(2, 30)
    rotated = Skeleton(motion.skeleton.bone_names, motion.skeleton.parents, rest, motion.skeleton.rotation_orders)
    with pytest.raises(ValueError, match="bone 'arm' has a rest rotation"):
        format_bvh(Motion("r", motion.values, motion.channels, skeleton=rotated))
    with pytest.raises(ValueError, match="clip 'bare': has no skeleton"):
        format_bvh(Motion("bare", motion.values, motion.channels))
    with pytest.raises(ValueError, match="cannot be written"):
        write_bvh(motion, tmp_path / "missing" / "dir" / "x.bvh")


def test_writer_rejects_channel_of_unknown_bone():
    motion = _random_motion(3)
    stray = Motion("s", np.zeros((1, 1)), [Channel("tail", "rotation_euler", 0)], skeleton=motion.skeleton)
    with pytest.raises(ValueError, match=r"tail\.rotation_euler\[0\] is for a bone not in the skeleton"):
        format_bvh(stray)


# --- bad input ------------------------------------------------------------------------------------

def _frame_line(number):
    """Line number (1-based) of frame ``number`` (1-based) in TINY."""
    return len(TINY_LINES) - 2 + number


BAD_TEXTS = [
    ("empty", "", r"is empty"),
    ("blank", "  \n\n", r"is empty"),
    ("not_bvh", "hello world\n", r"line 1: not a BVH file: expected 'HIERARCHY', found 'hello'"),
    ("no_motion", TINY.split("MOTION")[0], r"no MOTION section"),
    ("truncated_rows", TINY.rsplit("\n", 2)[0] + "\n", r"truncated: only 1 frame line\(s\) .*'Frames:' says 2"),
    ("truncated_value", TINY[:-14], rf"line {_frame_line(2)}: frame 2 has 9 values, expected 12.*truncated"),
    ("extra_frame", TINY + TINY_LINES[-1] + "\n", r"has 3 frame line\(s\) .*'Frames:' says 2"),
    ("frames_disagree", TINY.replace("Frames: 2", "Frames: 3"), r"truncated: only 2 frame line\(s\).*says 3"),
    ("wrong_count", TINY.replace("1.5 2.5 3.5 10", "1.5 2.5 10"), rf"line {_frame_line(1)}: frame 1 has 11 values"),
    ("nan", TINY.replace("-170", "nan"), rf"line {_frame_line(2)}: frame 2, channel Leg\.rotation_euler\[1\] is nan"),
    ("inf", TINY.replace("0.5 180", "0.5 inf"), r"frame 2, channel Leg\.rotation_euler\[2\] is inf"),
    ("not_number", TINY.replace("-170", "1.#IND"),
     rf"line {_frame_line(2)}: frame 2, value 10 '1.#IND' is not a number"),
    ("unknown_channel", TINY.replace("Xrotation Zrotation", "Xrotation Wrotation"),
     r"line 9: unknown channel 'Wrotation' for joint 'Spine'"),
    ("channel_count", TINY.replace("CHANNELS 3 Xrotation", "CHANNELS 2 Xrotation"),
     r"line 9: CHANNELS of joint 'Spine' lists more names than its count 2"),
    ("repeated_channel", TINY.replace("Xrotation Zrotation Yrotation", "Xrotation Zrotation Xrotation"),
     r"line 9: channel 'Xrotation' repeated for joint 'Spine'"),
    ("bad_offset", TINY.replace("OFFSET 0.0 10.0 0.0", "OFFSET 0.0 ten 0.0"), r"line 8: OFFSET needs 3 numbers"),
    ("unclosed", TINY.replace("  }\n}\nMOTION", "  }\nMOTION"), r"1 block\(s\) not closed before MOTION"),
    ("duplicate_joint", TINY.replace("JOINT Leg", "JOINT Spine"), r"line 15: duplicate joint name 'Spine'"),
    ("no_frames_line", TINY.replace("Frames: 2", "Frames 2"), r"line \d+: expected 'Frames: <count>'"),
    ("bad_frame_time", TINY.replace("Frame Time: 0.04", "Frame Time: -1"), r"frame time must be a positive number"),
    ("zero_frames", TINY.replace("Frames: 2", "Frames: 0"), r"'Frames: 0', the clip has no frames"),
    ("stray_token", TINY.replace("  JOINT Leg", "  Bone Leg"), r"line 15: unexpected 'Bone' in the hierarchy"),
    ("frame_rate", TINY.replace("Frame Time: 0.04", "Frame Time: 1e-7"),
     r"'Frame Time: 1e-7': frame rate 1e\+07 fps is outside 1-1000 fps"),
    ("slow_rate", TINY.replace("Frame Time: 0.04", "Frame Time: 2"), r"frame rate 0.5 fps is outside 1-1000 fps"),
    ("huge_value", TINY.replace("-170", "1e300"),
     rf"line {_frame_line(2)}: frame 2, channel Leg\.rotation_euler\[1\] is 1e\+300, beyond the supported magnitude"),
    ("huge_offset", TINY.replace("OFFSET 0.0 10.0 0.0", "OFFSET 0.0 1e308 0.0"),
     r"line 8: OFFSET has a value beyond the supported magnitude 1e\+100"),
]


@pytest.mark.parametrize("case, text, message", BAD_TEXTS, ids=[case for case, _, _ in BAD_TEXTS])
def test_bad_text_raises_value_error_naming_file_and_problem(tmp_path, case, text, message):
    path = _write_text(tmp_path, text, f"{case}.bvh")
    with pytest.raises(ValueError, match=rf"BVH file '{re.escape(str(path))}'.*{message}"):
        read_bvh(path)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.bvh"
    with pytest.raises(ValueError, match=rf"BVH file '{re.escape(str(path))}': cannot be read"):
        read_bvh(path)


def test_directory_is_not_readable(tmp_path):
    with pytest.raises(ValueError, match=r"is not a regular file \(a folder\)"):
        read_bvh(tmp_path)


def test_non_regular_files_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.bvh"
    os.mkfifo(fifo)  # opening a FIFO for reading would wait for a writer forever
    with pytest.raises(ValueError, match=rf"'{re.escape(str(fifo))}': is not a regular file \(a FIFO\)"):
        read_bvh(fifo)
    with pytest.raises(ValueError, match=r"'/dev/zero': is not a regular file \(a character device\)"):
        read_bvh("/dev/zero")


def test_binary_file(tmp_path):
    path = tmp_path / "binary.bvh"
    path.write_bytes(b"HIERARCHY\n\x00\x01\x02\xff")
    with pytest.raises(ValueError, match=rf"'{re.escape(str(path))}': is binary \(NUL byte at offset 10\)"):
        read_bvh(path)
    path.write_bytes(b"HIERARCHY\nROOT \xff\xfe\n")
    with pytest.raises(ValueError, match="is not UTF-8 text"):
        read_bvh(path)


# --- real files (development data; skipped when absent) ----------------------------------------

@pytest.mark.skipif(not os.path.isdir(MOCAP), reason="real mocap clips not present")
def test_real_files_parse_with_readme_counts():
    paths = sorted(glob.glob(os.path.join(MOCAP, "**", "*.bvh"), recursive=True))
    assert len(paths) == len(README_COUNTS)
    start = time.perf_counter()
    for path in paths:
        motion = read_bvh(path)
        frames, joints = README_COUNTS[motion.name]
        assert (motion.n_frames, motion.skeleton.n_bones, motion.n_channels) == (frames, joints, 3 * joints + 3)
        assert motion.fps == 120.0
    assert time.perf_counter() - start < 5.0


def test_with_identity_rest_inverts_a_rest_rotated_armature_and_its_axes():
    """Blender's BVH importer keys R = Q^T R_bvh Q and loc = Q^T loc_bvh on rest Q, then turns the rest by its
    axis conversion G; with_identity_rest(axes=G^T) gives the file's own values back."""
    clip = synthetic.make_motion("walk", n_frames=30, seed=1)
    skeleton = clip.skeleton
    rests = Rotation.random(skeleton.n_bones, random_state=3).as_matrix()
    turn = kinematics.euler_to_matrix(np.deg2rad([90.0, 0.0, 0.0]), "XYZ")  # Y up -> Z up
    values = clip.values.copy()
    for bone, name in enumerate(skeleton.bone_names):
        order, q = skeleton.rotation_orders[bone], rests[bone]
        rotation = [k for k, c in enumerate(clip.channels) if c.bone == name and c.property == "rotation_euler"]
        local = q.T @ kinematics.euler_to_matrix(values[:, rotation], order) @ q
        values[:, rotation] = kinematics.matrix_to_euler(local, order)
        location = [k for k, c in enumerate(clip.channels) if c.bone == name and c.property == "location"]
        if location:
            values[:, location] = values[:, location] @ q
    rest = np.tile(np.eye(4), (skeleton.n_bones, 1, 1))
    rest[:, :3, :3] = turn @ rests
    rest[:, :3, 3] = skeleton.rest_matrices[:, :3, 3] @ turn.T
    armature = type(clip)(clip.name, values, clip.channels, clip.fps,
                          Skeleton(skeleton.bone_names, skeleton.parents, rest, skeleton.rotation_orders))
    back = with_identity_rest(armature, axes=turn.T)
    np.testing.assert_allclose(back.skeleton.rest_matrices, skeleton.rest_matrices, atol=1e-12)
    np.testing.assert_allclose(back.values, clip.unwrapped().values, atol=1e-9)
    np.testing.assert_allclose(parse_bvh(format_bvh(back), "back").values, clip.values, atol=1e-5)
    with pytest.raises(ValueError, match="axes must be a 3 x 3 rotation"):
        with_identity_rest(armature, axes=np.ones((3, 3)))


# --- what Blender's importer reads (io_anim_bvh reads the hierarchy line by line) -----------------

@pytest.mark.parametrize("text, problem", [
    ("\ufeff" + TINY, "UTF-8 byte-order mark"),
    (TINY.replace("ROOT Hips\n{", "ROOT Hips {"), "line 2: a brace shares its line"),
    (TINY.replace("  JOINT Leg\n  {", "  JOINT Leg\n\n  {   "), None),  # blank lines and spaces are fine
    (TINY.replace("      OFFSET 0 -8 0\n    }", "      OFFSET 0 -8 0 }"), "End is not followed by '{', OFFSET and }"),
    (TINY.replace("CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS 2 Xrotation Zrotation"),
     "joint 'Spine' has 2 rotation channels, not 3"),
    (TINY.replace("\n", "\r\n"), None),
    (TINY.replace("MOTION\n", "MOTION Frames: 2\n", 1), "MOTION shares its line"),
])
def test_blender_layout_problem_names_what_blender_would_misread(text, problem):
    found = bvh.blender_layout_problem(text.replace("\r\n", "\n"))
    assert found == problem if problem is None else problem in found


def test_files_blender_misreads_still_read_here_and_say_so(tmp_path):
    expected = read_bvh(_write_text(tmp_path, TINY, "plain.bvh"))
    assert expected.metadata["blender_layout_problem"] is None
    for name, text in (("bom.bvh", "\ufeff" + TINY), ("brace.bvh", TINY.replace("ROOT Hips\n{", "ROOT Hips {"))):
        motion = read_bvh(_write_text(tmp_path, text, name))
        np.testing.assert_array_equal(motion.values, expected.values)
        assert motion.skeleton.bone_names == expected.skeleton.bone_names
        assert motion.metadata["blender_layout_problem"]
        written = tmp_path / f"normalised-{name}"
        write_bvh(motion, written)  # the copy handed to Blender instead
        assert bvh.blender_layout_problem(written.read_text()) is None
