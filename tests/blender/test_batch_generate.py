"""scripts/motion_lds_batch.py --generate, --save-models and --load-models: real bpy processes, real files."""

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import bpy
from bpy_extras.io_utils import axis_conversion

from tests.blender.batch_process import RECORD, run_batch

REPO_ROOT = Path(__file__).resolve().parents[2]
BASE = ["--inputs", "pose_distance,sine", "--order", "4", "--blocks", "none", "--quiet"]


@pytest.fixture(scope="module")
def walks(core, tmp_path_factory):
    folder = tmp_path_factory.mktemp("walks")
    return [Path(p) for p in core.synthetic.write_sample_group(folder, actions=("walk",), n_performers=3,
                                                                n_frames=(100, 120), seed=7)]


@pytest.fixture(scope="module")
def generated(extension, walks, tmp_path_factory):
    folder = tmp_path_factory.mktemp("generated")
    # these order-4 sine models of 100-frame walks, warm-started, swing lShin 46 deg past the clips' range
    # (the guard's refusal is test_bad_generation_requests_exit_2_and_write_nothing's); these tests are
    # about the files, so the clips are kept, flagged
    completed = run_batch(["--bvh", *walks, "--out", folder / "out", *BASE, "--generate", "extend:3",
                           "--generate", "time:2", "--generate-input", "sine", "--generate-clip", "walk_performer1",
                           "--save-models", folder / "models", "--allow-outside-envelope"], extension.profile)
    assert completed.returncode == 0, completed.stderr
    return folder


def test_generated_clips_are_bvh_files_of_the_expected_length(generated, walks, core):
    original = core.bvh.read_bvh(walks[0])
    extended = core.bvh.read_bvh(generated / "out" / "generated_sine_walk_performer1_extend_3_cycles.bvh")
    slower = core.bvh.read_bvh(generated / "out" / "generated_sine_walk_performer1_time_2.bvh")
    assert slower.n_frames == 2 * original.n_frames and slower.fps == original.fps
    assert extended.n_frames > original.n_frames + 2 * 25  # three cycles of a ~30-frame gait
    assert extended.channels == original.channels
    # the first frames are the model's reconstruction of the clip, in the file's axes (Y up): the pose
    # (joints relative to the root) near the original's
    def pose(motion):
        heads = core.kinematics.joint_positions(motion)[:original.n_frames]
        return heads - heads[:, :1]
    error = np.linalg.norm(pose(extended) - pose(original), axis=2).mean()
    assert error < 8.0  # [cm] the order-4 model's in-sample fit (about 2 deg rotation RMSE), joints up to ~90 cm out


def test_the_bvh_files_hold_the_generated_armatures_of_the_blend(generated, core, action_io, empty_scene):
    bpy.ops.wm.open_mainfile(filepath=str(generated / "out" / "result.blend"))
    to_file = np.array(axis_conversion(from_forward='-Z', from_up='Y').to_3x3().transposed())
    for label in ("extend 3 cycles", "time 2"):
        obj = bpy.data.objects[f"walk_performer1 {label} (generated)"]
        keyed = core.bvh.with_identity_rest(action_io.read_motion(obj), axes=to_file)
        written = core.bvh.read_bvh(generated / "out" / f"generated_sine_walk_performer1_{label.replace(' ', '_')}.bvh")
        # [cm] the file has every frame, the .blend keys within 0.1 deg per curve (--key-tolerance): a joint
        # ~100 cm down its chain moves by at most a few millimetres (measured 2.9)
        np.testing.assert_allclose(core.kinematics.joint_positions(written), core.kinematics.joint_positions(keyed),
                                   atol=0.5)


def test_every_model_is_saved_and_the_blend_holds_the_generated_armatures(generated, core):
    names = sorted(p.name for p in (generated / "models").iterdir() if p.name != RECORD)
    assert names == sorted(f"walk_performer{k}__{kind}__reconstruction.json" for k in (1, 2, 3)
                           for kind in ("pose_distance", "sine"))
    schema = json.loads((REPO_ROOT / "docs" / "model.schema.json").read_text())
    for name in names:
        document = json.loads((generated / "models" / name).read_text())
        jsonschema.validate(document, schema)
        assert document["schema"] == 3 and document["representation"] == core.experiment.Settings.representation
    assert (generated / "out" / "result.blend").stat().st_size > 0


