"""core.group_files: reading a group's files with the core readers, and the checks shared with the batch."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from core import bvh, group_files, synthetic


def _acclaim_test_data():
    """ASF text and AMC values of test_acclaim.py (a 7-bone skeleton)."""
    spec = importlib.util.spec_from_file_location("acclaim_cases", Path(__file__).with_name("test_acclaim.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_asf_for_takes_the_longest_prefix_and_names_a_motion_without_one():
    skeletons = ["data/HDM_bd.asf", "data/HDM_b.asf", "data/HDM_dg.asf"]
    assert group_files.asf_for("x/HDM_bd_walk_001_120.amc", skeletons) == "data/HDM_bd.asf"
    assert group_files.asf_for("x/HDM_bk_walk.amc", skeletons) == "data/HDM_b.asf"
    assert group_files.asf_for("x/anything.amc", ["only.asf"]) == "only.asf"
    with pytest.raises(ValueError, match=r"'x/cat\.amc'.*prefix.*HDM_bd\.asf"):
        group_files.asf_for("x/cat.amc", skeletons)


def test_group_name_is_the_common_prefix():
    assert group_files.group_name(["a/walk_performer1.bvh", "b/walk_performer2.bvh"]) == "walk_performer"
    assert group_files.group_name(["a/x.bvh", "b/y.bvh"]) == "Motion Group"


def test_read_group_of_bvh_files_keeps_order_and_drops_leading_frames(tmp_path):
    paths = synthetic.write_sample_group(tmp_path, actions=("walk",), n_performers=3, n_frames=(30, 40), seed=2)
    group = group_files.read_group(paths, skip_frames=2)
    assert [m.name for m in group] == ["walk_performer1", "walk_performer2", "walk_performer3"]
    for motion, path in zip(group, paths):
        whole = bvh.read_bvh(path)
        np.testing.assert_array_equal(motion.values, whole.values[2:])


def test_read_group_refuses_other_skeletons_and_frame_rates(tmp_path):
    paths = synthetic.write_sample_group(tmp_path, actions=("walk",), n_performers=2, n_frames=(30, 40), seed=2)
    other = tmp_path / "other.bvh"
    other.write_text(Path(paths[0]).read_text().replace("lForeArm", "lElbow"))
    with pytest.raises(ValueError, match=r"other\.bvh.*skeleton"):
        group_files.read_group([paths[1], other])
    text = Path(paths[0]).read_text()
    frame_time = next(line for line in text.splitlines() if line.startswith("Frame Time:"))
    faster = tmp_path / "faster.bvh"
    faster.write_text(text.replace(frame_time, "Frame Time: 0.008333"))
    with pytest.raises(ValueError, match=r"faster\.bvh.*fps"):
        group_files.read_group([paths[1], faster])


def test_read_group_of_acclaim_files_one_skeleton_per_performer(tmp_path):
    cases = _acclaim_test_data()
    for performer in ("ann", "bob"):
        (tmp_path / f"{performer}.asf").write_text(cases.ASF)
    amc = []
    for name, seed in (("ann_reach_1", 1), ("bob_reach_1", 2)):
        amc.append(tmp_path / f"{name}.amc")
        amc[-1].write_text(cases.amc_text(cases.amc_values(seed=seed)))
    group = group_files.read_group(asf_files=[tmp_path / "ann.asf", tmp_path / "bob.asf"], amc_files=amc,
                                   amc_fps=60.0)
    assert [m.name for m in group] == ["ann_reach_1", "bob_reach_1"]
    assert all(m.fps == 60.0 and m.n_frames == cases.N_FRAMES for m in group)
    assert group[0].channels == group[1].channels
    with pytest.raises(ValueError, match="ASF skeleton"):
        group_files.read_group(amc_files=amc)
    with pytest.raises(ValueError, match="without any AMC"):
        group_files.read_group(asf_files=[tmp_path / "ann.asf"])
    for rate in (float("nan"), float("inf"), -120.0, 0.5, 2000.0):
        with pytest.raises(ValueError, match=r"^AMC frame rate: frame rate .* fps is outside 1-1000 fps$"):
            group_files.read_group(asf_files=[tmp_path / "ann.asf"], amc_files=amc[:1], amc_fps=rate)
