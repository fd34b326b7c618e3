"""Identify & Reconstruct: run the experiment on the scene's motion group and write the results.

Interactively the work runs as a modal operator, one (clip, input) step per timer tick,
with progress in the status bar and Esc to cancel; in background mode (scripts, tests)
the same steps run blocking. Results are written only once every step has finished,
so a cancelled or failed run leaves the scene as it was.
"""

import dataclasses
import time

import bpy

from ..adapters import action_io, bridge
from ..core import experiment, keyframes, limits
from ..preferences import preferences
from . import models_io
from .reporting import report_failure


def _settings(context):
    return context.scene.motion_lds


def _owner(context) -> str:
    """The tag of the results shown: the last run's, else the current scene and group name."""
    settings = _settings(context)
    return settings.results_owner or bridge.owner_tag(context.scene, settings.group_name)


def store_result_table(settings, result, created) -> None:
    """Fill the panel's results table (clip x input x evaluation mean Euler and geodesic RMSE, with the result
    object)."""
    settings.results.clear()
    settings.medoid = result.medoid or ""
    settings.baselines = "  ".join(f"{name.replace('_', ' ')} {value:.2f}"
                                   for name, value in result.mean_baselines().items())
    for clip in result.clips:
        for label, item in bridge.result_rows(result, clip):
            row = settings.results.add()
            row.clip, row.kind, row.evaluation = clip, item.kind, item.evaluation
            row.rotation_rmse_deg = item.rotation_rmse_deg
            row.geodesic_rmse_deg = item.geodesic_rmse_deg
            row.order = item.order
            row.modelled = item.modelled
            row.stable = item.stable
            row.object = created[(clip, label)]
            row.original = created[(clip, "original")]


class IdentificationJob:
    """One identification run of the scene's motion group: gather, then steps, then write.

    Shared by the operator (modal or blocking) and headless scripts. Construction reads
    the scene and raises ValueError for bad input; :meth:`steps` computes without touching
    the scene; only :meth:`finish` writes, so stopping before it leaves nothing behind.
    """

    def __init__(self, context, *, max_order: int | None = None, chosen: dict | None = None):
        """``max_order`` bounds the automatic order; default: the extension's preference. ``chosen``
        ({option: value}, a command line's) replaces the panel's options (:func:`bridge.gather_group`)."""
        self.settings = _settings(context)
        if max_order is None and preferences(context) is not None:
            max_order = preferences(context).max_auto_order
        gathered = bridge.gather_group(self.settings, max_order=max_order, chosen=chosen)
        self.frame_range = None  # (first, last) scene frames of every clip, None for whole clips
        self.keys = None  # core.keyframes.KeyReport of the written results, None when keyed on every frame
        self._plan(gathered, gathered.settings, bridge.frame_range(self.settings))
        self.started = time.perf_counter()

    def _plan(self, gathered, settings, frame_range) -> None:
        """The experiment on ``gathered``'s clips cut to ``frame_range``; ValueError naming a clip
        the range is not within or leaves too short."""
        motions = gathered.motions
        if frame_range is not None:
            motions = tuple(motion.frames(*frame_range) for motion in motions)
            self.frame_range = tuple(frame_range)
        self.gathered = dataclasses.replace(gathered, motions=motions, settings=settings)
        self.experiment = experiment.Experiment(motions, settings)

    @property
    def n_steps(self) -> int:
        return self.experiment.n_steps

    def steps(self):
        """Yields (steps done, description); ValueError for data the core rejects."""
        return self.experiment.steps()

    def finish(self, context) -> dict:
        """Write the result objects and the panel's table; returns {(clip, kind): object}.

        ValueError (nothing written) if an armature of the group was removed meanwhile.
        """
        bridge.check_still_there(self.gathered)
        spacing = None if self.settings.auto_spacing else self.settings.spacing
        if self.settings.results_owner:  # the previous run's, even if the group was renamed since
            bridge.clear_results(self.settings.results_owner)
        owner = bridge.owner_tag(context.scene, self.settings.group_name)
        self.created = bridge.write_results(context, self.gathered, self.experiment.result, owner=owner,
                                            group_name=self.settings.group_name, spacing=spacing,
                                            key_tolerance_deg=bridge.key_tolerance(self.settings))
        self.settings.results_owner = owner
        self.keys = keyframes.combined(filter(None, (action_io.key_report(obj.animation_data.action)
                                                     for (_, label), obj in self.created.items()
                                                     if label != "original")))
        models_io.remember(owner, self.experiment.result)
        store_result_table(self.settings, self.experiment.result, self.created)
        self.settings.results_scope = self.scope()
        return self.created

    def scope(self) -> str:
        """What the results cover: the frames of every clip, the DTW band and the horizon."""
        settings, group = self.experiment.settings, self.experiment.group
        frames = "whole clips" if self.frame_range is None else f"frames {self.frame_range[0]}-{self.frame_range[1]}"
        band = limits.resolve_band(settings.band, max(clip.n_frames for clip in group))
        band_text = "full DTW" if band is None else f"DTW band {band} frames"
        if settings.band == "auto":
            band_text += " (auto)"
        horizon = "auto" if settings.horizon == "auto" else f"{settings.horizon} block rows"
        return f"{frames}, {band_text}, horizon {horizon}"

    def summary(self) -> str:
        seconds = time.perf_counter() - self.started
        done = " and ".join({"reconstruction": "Reconstructed", "generation": "generated (held out)"}[e]
                            for e in self.experiment.settings.evaluate)
        keys = "" if self.keys is None else f"; {self.keys.describe()}"
        return (f"{done[0].upper()}{done[1:]} {len(self.experiment.group)} clip(s) x "
                f"{len(self.experiment.settings.inputs)} input(s) in {seconds:.1f} s ({self.scope()}){keys}")


