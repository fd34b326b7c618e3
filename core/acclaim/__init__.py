"""Acclaim ASF/AMC motion capture (CMU, HDM05): parser, reference forward kinematics, and Motion conversion.

One module per role: :mod:`.asf` (skeleton files), :mod:`.amc` (motion files),
:mod:`.reference` (forward kinematics by the Acclaim definition) and :mod:`.rest`
(Blender armature and pose channels); this package exports all of their public names.

Pure numpy; never imports bpy. :func:`parse_asf` reads a skeleton, :func:`parse_amc` a
motion of that skeleton, :func:`forward_kinematics` / :func:`joint_positions` place the
joints exactly as the Acclaim definition does, and :func:`armature_rest` /
:func:`to_motion` give the Blender armature (rest frames) and pose channels that
reproduce that forward kinematics.

Conventions
-----------
* Angles are stored in radians whatever the file's unit (``:units angle deg`` in the ASF,
  ``:DEGREES`` / ``:RADIANS`` in the AMC); lengths stay in ASF length units unless a
  ``scale`` is given. ``1 length unit = 1 / units.length inch``, so
  :func:`metres_per_unit` is ``0.0254 / units.length`` (HDM05 and CMU: ``length 0.45``,
  one unit = 5.644 cm).
* Euler orders use Blender's spelling: the letters in the order the rotations are
  applied, so ``"XYZ"`` means R = Rz @ Ry @ Rx. An ASF ``axis 0 0 20 XYZ`` is
  ``C = Rz(20) Ry(0) Rx(0)``; a dof list ``rx rz`` is ``M = Rz(rz) Rx(rx)``; the root's
  ``order TX TY TZ RX RY RZ`` gives root rotations in order ``"XYZ"`` (about fixed axes).
* Forward kinematics (column vectors, world = the ASF's global frame, Y up):
  ``L = C M C^-1`` per bone, ``W[b] = W[parent] L[b]``; the root has
  ``C = orientation`` (Euler in the root's ``axis`` order) and starts at
  ``position + (tx, ty, tz)``; a bone starts where its parent ends and ends at
  ``start + W[b] direction (length + l)``; bone translation dofs move the start by
  ``W[parent] C (tx, ty, tz)``.
* Joints are numbered ``0`` = root, ``1 + i`` = ``skeleton.bones[i]``.
"""

from ..kinematics import continuous_euler, euler_to_matrix, matrix_to_euler  # noqa: F401  (exported before the split)
from ..motion import EULER_ORDERS, LOCATION, ROTATION, Channel, Motion, Skeleton  # noqa: F401
from .amc import AmcMotion, parse_amc
from .asf import (
                  DOF_NAMES,
                  ROOT,
                  ROTATION_DOFS,
                  TRANSLATION_DOFS,
                  AcclaimUnits,
                  AsfBone,
                  AsfRoot,
                  AsfSkeleton,
                  parse_asf,
)
from .reference import (
                  METRES_PER_INCH,
                  AcclaimPose,
                  forward_kinematics,
                  joint_positions,
                  local_rotations,
                  metres_per_unit,
)
from .rest import AcclaimRest, armature_rest, to_motion

__all__ = ("AcclaimPose", "AcclaimRest", "AcclaimUnits", "AmcMotion", "AsfBone", "AsfRoot", "AsfSkeleton",
           "DOF_NAMES", "EULER_ORDERS", "METRES_PER_INCH", "ROOT", "ROTATION_DOFS", "TRANSLATION_DOFS",
           "armature_rest", "forward_kinematics", "joint_positions", "local_rotations", "metres_per_unit",
           "parse_amc", "parse_asf", "to_motion")