def test_loaded_models_generate_the_same_files(extension, walks, generated, tmp_path):
    completed = run_batch(["--bvh", *walks, "--out", tmp_path / "out", *BASE, "--generate", "extend:3",
                           "--generate-input", "sine", "--generate-clip", "walk_performer1",
                           "--load-models", generated / "models", "--allow-outside-envelope"], extension.profile)
    assert completed.returncode == 0, completed.stderr
    name = "generated_sine_walk_performer1_extend_3_cycles.bvh"
    assert (tmp_path / "out" / name).read_text() == (generated / "out" / name).read_text()


def test_rotation_vector_models_are_saved_valid_and_generate_the_same_files_when_loaded(extension, walks,
                                                                                        tmp_path):
    common = ["--bvh", *walks, *BASE, "--representation", "rotation_vector", "--generate", "extend:3",
              "--generate-input", "sine", "--generate-clip", "walk_performer1", "--allow-outside-envelope"]
    first = run_batch([*common, "--out", tmp_path / "first", "--save-models", tmp_path / "models"], extension.profile)
    assert first.returncode == 0, first.stderr
    schema = json.loads((REPO_ROOT / "docs" / "model.schema.json").read_text())
    for path in (p for p in (tmp_path / "models").iterdir() if p.name != RECORD):
        document = json.loads(path.read_text())
        jsonschema.validate(document, schema)
        assert document["representation"] == "rotation_vector" and len(document["chart_reference"]) > 0
    again = run_batch([*common, "--out", tmp_path / "again", "--load-models", tmp_path / "models"], extension.profile)
    assert again.returncode == 0, again.stderr
    name = "generated_sine_walk_performer1_extend_3_cycles.bvh"
    assert (tmp_path / "again" / name).read_text() == (tmp_path / "first" / name).read_text()


def test_models_of_another_skeleton_exit_2_naming_the_missing_channel(extension, walks, generated, tmp_path):
    renamed = []
    for path in walks:
        renamed.append(tmp_path / path.name)
        renamed[-1].write_text(path.read_text().replace("rToe", "rToeRenamed"))
    completed = run_batch(["--bvh", *renamed, "--out", tmp_path / "out", *BASE, "--load-models",
                           generated / "models"], extension.profile)
    assert completed.returncode == 2 and "has no channel rToe.rotation_euler[0]" in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


@pytest.mark.parametrize("arguments, words", [
    (["--generate", "stretch:2"], "unknown generation mode 'stretch'"),
    (["--generate", "extend"], "extend takes 1 argument"),
    (["--generate", "time:2", "--generate-clip", "nobody"], "no reconstruction model of clip 'nobody'"),
    (["--generate", "extend:3", "--generate-input", "sine", "--generate-clip", "walk_performer1"],
     "extend 3 cycles: frame "),
    (["--generate", "sine:period=3,cycles=2", "--generate-input", "sine"], "needs more than the 10 warm frames"),
    (["--load-models", "MISSING"], "is not a folder of model files"),
])
def test_bad_generation_requests_exit_2_and_write_nothing(extension, walks, tmp_path, arguments, words):
    arguments = [str(tmp_path / "missing") if a == "MISSING" else a for a in arguments]
    completed = run_batch(["--bvh", *walks, "--out", tmp_path / "out", *BASE, "--save-models", tmp_path / "models",
                           *arguments], extension.profile)
    assert completed.returncode == 2 and words in completed.stderr, completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() and not (tmp_path / "models").exists()


def test_a_push_is_not_extended_and_two_clips_cannot_transfer(extension, core, tmp_path):
    pushes = core.synthetic.write_sample_group(tmp_path / "push", actions=("push",), n_performers=3,
                                               n_frames=(90, 100), seed=2)
    completed = run_batch(["--bvh", *pushes, "--out", tmp_path / "out", *BASE, "--generate", "extend:1"],
                          extension.profile)
    assert completed.returncode == 2 and "shows no repeated cycle" in completed.stderr
    completed = run_batch(["--bvh", *pushes[:2], "--out", tmp_path / "out", *BASE, "--generate",
                           "transfer:push_performer2", "--generate-clip", "push_performer1"], extension.profile)
    assert completed.returncode == 2 and "transfer needs at least 3" in completed.stderr
    assert not (tmp_path / "out").exists()
