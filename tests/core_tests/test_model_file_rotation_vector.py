"""core.model_file schemas 2-3: rotation-vector models, priors and alignments round-trip bit for bit; schema 1 and 2
files still load."""

import json

import numpy as np
import pytest

from core import experiment, model_file, synthetic
from core import generate as gen


@pytest.fixture(scope="module")
def group():
    return synthetic.make_group("walk", 3, n_frames=(100, 120), seed=4)


@pytest.fixture(scope="module")
def result(group):
    return experiment.run(group, inputs=("average", "sine"), order=2, representation="rotation_vector",
                          evaluate=("reconstruction", "generation"), warm_frames=6, prior="none",
                          performer_offset="none")


@pytest.fixture(scope="module")
def prior_result(group):
    return experiment.run(group, inputs=("sine",), order=2, representation="rotation_vector", prior="average",
                          references_exclude_clip=True, evaluate=("reconstruction", "generation"))


def _generations(source, group, result):
    """Every mode a rotation-vector model without a prior can be driven by, as generated values."""
    own = result.get(source.clip, source.kind, source.evaluation).input
    texts = ["scale:1.5", "time:1.5", f"transfer:{group[1].name}"]
    texts += ["reference:dba:150"] if source.kind == "average" else ["extend:2", "sine:period=25,cycles=5"]
    return {text: gen.generate(source, gen.build_input(text, source, group, own_input=own), group,
                                      allow_outside_envelope=True).values  # round trips on short clips
            for text in texts}


def test_a_rotation_vector_model_generates_the_same_clip_bit_for_bit_after_a_round_trip(result, group, tmp_path):
    for kind in ("average", "sine"):
        for evaluation in ("reconstruction", "generation"):
            source = gen.source_model(result, group[0].name, kind, evaluation)
            back = model_file.load(model_file.save(source, tmp_path / f"{kind}_{evaluation}.json"))
            assert back.representation == "rotation_vector" and back.prior == "none"
            np.testing.assert_array_equal(back.chart_reference, source.chart_reference)
            expected, loaded = _generations(source, group, result), _generations(back, group, result)
            for text, values in expected.items():
                np.testing.assert_array_equal(loaded[text], values, err_msg=text)


def test_a_prior_model_round_trips_with_its_prior_and_reference_exclusion(prior_result, group, tmp_path):
    source = gen.source_model(prior_result, group[2].name, "sine")
    path = model_file.save(source, tmp_path / "prior.json")
    document = json.loads(path.read_text())
    assert document["schema"] == 3 and document["prior"] == "average" and document["references_exclude_clip"]
    assert document["representation"] == "rotation_vector"
    assert len(document["chart_reference"]) == len(gen.rotated_bones(source.channels))
    back = model_file.load(path)
    assert back.references_exclude_clip and back.prior == "average"
    own = prior_result.get(source.clip, "sine").input
    np.testing.assert_allclose(gen.clip_input(back, group, source.clip), own, atol=1e-12)
    for model in (source, back):
        values = gen.generate(model, gen.build_input(f"transfer:{group[0].name}", model, group), group,
                              allow_outside_envelope=True).values
        if model is source:
            expected = values
    np.testing.assert_array_equal(values, expected)
    # the reconstruction's prior excluded the clip: the loaded model rebuilds that prior, so it reproduces it
    driving = gen.DrivingInput(own, gen._start(back, group, back.clip), "own", gen.clip_prior(back, group, back.clip))
    np.testing.assert_allclose(gen.generate(back, driving, group, use_model_x0=True, allow_outside_envelope=True,
                                            keep_feet_planted=False).values,
                               prior_result.get(source.clip, "sine").reconstruction.values, atol=1e-9)


def test_a_performer_offset_round_trips_and_generates_the_same(prior_result, group, tmp_path):
    source = gen.source_model(prior_result, group[1].name, "sine", "generation")
    assert source.offset_shrink.shape == (group[1].n_channels,)  # the default warm offset of generation
    back = model_file.load(model_file.save(source, tmp_path / "offset.json"))
    np.testing.assert_array_equal(back.offset_shrink, source.offset_shrink)
    assert source.alignment == back.alignment == "open"  # generation's default: its prior is rebuilt with it
    item = prior_result.get(source.clip, "sine", "generation")
    for model in (source, back):
        driving = gen.DrivingInput(item.input, gen._start(model, group, model.clip), "own",
                                   gen.clip_prior(model, group, model.clip))
        values = gen.generate(model, driving, group, allow_outside_envelope=True, keep_feet_planted=False).values
        np.testing.assert_allclose(values, item.reconstruction.values, atol=1e-9)  # the experiment's generation
        if model is source:
            expected = values
    np.testing.assert_array_equal(values, expected)


