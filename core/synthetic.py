"""Sample motion groups made by the project: one action by several synthetic performers.

A CMU-Daz-like skeleton (29 joints, centimetres, Y up, facing +Z, the performer's left
on +X, arms hanging in the rest pose) is animated procedurally per performer: different
proportions, timing (cadence, a smooth non-linear time warp, clip length) and style
(amplitudes, lean, phases, small smooth noise). Deterministic for a seed; vectorised over
frames (loops only over bones and performers).

The root's translation is not scripted: after the joint angles are made, the lowest
foot contact points are kept on the floor (y = 0) and the supporting foot is kept from
sliding, which gives the forward travel and the vertical bobbing of the walk.

Rotation sign conventions of this skeleton (identity rest axes, limbs pointing down):
``-X`` on a thigh or shoulder swings the limb forward, ``+X`` on a shin bends the knee,
``-X`` on a forearm bends the elbow, ``+X`` on the abdomen leans the torso forward.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .bvh import write_bvh
from .kinematics import pose_transforms
from .motion import LOCATION, ROTATION, Channel, Motion, Skeleton

ACTIONS = ("walk", "push", "lift")
SEGMENTS = ("torso", "head", "shoulders", "upper_arm", "forearm", "hand", "pelvis", "thigh", "shin", "foot")
DEFAULT_FRAME_RANGE = (150, 260)  # [frames] at 30 fps; scaled with the frame rate
STANDING_HIP_HEIGHT = 90.0  # [cm] for proportions 1.0
CONSTANT_BONES = ("leftEye", "rightEye", "lCollar", "rCollar", "lThumb1", "rThumb1", "lIndex1", "rIndex1",
                  "lButtock", "rButtock")

_ACTION_CODES = {action: code for code, action in enumerate(ACTIONS)}
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
_CONTACT_SOFTNESS = 0.5  # [cm] softness of the soft minimum over foot contact points


# ---------------------------------------------------------------------------------------------
# Skeleton
# ---------------------------------------------------------------------------------------------

def make_skeleton(proportions: float | Mapping[str, float] = 1.0, *, rotation_order: str = "YXZ",
                  root_rotation_order: str = "XYZ") -> Skeleton:
    """A 29-joint CMU-Daz-like skeleton in centimetres, standing on the floor (y = 0).

    Parameters
    ----------
    proportions : float or mapping
        One scale for the whole body, or a scale per segment of :data:`SEGMENTS`
        (missing segments 1.0; key ``"overall"`` multiplies all).
    rotation_order, root_rotation_order : str
        Blender Euler orders of the joints and of ``hip``; the defaults are CMU's BVH
        "Zrotation Xrotation Yrotation" and "Zrotation Yrotation Xrotation".

    Returns
    -------
    Skeleton
        Identity rest rotations; ``hip`` head at (0, hip height, 0), 90 for proportions 1.
    """
    table = _bone_table(_segment_scales(proportions))
    names = tuple(name for name, _, _ in table)
    parents = np.array([-1 if parent is None else names.index(parent) for _, parent, _ in table])
    heads = np.zeros((len(table), 3))
    for index, (_, _, offset) in enumerate(table):
        heads[index] = offset + (heads[parents[index]] if parents[index] >= 0 else 0.0)
    rest = np.tile(np.eye(4), (len(table), 1, 1))
    rest[:, :3, 3] = heads
    orders = tuple(root_rotation_order if parent < 0 else rotation_order for parent in parents)
    return Skeleton(names, parents, rest, orders)


def _segment_scales(proportions) -> dict[str, float]:
    if isinstance(proportions, Mapping):
        unknown = sorted(set(proportions) - set(SEGMENTS) - {"overall"})
        if unknown:
            raise ValueError(f"unknown body segment(s) {unknown}; expected some of {SEGMENTS + ('overall',)}")
        overall = float(proportions.get("overall", 1.0))
        scales = {segment: overall * float(proportions.get(segment, 1.0)) for segment in SEGMENTS}
    else:
        scales = dict.fromkeys(SEGMENTS, float(proportions))
    bad = [segment for segment, scale in scales.items() if not (np.isfinite(scale) and scale > 0)]
    if bad:
        raise ValueError(f"segment scale of {bad[0]!r} must be a positive number, got {scales[bad[0]]}")
    return scales


def _leg_heights(s: Mapping[str, float]) -> tuple[float, float, float]:
    """(hip height, ankle height, toe-joint height) of the standing skeleton [cm]."""
    ankle, toe = 6.0 * s["foot"], 2.0 * s["foot"]
    return 2.0 * s["pelvis"] + 42.0 * s["thigh"] + 40.0 * s["shin"] + ankle, ankle, toe


def _bone_table(s: Mapping[str, float]) -> list[tuple[str, str | None, np.ndarray]]:
    """(name, parent, OFFSET from the parent's head) in depth-first order."""
    hip_height, ankle, toe = _leg_heights(s)
    t, h = s["torso"], s["head"]
    rows = [("hip", None, (0.0, hip_height, 0.0)), ("abdomen", "hip", (0.0, 9.0 * t, -0.5 * t)),
            ("chest", "abdomen", (0.0, 12.0 * t, -0.5 * t)), ("neck", "chest", (0.0, 21.0 * t, -2.0 * t)),
            ("head", "neck", (0.0, 7.0 * h, 1.0 * h)), ("leftEye", "head", (3.2 * h, 8.0 * h, 8.0 * h)),
            ("rightEye", "head", (-3.2 * h, 8.0 * h, 8.0 * h))]
    for side, sign in (("l", 1.0), ("r", -1.0)):
        hand = s["hand"]
        rows += [(f"{side}Collar", "chest", (sign * 3.0 * s["shoulders"], 18.0 * t, -3.0 * t)),
                 (f"{side}Shldr", f"{side}Collar", (sign * 13.0 * s["shoulders"], -2.0 * t, 0.0)),
                 (f"{side}ForeArm", f"{side}Shldr", (0.0, -28.0 * s["upper_arm"], 0.0)),
                 (f"{side}Hand", f"{side}ForeArm", (0.0, -25.0 * s["forearm"], 0.5 * s["forearm"])),
                 (f"{side}Thumb1", f"{side}Hand", (sign * 1.5 * hand, -3.0 * hand, 2.5 * hand)),
                 (f"{side}Index1", f"{side}Hand", (sign * 0.8 * hand, -9.0 * hand, 1.5 * hand))]
    for side, sign in (("l", 1.0), ("r", -1.0)):
        rows += [(f"{side}Buttock", "hip", (sign * 8.5 * s["pelvis"], 1.0 * s["pelvis"], 0.0)),
                 (f"{side}Thigh", f"{side}Buttock", (0.0, -3.0 * s["pelvis"], 0.0)),
                 (f"{side}Shin", f"{side}Thigh", (0.0, -42.0 * s["thigh"], 0.0)),
                 (f"{side}Foot", f"{side}Shin", (0.0, -40.0 * s["shin"], 0.0)),
                 (f"{side}Toe", f"{side}Foot", (0.0, toe - ankle, 11.0 * s["foot"]))]
    return [(name, parent, np.array(offset, dtype=np.float64)) for name, parent, offset in rows]


_REFERENCE_OFFSETS = {"Eye": (3.2, 8.0, 8.0), "Thumb1": (1.5, -3.0, 2.5), "Index1": (0.8, -9.0, 1.5),
                      "Toe": (0.0, -4.0, 11.0)}


def _end_sites(skeleton: Skeleton) -> dict[str, tuple[tuple[float, float, float], ...]]:
    """End Site offsets of the leaf joints (for drawing; scaled like the bone before them)."""
    heads = skeleton.rest_matrices[:, :3, 3]
    sites = {}
    for name, direction in (("Eye", (0.0, 0.0, 1.5)), ("Thumb1", (0.0, -2.5, 2.0)), ("Index1", (0.0, -4.0, 0.0)),
                            ("Toe", (0.0, 0.0, 5.0))):
        for prefix in (("left", "right") if name == "Eye" else ("l", "r")):
            bone = skeleton.bone_index(prefix + name)
            parent_offset = np.linalg.norm(heads[bone] - heads[skeleton.parents[bone]])
            scale = parent_offset / np.linalg.norm(_REFERENCE_OFFSETS[name])
            sites[prefix + name] = (tuple(float(v) * scale for v in direction),)
    return sites


# ---------------------------------------------------------------------------------------------
# Performers
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Style:
    """One performer's random draws: proportions, timing and style (angles in [deg], times in [s])."""

    proportions: dict
    cycle: float          # gait cycle (two steps) [s]
    warp_amplitude: float  # relative rate change of the time warp
    warp_phase: float
    warp_power: float     # exponent of the time warp for the non-periodic actions
    phase: float          # gait phase at frame 0 [rad]
    hip: float
    knee: float
    ankle: float
    arm: float
    elbow: float
    lean: float
    pelvis: float
    reach: float
    bend: float
    timing: np.ndarray    # (4,) shifts of the action's key times (fractions of the clip)
    noise: float


def _draw_style(rng: np.random.Generator, spread: float) -> _Style:
    """``spread`` in [0, 1) places the performer's overall size in the group's range."""
    overall = 0.9 + 0.2 * spread
    proportions = {segment: float(overall * rng.uniform(0.95, 1.05)) for segment in SEGMENTS}
    return _Style(proportions=proportions, cycle=rng.uniform(0.95, 1.25), warp_amplitude=rng.uniform(0.02, 0.06),
                  warp_phase=rng.uniform(0, 2 * np.pi), warp_power=rng.uniform(0.85, 1.15),
                  phase=rng.uniform(0, 2 * np.pi), hip=rng.uniform(20, 28), knee=rng.uniform(50, 62),
                  ankle=rng.uniform(10, 18), arm=rng.uniform(12, 28), elbow=rng.uniform(5, 20),
                  lean=rng.uniform(2, 8), pelvis=rng.uniform(3, 7), reach=rng.uniform(50, 65),
                  bend=rng.uniform(0.8, 1.0), timing=rng.uniform(-0.04, 0.04, size=4), noise=rng.uniform(0.3, 0.8))


def _group_spread(seed: int, action: str, performer: int) -> tuple[float, float]:
    """Two numbers in [0, 1) for size and length: a seeded start plus the golden-ratio sequence,
    so that the performers of a group are spread over the ranges and never coincide."""
    start = np.random.default_rng(np.random.SeedSequence([int(seed), _ACTION_CODES[action]])).uniform(size=2)
    return tuple(float(v) for v in np.mod(start + performer * _GOLDEN * np.array([1.0, 2.0]), 1.0))


def _frame_count(n_frames, fps: float, spread: float) -> int:
    """The clip length [frames]: fixed, or at ``spread`` in a (low, high) range (default scaled by fps / 30)."""
    if n_frames is None:
        n_frames = tuple(int(round(v * fps / 30.0)) for v in DEFAULT_FRAME_RANGE)
    if isinstance(n_frames, (tuple, list)):
        low, high = (int(v) for v in n_frames)
        if not 2 <= low <= high:
            raise ValueError(f"n_frames range {tuple(n_frames)} must be (low, high) with 2 <= low <= high")
        return low + int(spread * (high - low + 1))
    if int(n_frames) != n_frames or n_frames < 2:
        raise ValueError(f"n_frames must be an integer >= 2 or a (low, high) range, got {n_frames!r}")
    return int(n_frames)


# ---------------------------------------------------------------------------------------------
# Angle profiles [deg], one (n_frames, 3) array (X, Y, Z) per animated bone
# ---------------------------------------------------------------------------------------------

def _bump(phase: np.ndarray, centre: float, sharpness: float) -> np.ndarray:
    """Periodic bump in (0, 1], 1 at ``centre`` (von Mises shape)."""
    return np.exp(sharpness * (np.cos(phase - centre) - 1.0))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _bell(s: np.ndarray, rise: float, top: float, fall: float, end: float) -> np.ndarray:
    """0 before ``rise``, smoothly up to 1 at ``top``, 1 until ``fall``, smoothly down to 0 at ``end``."""
    return _smoothstep((s - rise) / (top - rise)) * (1.0 - _smoothstep((s - fall) / (end - fall)))


def _xyz(n_frames: int, x=0.0, y=0.0, z=0.0) -> np.ndarray:
    """(n_frames, 3) angles by axis from scalars or (n_frames,) arrays."""
    return np.column_stack([np.broadcast_to(np.asarray(v, dtype=np.float64), (n_frames,)) for v in (x, y, z)])


def _walk_angles(style: _Style, seconds: np.ndarray) -> dict[str, np.ndarray]:
    """Periodic gait: legs half a cycle apart, arms opposite to the legs, pelvis and torso counter-rotating."""
    n = seconds.size
    duration = max(seconds[-1], 1e-9)
    warped = seconds + style.warp_amplitude * duration / (2 * np.pi) * (
        np.sin(2 * np.pi * seconds / duration + style.warp_phase) - np.sin(style.warp_phase))
    left = 2 * np.pi * warped / style.cycle + style.phase
    angles = {"hip": _xyz(n, 0.5 * style.lean + 1.5 * np.sin(2 * left), -style.pelvis * np.sin(left),
                          3.0 * np.cos(left)),
              "abdomen": _xyz(n, 0.5 * style.lean + np.sin(2 * left), 0.5 * style.pelvis * np.sin(left)),
              "chest": _xyz(n, 0.5 * style.lean, 0.6 * style.pelvis * np.sin(left)),
              "neck": _xyz(n, -0.8 * style.lean, -0.5 * style.pelvis * np.sin(left)),
              "head": _xyz(n, -0.4 * style.lean - 0.8 * np.sin(2 * left))}
    for side, sign, phase in (("l", 1.0, left), ("r", -1.0, left + np.pi)):
        swing = _bump(phase, -0.05 * np.pi, 4.0)
        push_off = _bump(phase, -0.35 * np.pi, 6.0)
        angles[f"{side}Thigh"] = _xyz(n, -(style.hip * np.sin(phase) + 3.0), 0.0, sign * (1.0 + 1.5 * np.cos(phase)))
        angles[f"{side}Shin"] = _xyz(n, 5.0 + style.knee * swing + 12.0 * _bump(phase, 0.7 * np.pi, 6.0))
        angles[f"{side}Foot"] = _xyz(n, style.ankle * push_off - 8.0 * _bump(phase, 0.1 * np.pi, 3.0)
                                     - 6.0 * _bump(phase, 1.2 * np.pi, 4.0))
        angles[f"{side}Toe"] = _xyz(n, -20.0 * push_off)
        angles[f"{side}Shldr"] = _xyz(n, style.arm * np.sin(phase), sign * 3.0 * np.sin(phase), sign * 8.0)
        angles[f"{side}ForeArm"] = _xyz(n, -(8.0 + style.elbow * (1.0 - np.sin(phase)) / 2.0))
        angles[f"{side}Hand"] = _xyz(n, -5.0 - 3.0 * np.sin(phase))
    return angles


def _action_time(style: _Style, seconds: np.ndarray) -> np.ndarray:
    """Clip time mapped monotonically onto [0, 1] with a performer-specific non-linear warp."""
    u = seconds / max(seconds[-1], 1e-9)
    s = u ** style.warp_power
    return s + 1.5 * style.warp_amplitude * np.sin(2 * np.pi * s) / (2 * np.pi)


def _push_angles(style: _Style, seconds: np.ndarray) -> dict[str, np.ndarray]:
    """Stand, step forward with the right foot while raising both arms, push, step back, stand."""
    n, s = seconds.size, _action_time(style, seconds)
    k = style.timing
    reach = _bell(s, 0.15 + k[0], 0.38 + k[1], 0.62 + k[2], 0.85 + k[3])
    push = _bell(s, 0.36 + k[1], 0.48 + k[1], 0.58 + k[2], 0.66 + k[2])
    step_out = np.clip((s - 0.12 - k[0]) / (0.2 + k[1] - k[0]), 0.0, 1.0)  # 0 -> 1 while stepping forward
    step_back = np.clip((s - 0.66 - k[2]) / (0.2 + k[3] - k[2]), 0.0, 1.0)  # 0 -> 1 while stepping back
    stepped = _smoothstep(step_out) - _smoothstep(step_back)
    swing = np.sin(np.pi * step_out) + np.sin(np.pi * step_back)
    lean = (8.0 + 2.0 * style.lean) * reach
    angles = {"hip": _xyz(n, 0.3 * lean, -3.0 * stepped), "abdomen": _xyz(n, 0.4 * lean),
              "chest": _xyz(n, 0.4 * lean), "neck": _xyz(n, -0.5 * lean), "head": _xyz(n, -0.3 * lean),
              "rThigh": _xyz(n, -(22.0 * stepped + 20.0 * swing)),
              "rShin": _xyz(n, 5.0 + 10.0 * stepped + 40.0 * swing),
              "rFoot": _xyz(n, -10.0 * swing), "rToe": _xyz(n, 0.0),
              "lThigh": _xyz(n, 12.0 * stepped), "lShin": _xyz(n, 5.0 + 3.0 * stepped),
              "lFoot": _xyz(n, -6.0 * stepped), "lToe": _xyz(n, -8.0 * stepped)}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        angles[f"{side}Shldr"] = _xyz(n, -(style.reach * reach + 20.0 * push), -sign * 8.0 * reach,
                                      sign * (6.0 - 4.0 * reach))
        angles[f"{side}ForeArm"] = _xyz(n, -(10.0 + 85.0 * reach * (1.0 - 0.9 * push)))
        angles[f"{side}Hand"] = _xyz(n, -5.0 - 45.0 * push)
    return angles


def _lift_angles(style: _Style, seconds: np.ndarray) -> dict[str, np.ndarray]:
    """Stand, squat and reach down, pick up, stand up holding the object at the waist."""
    n, s = seconds.size, _action_time(style, seconds)
    k = style.timing
    down = _bell(s, 0.12 + k[0], 0.4 + k[1], 0.52 + k[2], 0.82 + k[3])
    hold = _smoothstep((s - 0.45 - k[2]) / 0.2)
    depth = style.bend * down
    lean = (15.0 + 2.0 * style.lean) * depth
    angles = {"hip": _xyz(n, 0.6 * lean), "abdomen": _xyz(n, 0.4 * lean), "chest": _xyz(n, 0.3 * lean),
              "neck": _xyz(n, -0.6 * lean), "head": _xyz(n, -0.3 * lean)}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        angles[f"{side}Thigh"] = _xyz(n, -80.0 * depth, 0.0, sign * 6.0 * depth)
        angles[f"{side}Shin"] = _xyz(n, 3.0 + 95.0 * depth)
        angles[f"{side}Foot"] = _xyz(n, -28.0 * depth)
        angles[f"{side}Toe"] = _xyz(n, 0.0)
        angles[f"{side}Shldr"] = _xyz(n, -(style.reach * 0.7 * down + 20.0 * hold * (1.0 - down)), 0.0,
                                      sign * (5.0 + 5.0 * down))
        angles[f"{side}ForeArm"] = _xyz(n, -(10.0 + 75.0 * hold * (1.0 - down)))
        angles[f"{side}Hand"] = _xyz(n, -5.0 + 10.0 * down)
    return angles


_ANGLE_MAKERS = {"walk": _walk_angles, "push": _push_angles, "lift": _lift_angles}
_CONSTANT_ANGLES = {"lCollar": (0.0, 0.0, 2.0), "rCollar": (0.0, 0.0, -2.0), "lThumb1": (-10.0, 0.0, 20.0),
                    "rThumb1": (-10.0, 0.0, -20.0), "lIndex1": (-15.0, 0.0, 0.0), "rIndex1": (-15.0, 0.0, 0.0)}


def _smooth_noise(rng: np.random.Generator, seconds: np.ndarray, n_channels: int, amplitude: float) -> np.ndarray:
    """(n_frames, n_channels) sum of 3 slow random sinusoids per channel (0.1-0.8 Hz) [deg]."""
    frequencies = rng.uniform(0.1, 0.8, size=(3, n_channels))
    phases = rng.uniform(0, 2 * np.pi, size=(3, n_channels))
    weights = rng.uniform(0.5, 1.0, size=(3, n_channels)) * amplitude / np.sqrt(3)
    waves = np.sin(2 * np.pi * frequencies[None] * seconds[:, None, None] + phases[None])
    return np.einsum("tkc,kc->tc", waves, weights)


# ---------------------------------------------------------------------------------------------
# Forward kinematics and the root's translation
# ---------------------------------------------------------------------------------------------

def _root_translation(skeleton: Skeleton, rotations: np.ndarray, proportions: Mapping[str, float]) -> np.ndarray:
    """(n_frames, 3) root location keeping the lowest foot contact point on the floor, without sliding."""
    positions, world = pose_transforms(skeleton, np.zeros_like(rotations), rotations)
    _, ankle, toe = _leg_heights(_segment_scales(proportions))
    points = []
    for side in ("l", "r"):
        foot, toes = skeleton.bone_index(f"{side}Foot"), skeleton.bone_index(f"{side}Toe")
        for bone, local in ((foot, (0.0, -ankle, -3.0 * proportions["foot"])), (toes, (0.0, -toe, 0.0)),
                            (toes, (0.0, -toe, 5.0 * proportions["foot"]))):
            points.append(positions[:, bone] + world[:, bone] @ np.array(local))
    points = np.stack(points, axis=1)  # (n_frames, 6, 3), all at y = 0 in the rest pose
    height = points[..., 1]
    lowest = height.min(axis=1, keepdims=True)
    weights = np.exp(-(height - lowest) / _CONTACT_SOFTNESS)
    soft_minimum = lowest[:, 0] - _CONTACT_SOFTNESS * np.log(weights.sum(axis=1))
    weights /= weights.sum(axis=1, keepdims=True)
    mid_weights = 0.5 * (weights[1:] + weights[:-1])
    slide = np.einsum("tk,tkc->tc", mid_weights, np.diff(points[..., [0, 2]], axis=0))
    travel = np.concatenate([np.zeros((1, 2)), -np.cumsum(slide, axis=0)])
    return np.column_stack([travel[:, 0], -soft_minimum, travel[:, 1]])


# ---------------------------------------------------------------------------------------------
# Public generators
# ---------------------------------------------------------------------------------------------

def make_motion(action: str = "walk", *, performer: int = 0, n_frames=None, fps: float = 30.0,
                seed: int = 0) -> Motion:
    """One synthetic performer's clip of ``action``; member ``performer`` of :func:`make_group`.

    Parameters
    ----------
    action : {"walk", "push", "lift"}
    performer : int
        Index of the performer (0-based); the clip is named ``f"{action}_performer{performer + 1}"``.
    n_frames : int, (low, high) or None
        Clip length [frames]; with a range, the performers of a group get different lengths
        spread over it. Default :data:`DEFAULT_FRAME_RANGE` scaled by ``fps / 30`` (5-8.7 s).
    fps : float
        Frame rate [1/s]; timing is in seconds, so the motion is the same at any rate.
    seed : int
        The clip depends only on (seed, action, performer).

    Returns
    -------
    Motion
        Channels ``hip.location[0..2]`` [cm] and ``rotation_euler[0..2]`` of every bone [rad];
        metadata: ``action``, ``performer``, ``seed``, ``end_sites``, ``proportions`` and, for the walk,
        ``gait_cycle_frames`` (nominal left-right-left period) and ``step_frames`` (half of it).
    """
    if action not in ACTIONS:
        raise ValueError(f"unknown action {action!r}; expected one of {ACTIONS}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps}")
    if int(performer) != performer or performer < 0:
        raise ValueError(f"performer must be a non-negative integer, got {performer!r}")
    size_spread, length_spread = _group_spread(seed, action, int(performer))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _ACTION_CODES[action], int(performer)]))
    style = _draw_style(rng, size_spread)
    seconds = np.arange(_frame_count(n_frames, float(fps), length_spread)) / float(fps)
    skeleton = make_skeleton(style.proportions)
    degrees = _bone_angles(skeleton, _ANGLE_MAKERS[action](style, seconds), seconds.size)
    moving = [bone for bone, name in enumerate(skeleton.bone_names) if name not in CONSTANT_BONES]
    noise = _smooth_noise(rng, seconds, 3 * len(moving), style.noise)
    degrees[:, moving] += noise.reshape(seconds.size, len(moving), 3)
    rotations = np.deg2rad(degrees)
    location = _root_translation(skeleton, rotations, style.proportions)
    channels = [Channel("hip", LOCATION, axis) for axis in range(3)]
    channels += [Channel(name, ROTATION, axis) for name in skeleton.bone_names for axis in range(3)]
    values = np.concatenate([location, rotations.reshape(seconds.size, -1)], axis=1)
    metadata = {"action": action, "performer": int(performer), "seed": int(seed),
                "end_sites": _end_sites(skeleton), "proportions": dict(style.proportions)}
    if action == "walk":
        metadata["gait_cycle_frames"] = style.cycle * fps
        metadata["step_frames"] = style.cycle * fps / 2
    return Motion(name=f"{action}_performer{performer + 1}", values=values, channels=tuple(channels),
                  fps=float(fps), skeleton=skeleton, metadata=metadata)