class ModalRun:
    """One interactive run: the job's steps one per timer tick, the progress bar, timer and status text.

    Every way a run ends (done, failed, cancelled) goes through :meth:`end`, whatever was
    raised. Kept apart from the operator so tests can drive its ticks in real bpy: a
    headless Blender delivers no timer events to a modal operator.
    """

    active = None  # the run in progress, one at a time (the operator's poll refuses a second)

    def __init__(self, context, job: IdentificationJob, report):
        self.job, self.report = job, report
        self._steps = job.steps()
        window_manager = context.window_manager
        window_manager.progress_begin(0, job.n_steps)
        self._timer = window_manager.event_timer_add(0.01, window=context.window)
        ModalRun.active = self

    def tick(self, context) -> set:
        """One step; ``{'RUNNING_MODAL'}`` while steps remain, else the run's outcome (results
        written on success). Any exception is reported and ends the run."""
        outcome = {'CANCELLED'}
        try:
            progress = next(self._steps, None)  # (steps done, description)
            if progress is not None:
                self._show_progress(context, *progress)
                outcome = {'RUNNING_MODAL'}
            else:
                outcome = _finish(self.job, context, self.report)
        except Exception as error:  # noqa: BLE001  (every failure must end the run, see report_failure)
            outcome = report_failure(self.report, error)
        finally:
            if outcome != {'RUNNING_MODAL'}:
                self.end(context)
        return outcome

    def cancel(self, context) -> set:
        self.end(context)
        self.report({'WARNING'}, "Identification cancelled; nothing was changed")
        return {'CANCELLED'}

    def _show_progress(self, context, done: int, message: str) -> None:
        context.window_manager.progress_update(done)
        if context.workspace is not None:
            context.workspace.status_text_set(f"Motion LDS: {message} ({done}/{self.job.n_steps}) - Esc to cancel")

    def end(self, context) -> None:
        """Remove the timer, progress bar and status text; safe to call twice."""
        if ModalRun.active is self:
            ModalRun.active = None
        if self._timer is None:
            return
        timer, self._timer = self._timer, None
        window_manager = context.window_manager
        try:
            window_manager.event_timer_remove(timer)
        finally:
            window_manager.progress_end()
            if context.workspace is not None:
                context.workspace.status_text_set(None)


