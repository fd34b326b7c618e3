"""core.acclaim: ASF/AMC parsing, the Acclaim forward kinematics, and its Motion for Blender."""

import numpy as np
import pytest

from core import acclaim, kinematics
from core.motion import Channel

SIN20, COS20 = float(np.sin(np.radians(20.0))), float(np.cos(np.radians(20.0)))

# Seven bones: a bone without dof (hip), 1-dof (tibia, hand), 2-dof in a non-XYZ order (spine),
# axes with several orders, directions along a C axis (femur, arm) and not (tibia, head),
# and 'head' listed before its parent 'spine'.
ASF = f"""# test skeleton
:version 1.10
:name TestBody
:units
  mass 1.0
  length 0.45
  angle deg
:documentation
  made by the test
:root
   order TX TY TZ RZ RY RX
   axis ZYX
   position 1 2 3
   orientation 10 -5 15
:bonedata
  begin
     id 1
     name hip
     direction 0.6 -0.8 0
     length 2
     axis 0 0 0  XYZ
  end
  begin
     id 2
     name femur
     direction {SIN20!r} {-COS20!r} 0
     length 5
     axis 0 0 20  XYZ
    dof rx ry rz
    limits (-160.0 20.0)
           (-70.0 70.0)
           (-60.0 70.0)
  end
  begin
     id 3
     name tibia
     direction 0.6 -0.8 0
     length 4.5
     axis 0 0 20 XYZ
    dof rx
    limits (-10.0 170.0)
  end
  begin
     id 7
     name head
     direction 0 0.8 0.6
     length 1.5
     axis 5 0 -5 XYZ
    dof rx ry rz
  end
  begin
     id 4
     name spine
     direction 0 1 0
     length 3
     axis 10 -20 30 ZYX
    dof rz rx
    limits (-30 30) (-20 45)
  end
  begin
     id 5
     name arm
     direction 1 0 0
     length 4
     axis 180 -30 -90 XYZ
    dof rx ry rz
  end
  begin
     id 6
     name hand
     direction 1 0 0
     length 1
     axis 0 90 90 XYZ
    dof ry
  end
:hierarchy
  begin
    root hip spine
    hip femur
    femur tibia
    spine arm head
    arm hand
  end
"""

BONE_ORDER = ("hip", "femur", "tibia", "spine", "arm", "hand", "head")  # head moved after its parent
DOF = {"root": ("tx", "ty", "tz", "rz", "ry", "rx"), "hip": (), "femur": ("rx", "ry", "rz"),
       "tibia": ("rx",), "spine": ("rz", "rx"), "head": ("rx", "ry", "rz"), "arm": ("rx", "ry", "rz"),
       "hand": ("ry",)}
AMC_ORDER = ("root", "spine", "head", "arm", "hand", "femur", "tibia")
N_FRAMES = 6


def amc_values(n_frames=N_FRAMES, seed=0):
    """{joint: (n_frames, n_dof)} as written to the AMC [ASF units, deg]; the root turns past 360 deg."""
    rng = np.random.default_rng(seed)
    values = {name: rng.uniform(-60, 60, (n_frames, len(dof))) for name, dof in DOF.items()}
    values["root"][:, :3] = rng.uniform(-10, 10, (n_frames, 3))
    values["root"][:, 4] = np.linspace(0, 420, n_frames)  # ry winds beyond 360
    return values


def amc_text(values, order=AMC_ORDER, first=1, header=":FULLY-SPECIFIED\n:DEGREES\n"):
    lines = ["# written by the test", header.rstrip("\n")] if header else []
    n_frames = values["root"].shape[0]
    for frame in range(n_frames):
        lines.append(str(first + frame))
        for name in order:
            lines.append(" ".join([name] + [repr(float(v)) for v in values[name][frame]]))
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def skeleton():
    return acclaim.parse_asf(ASF)


@pytest.fixture(scope="module")
def values():
    return amc_values()


@pytest.fixture(scope="module")
def motion(skeleton, values):
    return acclaim.parse_amc(amc_text(values), skeleton)


# --- reference forward kinematics: one frame, one bone at a time, plain matrices --------------------

def rot(axis, degrees):
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def applied_in_order(pairs):
    """Rotations applied one after the other: the first pair acts first."""
    matrix = np.eye(3)
    for axis, degrees in pairs:
        matrix = rot(axis, degrees) @ matrix
    return matrix