def _bone_angles(skeleton: Skeleton, animated: dict[str, np.ndarray], n_frames: int) -> np.ndarray:
    """(n_frames, n_bones, 3) [deg]: animated bones, constant ones, zeros elsewhere."""
    degrees = np.zeros((n_frames, skeleton.n_bones, 3))
    for name, values in animated.items():
        degrees[:, skeleton.bone_index(name)] = values
    for name, values in _CONSTANT_ANGLES.items():
        degrees[:, skeleton.bone_index(name)] = values
    return degrees


def make_group(action: str = "walk", n_performers: int = 4, *, n_frames=None, fps: float = 30.0,
               seed: int = 0) -> list[Motion]:
    """``n_performers`` clips of one action (see :func:`make_motion`), same channels in the same order.

    Members differ in proportions, clip length, cadence/timing and style; the first k
    members do not depend on ``n_performers``.
    """
    if int(n_performers) != n_performers or n_performers < 1:
        raise ValueError(f"n_performers must be a positive integer, got {n_performers!r}")
    return [make_motion(action, performer=k, n_frames=n_frames, fps=fps, seed=seed) for k in range(int(n_performers))]


def write_sample_group(folder, actions=("walk", "push"), *, n_performers: int = 4, n_frames=None,
                       fps: float = 30.0, seed: int = 0) -> list[str]:
    """Write ``{action}_performer{k}.bvh`` for each action and performer into ``folder`` (created).

    Returns the paths written, actions in the given order, performers 1..n.
    """
    if isinstance(actions, str):
        actions = (actions,)
    unknown = [action for action in actions if action not in ACTIONS]
    if unknown:
        raise ValueError(f"unknown action {unknown[0]!r}; expected some of {ACTIONS}")
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    paths = []
    for action in actions:
        for motion in make_group(action, n_performers, n_frames=n_frames, fps=fps, seed=seed):
            path = os.path.join(folder, f"{motion.name}.bvh")
            write_bvh(motion, path)
            paths.append(path)
    return paths
