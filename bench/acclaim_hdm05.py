"""HDM05 ASF/AMC through core.acclaim: parse times, and FK against the converted BVH (and Blender).

Usage::

    .venv/core-py311/bin/python bench/acclaim_hdm05.py [--data ../shared/mocap/hdm05]
    .venv/blender-4.2/bin/python bench/acclaim_hdm05.py --blender

For every ``asf_amc/HDM_<actor>.asf`` and each ``HDM_<actor>_*.amc`` it prints frames, bones,
parse times, and the largest distance between the joints of ``core.acclaim.joint_positions``
and those of ``bvh/<same name>.bvh`` (BVH frame i = AMC frame i + 1, joints at the bone
starts, ASF length units), plus the largest distance between the Acclaim FK and the FK of
``core.acclaim.to_motion``'s Motion (``core.kinematics.joint_positions``). With
``--blender`` each actor's AMCs are also imported through ``import_anim.motion_lds_acclaim``
(from this checkout) and the pose bones' world heads of every frame are compared with the
FK in metres, turned into Blender's Z-up axes.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import types
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from core import acclaim, kinematics  # noqa: E402
from core.bvh import read_bvh  # noqa: E402


def bvh_joints(path: Path, joint_names) -> np.ndarray:
    """(n_frames, n_joints, 3) BVH joint positions in the order of ``joint_names``."""
    motion = read_bvh(path)
    heads = kinematics.joint_positions(motion)
    names = motion.skeleton.bone_names
    return heads[:, [names.index(name) for name in joint_names]]


def compare_with_bvh(data: Path) -> None:
    print(f"{'clip':45s} {'frames':>6s} {'bones':>5s} {'ASF ms':>7s} {'AMC ms':>7s} "
          f"{'|FK-BVH| max':>13s} {'|FK-Motion| max':>16s}")
    for asf_path in sorted((data / "asf_amc").glob("*.asf")):
        start = time.perf_counter()
        skeleton = acclaim.parse_asf(asf_path)
        asf_ms = 1e3 * (time.perf_counter() - start)
        for amc_path in sorted(asf_path.parent.glob(f"{asf_path.stem}_*.amc")):
            start = time.perf_counter()
            motion = acclaim.parse_amc(amc_path, skeleton)
            amc_ms = 1e3 * (time.perf_counter() - start)
            positions = acclaim.joint_positions(skeleton, motion)
            bvh_path = data / "bvh" / f"{amc_path.stem}.bvh"
            bvh_error = "no BVH"
            if bvh_path.exists():
                reference = bvh_joints(bvh_path, skeleton.joint_names)
                if reference.shape != positions.shape:
                    bvh_error = f"shape {reference.shape}"
                else:
                    bvh_error = f"{np.linalg.norm(positions - reference, axis=-1).max():13.3g}"
            clip = acclaim.to_motion(skeleton, motion)
            motion_error = np.linalg.norm(kinematics.joint_positions(clip) - positions, axis=-1).max()
            print(f"{amc_path.stem:45s} {motion.n_frames:6d} {len(skeleton.bones):5d} {asf_ms:7.1f} "
                  f"{amc_ms:7.1f} {bvh_error:>13s} {motion_error:16.3g}")
    print("(distances in ASF length units; standing height about 30)")


def import_checkout_module():
    """operators.import_acclaim of this checkout as package ``motion_lds`` (without operators/__init__)."""
    package = types.ModuleType("motion_lds")
    package.__path__ = [str(REPO_ROOT)]
    operators = types.ModuleType("motion_lds.operators")
    operators.__path__ = [str(REPO_ROOT / "operators")]
    sys.modules.update({"motion_lds": package, "motion_lds.operators": operators})
    return importlib.import_module("motion_lds.operators.import_acclaim")


def compare_in_blender(data: Path) -> None:
    import bpy
    from bpy_extras.io_utils import axis_conversion

    module = import_checkout_module()
    module.register()
    turn = np.array(axis_conversion(from_forward='-Z', from_up='Y').to_3x3())
    print(f"\n{'Blender ' + bpy.app.version_string + ': clip':45s} {'frames':>6s} {'import s':>8s} "
          f"{'|Blender-FK| max [m]':>21s}")
    for asf_path in sorted((data / "asf_amc").glob("*.asf")):
        amc_paths = sorted(asf_path.parent.glob(f"{asf_path.stem}_*.amc"))
        bpy.ops.wm.read_homefile(use_empty=True)
        start = time.perf_counter()
        names = [asf_path.name] + [p.name for p in amc_paths]
        result = bpy.ops.import_anim.motion_lds_acclaim(filepath=str(asf_path), directory=str(asf_path.parent),
                                                        files=[{"name": n} for n in names])
        seconds = time.perf_counter() - start
        assert result == {'FINISHED'}, result
        obj = bpy.context.view_layer.objects.active
        skeleton = acclaim.parse_asf(asf_path)
        scale = acclaim.metres_per_unit(skeleton)
        for amc_path in amc_paths:
            action = bpy.data.actions[amc_path.stem]
            obj.animation_data.action = action
            if bpy.app.version >= (4, 4, 0) and obj.animation_data.action_slot is None:
                obj.animation_data.action_slot = action.slots[0]
            expected = acclaim.joint_positions(skeleton, acclaim.parse_amc(amc_path, skeleton), scale=scale) @ turn.T
            pose_bones = [obj.pose.bones[name] for name in skeleton.joint_names]
            heads = np.empty_like(expected)
            for frame in range(expected.shape[0]):
                bpy.context.scene.frame_set(1 + frame)
                heads[frame] = [obj.matrix_world @ pose_bone.head for pose_bone in pose_bones]
            error = np.linalg.norm(heads - expected, axis=-1).max()
            print(f"{amc_path.stem:45s} {expected.shape[0]:6d} {seconds / len(amc_paths):8.2f} {error:21.3g}")
    module.unregister()


MOCAP_HDM05 = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "hdm05"  # beside the checkout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=MOCAP_HDM05)
    parser.add_argument("--blender", action="store_true", help="also import through the Blender operator")
    args = parser.parse_args()
    compare_with_bvh(args.data)
    if args.blender:
        compare_in_blender(args.data)


if __name__ == "__main__":
    main()