ASF_BONES = {  # name: (parent, direction, length, axis angles, axis order)
    "hip": ("root", (0.6, -0.8, 0), 2, (0, 0, 0), "xyz"),
    "femur": ("hip", (SIN20, -COS20, 0), 5, (0, 0, 20), "xyz"),
    "tibia": ("femur", (0.6, -0.8, 0), 4.5, (0, 0, 20), "xyz"),
    "spine": ("root", (0, 1, 0), 3, (10, -20, 30), "zyx"),
    "head": ("spine", (0, 0.8, 0.6), 1.5, (5, 0, -5), "xyz"),
    "arm": ("spine", (1, 0, 0), 4, (180, -30, -90), "xyz"),
    "hand": ("arm", (1, 0, 0), 1, (0, 90, 90), "xyz"),
}


def reference_fk(values, frame):
    """{joint: (start, end)} by the ASF definition, written out for one frame."""
    def axis_matrix(angles, order):
        return applied_in_order((a, angles["xyz".index(a)]) for a in order)

    row = dict(zip(DOF["root"], values["root"][frame]))
    c = axis_matrix((10, -5, 15), "zyx")
    world = {"root": c @ applied_in_order((d[1], row[d]) for d in DOF["root"] if d[0] == "r") @ c.T}
    root_position = np.array([1.0, 2, 3]) + [row["tx"], row["ty"], row["tz"]]
    placed = {"root": (root_position, root_position)}
    for name in BONE_ORDER:
        parent, direction, length, angles, order = ASF_BONES[name]
        c = axis_matrix(angles, order)
        m = applied_in_order((d[1], v) for d, v in zip(DOF[name], values[name][frame]))
        world[name] = world[parent] @ c @ m @ c.T
        start = placed[parent][1]
        placed[name] = (start, start + world[name] @ np.array(direction, dtype=float) * length)
    return placed


# --- ASF ---------------------------------------------------------------------------------------

def test_parse_asf_fields(skeleton):
    assert skeleton.name == "TestBody" and skeleton.version == "1.10"
    assert skeleton.units == acclaim.AcclaimUnits(mass=1.0, length=0.45, angle="deg")
    assert skeleton.documentation == "made by the test"
    root = skeleton.root
    assert root.order == DOF["root"] and root.axis_order == "ZYX"
    np.testing.assert_array_equal(root.position, [1, 2, 3])
    np.testing.assert_array_equal(root.orientation, np.deg2rad([10, -5, 15]))
    assert skeleton.bone_names == BONE_ORDER
    assert skeleton.joint_names == ("root",) + BONE_ORDER
    for bone in skeleton.bones:
        parent, direction, length, angles, order = ASF_BONES[bone.name]
        assert (skeleton.bones[bone.parent].name if bone.parent >= 0 else "root") == parent
        np.testing.assert_array_equal(bone.direction, direction)
        assert bone.length == length
        np.testing.assert_array_equal(bone.axis, np.deg2rad(angles))
        assert bone.axis_order == order.upper()
        assert bone.dof == DOF[bone.name]
        assert bone.limits.shape == (len(bone.dof), 2)
    assert [b.id for b in skeleton.bones] == [1, 2, 3, 4, 5, 6, 7]
    np.testing.assert_array_equal(skeleton.bone("femur").limits, np.deg2rad([[-160, 20], [-70, 70], [-60, 70]]))
    np.testing.assert_array_equal(skeleton.bone("spine").limits, np.deg2rad([[-30, 30], [-20, 45]]))
    assert np.isinf(skeleton.bone("head").limits).all()
    np.testing.assert_array_equal(skeleton.joint_parents, [-1, 0, 1, 2, 0, 4, 5, 4])


def test_parse_asf_from_path_and_radians(tmp_path):
    path = tmp_path / "body.asf"
    path.write_text(ASF)
    from_path = acclaim.parse_asf(path)
    assert from_path.source == str(path) and from_path.bone_names == BONE_ORDER
    radians = acclaim.parse_asf(ASF.replace("angle deg", "angle rad"))
    np.testing.assert_array_equal(radians.bone("femur").axis, [0, 0, 20])
    assert acclaim.metres_per_unit(from_path) == pytest.approx(0.0254 / 0.45)


# --- AMC ---------------------------------------------------------------------------------------

def test_parse_amc_values(motion, values):
    np.testing.assert_array_equal(motion.frames, np.arange(1, N_FRAMES + 1))
    assert motion.angle_unit == "deg" and motion.fully_specified
    assert set(motion.values) == set(DOF)
    for name, dof in DOF.items():
        expected = values[name].copy()
        rotations = [i for i, d in enumerate(dof) if d[0] == "r"]
        expected[:, rotations] = np.deg2rad(expected[:, rotations])
        np.testing.assert_array_equal(motion.values[name], expected)
    assert motion.values["hip"].shape == (N_FRAMES, 0)