def _finish(job: IdentificationJob, context, report) -> set:
    job.finish(context)
    report({'INFO'}, job.summary())
    return {'FINISHED'}


class MOTION_LDS_OT_identify(bpy.types.Operator):
    """Identify one linear dynamical system per clip, input kind and body part, and lay the
    reconstructions out beside the originals"""

    bl_idname = "motion_lds.identify"
    bl_label = "Identify & Reconstruct"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        settings = _settings(context)
        if ModalRun.active is not None:
            cls.poll_message_set("An identification is running; press Esc to cancel it")
            return False
        if not any(member.object is not None for member in settings.members):
            cls.poll_message_set("Add the armatures of the clips to the motion group first")
            return False
        if not settings.inputs:
            cls.poll_message_set("Choose at least one input kind")
            return False
        return True

    def _new_job(self, context):
        """The run's job, or None after reporting why it cannot start."""
        try:
            return IdentificationJob(context)
        except Exception as error:  # noqa: BLE001  (reported; see report_failure)
            report_failure(self.report, error)
            return None

    def execute(self, context):
        job = self._new_job(context)
        if job is None:
            return {'CANCELLED'}
        try:
            for _ in job.steps():
                pass
            return _finish(job, context, self.report)
        except Exception as error:  # noqa: BLE001
            return report_failure(self.report, error)

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        job = self._new_job(context)
        if job is None:
            return {'CANCELLED'}
        run = None
        try:
            run = ModalRun(context, job, self.report)
            context.window_manager.modal_handler_add(self)
        except Exception as error:  # noqa: BLE001
            if run is not None:
                run.end(context)
            return report_failure(self.report, error)
        self._run = run
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type == 'ESC':
            return self._run.cancel(context)
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        return self._run.tick(context)

    def cancel(self, context):
        """Blender ends the modal run (e.g. a file is loaded): clean up, write nothing."""
        self._run.end(context)


class MOTION_LDS_OT_clear_results(bpy.types.Operator):
    """Remove every object, action and collection Motion LDS created for this group
    (the original armatures and actions are never touched)"""

    bl_idname = "motion_lds.clear_results"
    bl_label = "Clear Results"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        settings = _settings(context)
        if not settings.results and not any(True for _ in bridge.owned_ids(_owner(context))):
            cls.poll_message_set("There are no results of this group to clear")
            return False
        return True

    def execute(self, context):
        settings = _settings(context)
        removed = bridge.clear_results(_owner(context))
        settings.results.clear()
        settings.medoid = ""
        settings.results_owner = ""
        settings.results_scope = ""
        self.report({'INFO'}, f"Removed {removed} result datablock(s)")
        return {'FINISHED'}


class MOTION_LDS_OT_select_result(bpy.types.Operator):
    """Select this result and make it active"""

    bl_idname = "motion_lds.select_result"
    bl_label = "Select Result"
    bl_options = {'REGISTER', 'UNDO'}

    index: bpy.props.IntProperty(name="Result", description="Row of the results table", min=0)

    def execute(self, context):
        results = _settings(context).results
        if self.index >= len(results) or results[self.index].object is None:
            self.report({'ERROR'}, "That result no longer exists; run Identify & Reconstruct again")
            return {'CANCELLED'}
        obj = results[self.index].object
        if obj.name not in context.view_layer.objects:
            self.report({'ERROR'}, f"'{obj.name}' is not in the current view layer")
            return {'CANCELLED'}
        for other in context.view_layer.objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {'FINISHED'}


classes = (MOTION_LDS_OT_identify, MOTION_LDS_OT_clear_results, MOTION_LDS_OT_select_result)
register, unregister = bpy.utils.register_classes_factory(classes)
