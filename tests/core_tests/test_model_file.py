"""core.model_file: saved models round-trip exactly and refuse corrupt, foreign and mismatched files."""

import json
import os
import re
import stat

import numpy as np
import pytest

from core import experiment, model_file, synthetic
from core import generate as gen


@pytest.fixture(scope="module")
def group():
    return synthetic.make_group("walk", 3, n_frames=(70, 80), seed=4)


@pytest.fixture(scope="module")
def result(group):
    return experiment.run(group, inputs=("median", "sine"), order=2, evaluate=("reconstruction", "generation"),
                          representation="euler", warm_frames=6)


@pytest.fixture
def saved(result, group, tmp_path):
    sources = [gen.source_model(result, clip.name, kind, evaluation) for clip in group
               for kind in ("median", "sine") for evaluation in ("reconstruction", "generation")]
    return sources, model_file.save_all(sources, tmp_path / "models")


def test_every_model_round_trips_exactly(saved):
    sources, paths = saved
    assert len(paths) == len(sources) == len({p.name for p in paths})
    loaded = model_file.load_all(paths[0].parent)
    by_name = {model_file.file_name(s): s for s in loaded}
    for source, path in zip(sources, paths):
        back = by_name[path.name]
        for name in ("clip", "kind", "evaluation", "channels", "input_names", "normalize", "warm_frames", "blocks",
                     "order_rule", "prior", "unwrap", "representation", "chart_reference", "references_exclude_clip"):
            assert getattr(back, name) == getattr(source, name), name
        for matrix in ("A", "B", "C", "D", "x0", "output_offset", "input_offset"):
            np.testing.assert_array_equal(getattr(back.model, matrix), getattr(source.model, matrix))
        assert back.model.diagnostics == json.loads(json.dumps(source.model.diagnostics))


def test_a_loaded_model_generates_what_the_original_generates(saved, group, result):
    sources, paths = saved
    source = next(s for s in sources if s.kind == "sine" and s.evaluation == "generation")
    back = model_file.load(paths[sources.index(source)])
    own = result.get(source.clip, "sine", "generation").input
    for model in (source, back):
        generated = gen.generate(model, gen.scaled(model, group, 1.5, own_input=own), group,
                                 allow_outside_envelope=True)  # a round trip, whatever the short clips' quality
        if model is source:
            expected = generated.values
    np.testing.assert_array_equal(generated.values, expected)


def test_the_file_names_its_format_schema_and_what_the_model_reads(saved):
    sources, paths = saved
    document = json.loads(paths[0].read_text())
    assert document["format"] == "motion_lds.models" and document["schema"] == 3
    assert document["representation"] == "euler" and document["chart_reference"] is None
    assert document["input"] == {"kind": sources[0].kind, "normalize": "none", "names": list(sources[0].input_names)}
    assert document["lds"]["format"] == "motion_lds.LDS"
    assert set(document["blocks"]) == set(sources[0].blocks)


def test_an_armature_with_other_channels_is_refused_naming_the_first_missing_one(saved, group):
    sources, _ = saved
    clip = group[0].select(np.arange(3, group[0].n_channels))
    with pytest.raises(ValueError, match=re.escape(f"has no channel {group[0].channels[0]}")):
        sources[0].check_clip(clip)


def _corrupt(path, edit):
    document = json.loads(path.read_text())
    edit(document)
    path.write_text(json.dumps(document))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(format="something.else"), "is not a Motion LDS model file \\(format 'something.else'"),
    (lambda d: d.update(schema=4), "has model schema 4; this version reads schemas 1, 2, 3"),
    (lambda d: d.pop("channels"), "missing channels"),
    (lambda d: d["channels"].pop(), "channels for a model of"),
    (lambda d: d["input"]["names"].append("extra"), "input names for a model of"),
    (lambda d: d["input"].update(kind="spline"), "unknown input kind 'spline'"),
    (lambda d: d["lds"]["A"].update(shape=[1, 1]), "entry A has"),
    (lambda d: d["lds"]["C"]["data"].__setitem__(0, None), "entry C must hold numbers|contains NaN"),
    (lambda d: d["lds"].update(format="x"), "is not a motion_lds.LDS version 1 file"),
    (lambda d: d["blocks"].update(Tail=["tail.rotation_euler[0]"]), "block 'Tail' names channel"),
])
def test_corrupt_files_get_one_clear_error_naming_the_file(saved, edit, message):
    _, paths = saved
    path = _corrupt(paths[0], edit)
    with pytest.raises(ValueError, match=f"'{path.name}'.*({message})"):
        model_file.load(path)


