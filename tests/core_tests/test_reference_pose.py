"""core.reference_pose: a leading reference pose is found, trimmed with a warning, and Generate follows the frames."""

from pathlib import Path

import pytest

from core import bvh, experiment, model_file, reference_pose, synthetic
from core import generate as gen

MOCAP = Path(__file__).resolve().parents[3] / "shared" / "mocap"


def _with_rest_first_frame(clip):
    """The clip with its first frame replaced by the rest pose (every rotation zero, the root where it is)."""
    values = clip.values.copy()
    values[0, clip.rotation_mask] = 0.0
    return clip.with_values(values)


@pytest.fixture(scope="module")
def walk():
    # at mocap's 120 fps, as CMU's: at 30 fps a walk's own steps are a quarter of the rest pose's jump
    return [synthetic.make_motion("walk", performer=k, n_frames=280, fps=120.0, seed=5) for k in range(3)]


def test_a_rest_first_frame_is_a_reference_pose_and_a_walk_frame_is_not(walk):
    for clip in walk:
        assert not reference_pose.has_reference_pose(clip)
        assert reference_pose.has_reference_pose(_with_rest_first_frame(clip))


@pytest.mark.skipif(not MOCAP.is_dir(), reason="real mocap clips not present")
def test_cmu_files_begin_with_a_reference_pose_and_hdm05_files_do_not():
    for path in sorted((MOCAP / "cmu").glob("*.bvh")):
        assert reference_pose.has_reference_pose(bvh.read_bvh(path)), path.name
    for path in sorted((MOCAP / "hdm05" / "bvh").glob("*.bvh")):
        assert not reference_pose.has_reference_pose(bvh.read_bvh(path)), path.name


def test_the_experiment_trims_it_by_default_says_so_and_keeps_it_when_asked(walk):
    group = [_with_rest_first_frame(walk[0])] + walk[1:]
    with pytest.warns(reference_pose.ReferencePoseWarning, match="clip 'walk_performer1': frame 1 is a reference pose"):
        trimmed = experiment.Experiment(group, experiment.Settings(inputs=("sine",), order=2))
    assert [clip.n_frames for clip in trimmed.group] == [279, 280, 280]
    assert trimmed.group[0].frame_start == 2
    kept = experiment.Experiment(group, experiment.Settings(inputs=("sine",), order=2, reference_pose="keep"))
    assert [clip.n_frames for clip in kept.group] == [280, 280, 280]
    with pytest.raises(ValueError, match="unknown reference pose 'drop'"):
        experiment.Settings(reference_pose="drop")


def test_generate_cuts_whole_clips_to_the_frames_the_model_was_identified_on(walk, tmp_path):
    group = [_with_rest_first_frame(walk[0])] + walk[1:]
    with pytest.warns(reference_pose.ReferencePoseWarning):
        result = experiment.run(group, inputs=("sine",), order=2, representation="euler")
    source = gen.source_model(result, walk[0].name, "sine")
    assert source.frames[walk[0].name] == (2, 280) and source.frames[walk[1].name] == (1, 280)
    own = result.get(walk[0].name, "sine").input  # 279 frames, as identified
    for loaded in (source, model_file.from_document(model_file.to_document(source), "saved")):
        generated = gen.generate(loaded, gen.scaled(loaded, group, 1.2, own_input=own), group)  # whole clips given
        assert generated.n_frames == 279 and generated.frame_start == 2
    short = [clip.frames(1, 100) for clip in group]  # not the clips the model saw: used whole
    with pytest.raises(ValueError, match="the own input of clip 'walk_performer1' has shape \\(279, 1\\), expected "
                                         "\\(100, 1\\)"):
        gen.scaled(source, short, 1.2, own_input=own)