def test_parse_amc_line_path_equals_bulk(skeleton, values, monkeypatch):
    text = amc_text(values)
    bulk = acclaim.parse_amc(text, skeleton)
    monkeypatch.setattr(acclaim.amc, "_amc_bulk", lambda body, dof: None)
    lines = acclaim.parse_amc(text, skeleton)
    for name in DOF:
        np.testing.assert_array_equal(lines.values[name], bulk.values[name])


def test_parse_amc_irregular_layouts(skeleton, values, motion):
    # bone order changing between frames, a no-dof bone listed, comments, radians, frames from 0
    text = amc_text(values, order=AMC_ORDER[::-1] + ("hip",), first=0, header=":FULLY-SPECIFIED\n:RADIANS\n")
    lines = text.splitlines()
    lines.insert(12, "# a comment between frames")
    swapped = acclaim.parse_amc("\n".join(lines), skeleton)
    np.testing.assert_array_equal(swapped.frames, np.arange(N_FRAMES))
    assert swapped.angle_unit == "rad"
    np.testing.assert_array_equal(swapped.values["femur"], values["femur"])
    mixed = amc_text({k: v[:3] for k, v in values.items()}) + amc_text(
        {k: v[3:] for k, v in values.items()}, order=AMC_ORDER[::-1], first=4, header="")
    np.testing.assert_array_equal(acclaim.parse_amc(mixed, skeleton).values["arm"], motion.values["arm"])


# --- forward kinematics -------------------------------------------------------------------------