def test_non_finite_numbers_are_refused(saved):
    _, paths = saved
    text = paths[0].read_text()
    document = json.loads(text)
    document["lds"]["A"]["data"][0] = float("nan")
    paths[0].write_text(json.dumps(document))  # json writes NaN, which the reader accepts: the LDS must not
    with pytest.raises(ValueError, match=f"'{paths[0].name}'.*A contains NaN"):
        model_file.load(paths[0])


def test_foreign_and_broken_files_get_one_clear_error(tmp_path):
    broken = tmp_path / "broken.json"
    broken.write_text('{"format": "motion_lds.models", "schema": 1, ')
    with pytest.raises(ValueError, match="'broken.json' is not a Motion LDS model file \\(invalid JSON"):
        model_file.load(broken)
    foreign = tmp_path / "list.json"
    foreign.write_text("[1, 2, 3]")
    with pytest.raises(ValueError, match="'list.json' is not a Motion LDS model file"):
        model_file.load(foreign)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ValueError, match="'binary.json' is not a Motion LDS model file"):
        model_file.load(binary)
    with pytest.raises(ValueError, match="holds no .json model files"):
        model_file.load_all(tmp_path / "empty" if (tmp_path / "empty").mkdir() is None else None)


def test_a_model_that_cannot_be_written_leaves_the_folder_untouched(result, group, tmp_path):
    source = gen.source_model(result, group[0].name, "sine")
    with pytest.raises(ValueError, match="same file name"):
        model_file.save_all([source, source], tmp_path / "twice")
    assert not (tmp_path / "twice").exists()
    unwritable = gen.SourceModel(**{**source.__dict__, "order_rule": float("nan")})
    with pytest.raises(ValueError):
        model_file.save_all([source, unwritable], tmp_path / "nan", names=["a.json", "b.json"])
    assert not (tmp_path / "nan").exists()


def test_model_files_follow_the_umask_like_every_other_output(result, group, tmp_path):
    source = gen.source_model(result, group[0].name, "sine")
    previous = os.umask(0o022)
    try:
        path = model_file.save(source, tmp_path / "model.json")
        other = tmp_path / "report.json"
        other.write_text("{}")
    finally:
        os.umask(previous)
    assert stat.S_IMODE(path.stat().st_mode) == stat.S_IMODE(other.stat().st_mode) == 0o644


def test_non_regular_model_files_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer forever
    with pytest.raises(ValueError, match=r"'pipe.json': is not a regular file \(a FIFO\)"):
        model_file.load(fifo)
    with pytest.raises(ValueError, match=r"'zero': is not a regular file \(a character device\)"):
        model_file.load("/dev/zero")


def test_deeply_nested_json_is_one_error_naming_the_file(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(ValueError, match=r"^'deep.json' is not a Motion LDS model file \(JSON nested too deeply\)$"):
        model_file.load(deep)


def _with_radius(path, radius):
    """Rescale the saved model's A to spectral radius ``radius``."""
    document = json.loads(path.read_text())
    entry = document["lds"]["A"]
    a = np.array(entry["data"], dtype=float).reshape(entry["shape"])
    entry["data"] = (a * radius / max(abs(np.linalg.eigvals(a)))).ravel().tolist()
    path.write_text(json.dumps(document))
    return path


def test_an_unstable_model_warns_on_load_and_a_stable_one_does_not(saved, recwarn):
    _, paths = saved
    model_file.load(paths[0])
    assert not [w for w in recwarn if issubclass(w.category, model_file.ModelWarning)]
    with pytest.warns(model_file.ModelWarning, match=r"'.*\.json': the model is unstable \(spectral radius 2 > 1\)"):
        model_file.load(_with_radius(paths[0], 2.0))
