"""One group's clip files: which ASF skeleton an AMC motion takes, the checks a group of files must
pass, and reading the whole group with the core readers (no Blender)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from . import acclaim, bvh
from .limits import check_fps
from .motion import Motion
from .options import DEFAULT_AMC_FPS


def asf_for(amc_path, asf_paths: Sequence) -> str:
    """The skeleton of an AMC motion: the only ASF file, or the one whose name is the longest prefix of its own.

    Raises
    ------
    ValueError
        No ASF file's name prefixes the motion's (names the motion and the candidates).
    """
    if len(asf_paths) == 1:
        return os.fspath(asf_paths[0])
    stem = Path(amc_path).stem
    matches = [os.fspath(asf) for asf in asf_paths if stem.startswith(Path(asf).stem)]
    if not matches:
        raise ValueError(f"'{amc_path}': no --asf file's name is a prefix of the motion's "
                         f"({', '.join(Path(a).name for a in asf_paths)})")
    return max(matches, key=lambda asf: len(Path(asf).stem))


def check_same_rate(files: Sequence, rates: Sequence[float]) -> None:
    """Clips are compared frame by frame: one frame rate [fps] for the whole group."""
    for path, rate in zip(files[1:], rates[1:]):
        if abs(rate - rates[0]) > 1e-6 * rates[0]:
            raise ValueError(f"'{path}' runs at {rate:g} fps and '{files[0]}' at "
                             f"{rates[0]:g} fps: resample the clips to one frame rate first")


def check_same_skeleton(names_per_clip: Sequence[tuple]) -> None:
    """``names_per_clip``: [(file, bone names)]; every clip must have the first one's joints."""
    (first_file, first), *rest = names_per_clip
    for path, names in rest:
        missing, extra = sorted(set(first) - set(names)), sorted(set(names) - set(first))
        if missing or extra:
            what = f"lacks joints {', '.join(missing[:6])}" if missing else f"has extra joints {', '.join(extra[:6])}"
            raise ValueError(f"'{path}' {what} compared with '{first_file}': "
                             "all clips of a group must share one skeleton")


def group_name(files: Sequence) -> str:
    """A group's default name: the file names' common prefix."""
    stems = [Path(f).stem for f in files]
    prefix = os.path.commonprefix(stems).rstrip("_- ")
    return prefix or "Motion Group"


def read_group(bvh_files: Sequence = (), asf_files: Sequence = (), amc_files: Sequence = (), *,
               amc_fps: float = DEFAULT_AMC_FPS, skip_frames: int = 0) -> list[Motion]:
    """Every clip of a group as a :class:`Motion`, BVH clips first, each in the order given.

    Parameters
    ----------
    bvh_files, amc_files : sequence of path
        One clip per file; clips are named after their files (without extension).
    asf_files : sequence of path
        Skeletons of the AMC motions (see :func:`asf_for`); required when ``amc_files`` is not empty.
    amc_fps : float
        Frame rate of the AMC files [Hz].
    skip_frames : int
        Frames dropped from the start of every BVH clip (CMU BVH: 1, a reference pose).

    Raises
    ------
    ValueError
        Naming the file: unreadable or malformed files, clips of different skeletons or frame rates; an
        ``amc_fps`` outside :data:`core.limits.MIN_FPS` to :data:`core.limits.MAX_FPS`.
    """
    if amc_files:
        check_fps(amc_fps, "AMC frame rate")
    if amc_files and not asf_files:
        raise ValueError(f"'{amc_files[0]}': AMC motions need their ASF skeleton file")
    if asf_files and not amc_files:
        raise ValueError(f"'{asf_files[0]}': an ASF skeleton without any AMC motion")
    motions = [bvh.read_bvh(path, skip_frames=skip_frames) for path in bvh_files]
    if len(motions) > 1:
        check_same_skeleton([(path, m.skeleton.bone_names) for path, m in zip(bvh_files, motions)])
    skeletons = {os.fspath(path): acclaim.parse_asf(Path(path)) for path in asf_files}
    for path in amc_files:
        skeleton = skeletons[asf_for(path, asf_files)]
        amc = acclaim.parse_amc(Path(path), skeleton)
        motions.append(acclaim.to_motion(skeleton, amc, name=Path(path).stem, fps=amc_fps))
    files = [*bvh_files, *amc_files]
    check_same_rate(files, [m.fps for m in motions])
    return motions