def test_a_schema_1_file_still_loads_as_an_euler_model_without_prior(group, tmp_path):
    euler = experiment.run(group, inputs=("sine",), order=2, representation="euler")
    source = gen.source_model(euler, group[0].name, "sine")
    document = model_file.to_document(source)
    for key in ("representation", "chart_reference", "references_exclude_clip", "offset_shrink", "alignment"):
        del document[key]
    document["schema"] = 1
    path = tmp_path / "first_release.json"
    path.write_text(json.dumps(document))
    back = model_file.load(path)
    assert (back.representation, back.chart_reference, back.prior, back.references_exclude_clip) == \
        ("euler", None, "none", False)
    own = euler.get(source.clip, "sine").input
    for model in (source, back):
        values = gen.generate(model, gen.extended(model, group, 1, own_input=own), group,
                              allow_outside_envelope=True).values
        if model is source:
            expected = values
    np.testing.assert_array_equal(values, expected)


def test_a_schema_2_file_loads_with_the_closed_alignment_it_was_made_with(prior_result, group, tmp_path):
    source = gen.source_model(prior_result, group[1].name, "sine", "generation")
    document = model_file.to_document(source)
    del document["alignment"]
    document["schema"] = 2
    path = tmp_path / "schema_2.json"
    path.write_text(json.dumps(document))
    assert model_file.load(path).alignment == "closed"
    document["schema"], document["alignment"] = 3, "sideways"
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match="'schema_2.json': unknown alignment 'sideways'"):
        model_file.load(path)


def _saved(result, group, tmp_path):
    return model_file.save(gen.source_model(result, group[0].name, "sine"), tmp_path / "model.json")


def _edited(path, edit):
    document = json.loads(path.read_text())
    edit(document)
    path.write_text(json.dumps(document))
    return path


def _scaled_first(document, factor):
    document["chart_reference"][0] = [factor * value for value in document["chart_reference"][0]]


@pytest.mark.parametrize("edit, message", [
    (lambda d: _scaled_first(d, 1.0 + 1e-5), "chart reference of bone 'hip' is not a unit quaternion"),
    (lambda d: _scaled_first(d, 0.5), "chart reference of bone 'hip' is not a unit quaternion \\(norm 0.5"),
    (lambda d: d["chart_reference"][3].__setitem__(1, None), "chart_reference must be null or a list"),
    (lambda d: d["chart_reference"][3].__setitem__(1, float("nan")), "chart_reference contains NaN"),
    (lambda d: d["chart_reference"].pop(), "chart reference has shape \\(28, 4\\), expected \\(29, 4\\)"),
    (lambda d: d.update(chart_reference=None), "chart reference has shape None"),
    (lambda d: d.update(representation="quaternion"), "unknown representation 'quaternion'"),
    (lambda d: d.update(representation="euler"), "an euler model has no chart reference"),
    (lambda d: d.update(prior="mean"), "unknown prior 'mean'"),
    (lambda d: d.update(references_exclude_clip="yes"), "references_exclude_clip must be true or false"),
    (lambda d: d.pop("representation"), "missing representation"),
    (lambda d: d.update(offset_shrink=[0.5]), "performer offset shrink must be"),
    (lambda d: d.update(offset_shrink="half"), "offset_shrink must be null or a list of finite numbers"),
])
def test_a_corrupt_chart_or_representation_is_refused_naming_the_file(result, group, tmp_path, edit, message):
    path = _edited(_saved(result, group, tmp_path), edit)
    with pytest.raises(ValueError, match=f"^'model.json'.*{message}"):
        model_file.load(path)


def test_a_tiny_rounding_of_a_unit_quaternion_is_accepted(result, group, tmp_path):
    path = _edited(_saved(result, group, tmp_path), lambda d: _scaled_first(d, 1.0 + 1e-8))
    assert model_file.load(path).chart_reference.shape == (29, 4)  # one per bone of the synthetic skeleton