def test_forward_kinematics_matches_reference_chain(skeleton, motion, values):
    pose = acclaim.forward_kinematics(skeleton, motion)
    assert pose.starts.shape == pose.ends.shape == (N_FRAMES, 8, 3)
    for frame in range(N_FRAMES):
        reference = reference_fk(values, frame)
        for joint, name in enumerate(skeleton.joint_names):
            np.testing.assert_allclose(pose.starts[frame, joint], reference[name][0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(pose.ends[frame, joint], reference[name][1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(acclaim.joint_positions(skeleton, motion), pose.starts)
    scaled = acclaim.joint_positions(skeleton, motion, scale=0.25)
    np.testing.assert_allclose(scaled, 0.25 * pose.starts, rtol=0, atol=1e-12)


def test_rest_pose_is_the_asf_rest_pose(skeleton):
    zero = acclaim.parse_amc(amc_text({k: np.zeros((1, len(d))) for k, d in DOF.items()}), skeleton)
    pose = acclaim.forward_kinematics(skeleton, zero)
    np.testing.assert_allclose(pose.rotations[0], np.broadcast_to(np.eye(3), (8, 3, 3)), atol=1e-15)
    rest = acclaim.armature_rest(skeleton)
    np.testing.assert_allclose(rest.skeleton.rest_matrices[:, :3, 3], pose.starts[0], atol=1e-12)
    np.testing.assert_allclose(rest.tails[1:], pose.ends[0, 1:], atol=1e-12)


# --- armature and Motion for Blender -------------------------------------------------------------

def test_armature_rest_frames(skeleton):
    rest = acclaim.armature_rest(skeleton, scale=2.0)
    matrices = rest.skeleton.rest_matrices
    assert rest.skeleton.bone_names == skeleton.joint_names
    for joint in range(1, 8):
        frame = matrices[joint, :3, :3]
        np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)
        y = rest.tails[joint] - matrices[joint, :3, 3]
        np.testing.assert_allclose(frame[:, 1], y / np.linalg.norm(y), atol=1e-12)
    # femur: direction = -C_y, so the rest frame is C with Y and Z negated and keys (rx, -ry, -rz) as XYZ
    c = rot("z", 20)
    np.testing.assert_allclose(matrices[2, :3, :3], c * [1, -1, -1], atol=1e-12)
    assert rest.skeleton.rotation_orders[2] == "XYZ"
    assert rest.skeleton.rotation_orders[0] == "ZYX"  # the root's RZ RY RX
    assert rest.connected.tolist() == [False, False, True, True, False, True, True, True]  # root's children not
    assert acclaim.armature_rest(skeleton, rotation_order="YZX").skeleton.rotation_orders == ("YZX",) * 8


@pytest.mark.parametrize("rotation_order", [None, "ZXY"])
def test_motion_reproduces_forward_kinematics(skeleton, motion, rotation_order):
    scale = acclaim.metres_per_unit(skeleton)
    clip = acclaim.to_motion(skeleton, motion, scale=scale, rotation_order=rotation_order, name="clip")
    assert clip.name == "clip" and clip.fps == 120.0 and clip.n_frames == N_FRAMES
    bones_with_channels = {c.bone for c in clip.channels}
    assert bones_with_channels == {"root", "femur", "tibia", "spine", "head", "arm", "hand"}
    expected = acclaim.joint_positions(skeleton, motion, scale=scale)
    np.testing.assert_allclose(kinematics.joint_positions(clip), expected, rtol=0, atol=1e-12)
    rotations = clip.values[:, clip.rotation_mask]
    assert np.abs(np.diff(rotations, axis=0)).max() < np.pi  # continuous (root ry winds past 360)


def test_native_channels_are_the_dofs(skeleton, motion):
    clip = acclaim.to_motion(skeleton, motion)
    femur = clip.values[:, clip.channel_indices([Channel("femur", "rotation_euler", i) for i in range(3)])]
    np.testing.assert_allclose(femur, motion.values["femur"] * [1, -1, -1], atol=1e-12)
    root = clip.values[:, clip.channel_indices([Channel("root", "location", i) for i in range(3)])]
    c = kinematics.euler_to_matrix(skeleton.root.orientation, "ZYX")
    np.testing.assert_allclose(root, motion.values["root"][:, :3] @ c, atol=1e-12)


# --- bad input ---------------------------------------------------------------------------------

def line_of(text, needle):
    """1-based number of the first line of ``text`` containing ``needle``."""
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


def at(frame, bone=None):
    """0-based index of a frame's number line (or of ``bone``'s line in it) in ``amc_text``'s output."""
    start = 3 + (1 + len(AMC_ORDER)) * (frame - 1)
    return start if bone is None else start + 1 + AMC_ORDER.index(bone)


@pytest.mark.parametrize("old, new, words", [
    (":bonedata", ":bonedatas", ["no :bonedata section"]),
    (":hierarchy\n  begin\n    root hip spine\n    hip femur\n    femur tibia\n    spine arm head\n"
     "    arm hand\n  end\n", "", ["no :hierarchy section"]),
    ("    arm hand\n", "    arm hand foot\n", ["unknown bone 'foot'", f"line {line_of(ASF, 'arm hand')}"]),
    ("    arm hand\n", "    arm hand\n    spine hand\n", ["'hand' has two parents"]),
    ("    arm hand\n", "", ["'hand' is not connected to the root"]),
    ("    limits (-10.0 170.0)", "    limits (-10.0 170.0) (0 1)", ["1 dof but 4 limit values"]),
    ("    dof ry\n", "    dof rw\n", ["dof 'rw'", f"line {line_of(ASF, 'dof ry')}"]),
    ("     length 4.5\n", "", ["bone 'tibia' has no length"]),
    ("     length 4.5\n", "     length nan\n", ["NaN", f"line {line_of(ASF, 'length 4.5')}"]),
    ("  angle deg", "  angle grad", ["unknown angle unit"]),
    ("  end\n:hierarchy", "\n:hierarchy", ["has no 'end'"]),
    ("   order TX TY TZ RZ RY RX\n", "", ["root has no 'order'"]),
    # extremes: each named against the ASF file and its line, with the limit the BVH reader shares
    ("     id 1\n", "     id inf\n", ["bone id is inf", "1e+100", f"line {line_of(ASF, 'id 1')}"]),
    ("     id 1\n", "     id 1.5\n", ["whole number"]),
    ("position 1 2 3", "position 1e308 2 3", ["root position is 1e+308", f"line {line_of(ASF, 'position 1 2 3')}"]),
    ("orientation 10 -5 15", "orientation inf -5 15", ["root orientation is inf"]),
    ("     length 4.5\n", "     length 1e101\n", ["bone length is 1e+101"]),
    ("    limits (-10.0 170.0)", "    limits (-10.0 1e300)", ["bone limits is 1e+300"]),
])
def test_bad_asf(tmp_path, old, new, words):
    assert old in ASF
    path = tmp_path / "bad.asf"
    path.write_text(ASF.replace(old, new, 1))
    with pytest.raises(ValueError) as info:
        acclaim.parse_asf(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message


def test_bad_asf_files(tmp_path):
    empty = tmp_path / "empty.asf"
    empty.write_text("  \n# nothing\n")
    with pytest.raises(ValueError, match="empty.asf'.*is empty"):
        acclaim.parse_asf(empty)
    binary = tmp_path / "binary.asf"
    binary.write_bytes(b":version 1.10\n\x00\x01\x02")
    with pytest.raises(ValueError, match="binary"):
        acclaim.parse_asf(binary)
    with pytest.raises(ValueError, match="cannot be read"):
        acclaim.parse_asf(tmp_path / "missing.asf")


def frame_lines(values):
    text = amc_text(values)
    return text, text.splitlines()


@pytest.mark.parametrize("edit, words", [
    (lambda ls: ls.__setitem__(at(1, "arm"), "leg 1 2 3"),
     ["frame 1 names bone 'leg'", "does not have", f"line {at(1, 'arm') + 1}"]),
    (lambda ls: ls.__setitem__(at(3, "tibia"), "tibia 1 2"),
     ["'tibia' has 2 values in frame 3, expected 1 (rx)", f"line {at(3, 'tibia') + 1}"]),
    (lambda ls: ls.__setitem__(at(4), "5"), ["frame number 5 follows frame 3", f"line {at(4) + 1}"]),
    (lambda ls: ls.__setitem__(at(3, "tibia"), "tibia nan"), ["NaN", "frame 3", f"line {at(3, 'tibia') + 1}"]),
    (lambda ls: ls.__setitem__(at(2, "arm"), "arm 1 2.0.0 3"), ["not a number", f"line {at(2, 'arm') + 1}"]),
    (lambda ls: ls.__delitem__(slice(-2, None)), ["frame 6 has no line for bone 'femur'", "truncated"]),
    (lambda ls: ls.__setitem__(at(2, "head"), ls[at(2, "spine")]), ["frame 2 gives bone 'spine' twice"]),
    (lambda ls: ls.__setitem__(2, ":POSITIONS"), ["unknown keyword ':POSITIONS'", "line 3"]),
    (lambda ls: ls.__setitem__(at(2, "tibia"), "tibia 1e300"),
     ["beyond the supported magnitude 1e+100", "frame 2", f"line {at(2, 'tibia') + 1}"]),
    (lambda ls: ls.__setitem__(at(1, "root"), "root 1e308 0 0 0 0 0"), ["beyond the supported magnitude", "frame 1"]),
])
def test_bad_amc(tmp_path, skeleton, values, edit, words):
    _, lines = frame_lines(values)
    edit(lines)
    path = tmp_path / "bad.amc"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError) as info:
        acclaim.parse_amc(path, skeleton)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message


def test_bad_amc_files(tmp_path, skeleton):
    empty = tmp_path / "empty.amc"
    empty.write_text("")
    with pytest.raises(ValueError, match="no frames"):
        acclaim.parse_amc(empty, skeleton)
    header_only = tmp_path / "header.amc"
    header_only.write_text(":FULLY-SPECIFIED\n:DEGREES\n")
    with pytest.raises(ValueError, match="header.amc'.*no frames"):
        acclaim.parse_amc(header_only, skeleton)
    binary = tmp_path / "binary.amc"
    binary.write_bytes(b":FULLY-SPECIFIED\n1\nroot \x00\x00")
    with pytest.raises(ValueError, match="binary"):
        acclaim.parse_amc(binary, skeleton)
    with pytest.raises(ValueError, match="expected a frame number"):
        acclaim.parse_amc(":DEGREES\nroot 1 2 3 4 5 6\n", skeleton)


def test_open_limits_may_be_infinite():
    skeleton = acclaim.parse_asf(ASF.replace("    limits (-10.0 170.0)", "    limits (-inf inf)", 1))
    assert np.isinf(skeleton.bone("tibia").limits).all()


def test_stretch_dof_is_refused_for_blender():
    text = ASF.replace("    dof ry\n", "    dof ry l\n")
    skeleton = acclaim.parse_asf(text)
    values = amc_values(2)
    values["hand"] = np.array([[10.0, 0.5], [20.0, 0.0]])
    motion = acclaim.parse_amc(amc_text(values), skeleton)
    pose = acclaim.forward_kinematics(skeleton, motion)
    hand = skeleton.joint_names.index("hand")
    assert np.linalg.norm(pose.ends[0, hand] - pose.starts[0, hand]) == pytest.approx(1.5)
    with pytest.raises(ValueError, match="stretches"):
        acclaim.to_motion(skeleton, motion)
