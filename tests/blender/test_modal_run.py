"""A failing step never locks the operator: the run ends, one ERROR line, and Identify works again.

A headless Blender delivers no timer events to a modal operator, so the test drives the
run object the operator's ``modal`` hands every timer tick to (``identify.ModalRun.tick``),
in real bpy. The failure is injected into the installed core: ``Experiment.steps``, the generator whose
every step identifies and simulates one (clip, input), raises numpy's ``LinAlgError`` at its
second step (monkeypatch, undone after the test), as an SVD that does not converge would.
"""

import importlib

import numpy as np
import pytest

import bpy

GROUP = "Modal Walk"


@pytest.fixture
def group(empty_scene, tmp_path, import_walk_group):
    objects = import_walk_group(tmp_path, n_performers=2, n_frames=(40, 45), seed=11, update_scene_duration=True)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]
    settings = empty_scene.motion_lds
    settings.group_name = GROUP
    settings.inputs = {"pose_distance", "sine"}
    assert bpy.ops.motion_lds.group_add_selected() == {'FINISHED'}
    return objects


@pytest.fixture
def modules(extension):
    class Modules:
        identify = importlib.import_module(f"{extension.module}.operators.identify")
        experiment = importlib.import_module(f"{extension.module}.core.experiment")
    return Modules


@pytest.fixture
def failing_step(modules, monkeypatch):
    """The experiment's second step raises LinAlgError; returns the steps that completed."""
    steps = modules.experiment.Experiment.steps
    completed = []

    def fails_second(self):
        for step in steps(self):
            if len(completed) == 1:
                raise np.linalg.LinAlgError("SVD did not converge")
            completed.append(step)
            yield step

    monkeypatch.setattr(modules.experiment.Experiment, "steps", fails_second)
    return completed


def result_collections():
    return [c.name for c in bpy.data.collections if c.name.startswith("Motion LDS")]


def test_linalg_error_in_a_modal_step_ends_the_run_and_identify_runs_again(group, modules, failing_step,
                                                                           monkeypatch, capsys):
    context = bpy.context
    reports = []
    job = modules.identify.IdentificationJob(context)
    run = modules.identify.ModalRun(context, job, lambda kind, message: reports.append((kind, message)))
    assert modules.identify.ModalRun.active is run
    assert bpy.ops.motion_lds.identify.poll() is False  # one run at a time

    outcomes = []
    while not outcomes or outcomes[-1] == {'RUNNING_MODAL'}:
        outcomes.append(run.tick(context))
        assert len(outcomes) <= job.n_steps + 1
    assert outcomes == [{'RUNNING_MODAL'}, {'CANCELLED'}] and len(failing_step) == 1
    assert len(reports) == 1
    (kind, message), = reports
    assert kind == {'ERROR'} and "\n" not in message
    assert "LinAlgError" in message and "SVD did not converge" in message and "console" in message
    assert "Traceback" in capsys.readouterr().err  # the traceback went to the console
    assert modules.identify.ModalRun.active is None
    assert result_collections() == []  # nothing written
    run.end(context)  # ending twice is harmless

    monkeypatch.undo()
    assert bpy.ops.motion_lds.identify.poll() is True
    assert bpy.ops.motion_lds.identify() == {'FINISHED'}
    assert result_collections() == [f"Motion LDS: {GROUP}"]


def test_linalg_error_in_a_blocking_run_is_one_error_line(group, failing_step):
    with pytest.raises(RuntimeError, match=r"internal error, LinAlgError: SVD did not converge"):
        bpy.ops.motion_lds.identify()
    assert result_collections() == []
    assert bpy.ops.motion_lds.identify.poll() is True


def test_a_finished_modal_run_writes_the_results_and_unlocks(group, modules):
    context = bpy.context
    reports = []
    job = modules.identify.IdentificationJob(context)
    run = modules.identify.ModalRun(context, job, lambda kind, message: reports.append((kind, message)))
    outcomes = [run.tick(context) for _ in range(job.n_steps + 1)]
    assert outcomes == [{'RUNNING_MODAL'}] * job.n_steps + [{'FINISHED'}]
    assert [kind for kind, _ in reports] == [{'INFO'}]
    assert modules.identify.ModalRun.active is None and bpy.ops.motion_lds.identify.poll() is True
    assert len(context.scene.motion_lds.results) == 2 * 2
