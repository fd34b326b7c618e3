"""Motion LDS headless batch: one group of clips -> identification -> reports, figures, a .blend.

Runs inside Blender or with the ``bpy`` module::

    blender --background --python scripts/motion_lds_batch.py -- --bvh a.bvh b.bvh --out results
    python scripts/motion_lds_batch.py --bvh a.bvh b.bvh --out results --sheet

It uses the installed Motion LDS extension when Blender has one, and otherwise loads
the extension from this checkout for this run only (nothing is written to the user's
Blender profile; scipy then comes from the wheel the extension bundles, cached in
``build/``). Bad input exits with status 2 and one line naming the file and problem;
the output folder receives its files only once all of them are complete.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib
import importlib.util
import os
import platform
import re
import shutil
import sys
import tempfile
import time
import warnings
import zipfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
INSIDE_BLENDER = "bpy" in sys.modules  # `blender --python` imports bpy before running this file
EXTENSION_ID = "motion_lds"
BLOCK_CHOICES = "auto|none|COLLECTION,..."
OUTPUTS = ("report.json", "report.csv", "rmse.svg", "inputs.svg", "presets.svg", "result.blend")
PRESET_NAMES = ("default", "paper")  # core.experiment.PRESETS, named before the core can be imported
# What a compared preset shares with the primary run: the group, its inputs and blocks, what is evaluated
# and how the data are cut; every identification option comes from the preset itself.
SHARED_WITH_COMPARED = ("inputs", "blocks", "evaluate", "warm_frames", "band", "horizon")


def _load_choices():
    """core/choices.py of this checkout, read before numpy, scipy or the extension are loaded."""
    spec = importlib.util.spec_from_file_location("motion_lds_choices", REPO_ROOT / "core" / "choices.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CHOICES = _load_choices()
PAPER_INPUTS = ",".join(CHOICES.PAPER_INPUTS)
KEY_TOLERANCE_DEG = CHOICES.KEY_TOLERANCE_DEG


class BatchError(Exception):
    """Bad input or environment; the message is the one line the user sees."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit status 2, as for every other bad input
        raise BatchError(f"{self.prog}: {message}")


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    parser = _Parser(prog="motion_lds_batch", description=__doc__.splitlines()[0],
                     epilog="Run inside Blender with '-- ARGS' after the script, or with the bpy module directly.")
    source = parser.add_argument_group("clips (one group of one action)")
    source.add_argument("--bvh", nargs="+", default=[], metavar="FILE", help="BVH files, one clip each")
    source.add_argument("--asf", nargs="+", default=[], metavar="SKELETON.asf",
                        help="Acclaim skeleton(s) of the --amc motions; with several (one per performer, as in "
                             "HDM05), each motion takes the one whose name is the longest prefix of its own")
    source.add_argument("--amc", nargs="+", default=[], metavar="FILE", help="Acclaim motions, one clip each")
    source.add_argument("--amc-fps", type=float, default=120.0, help="frame rate of the AMC files [Hz] (120)")
    source.add_argument("--skip-frames", type=int, default=0, metavar="N",
                        help="drop the first N frames of every BVH clip (CMU BVH: 1, a reference pose)")
    method = parser.add_argument_group("identification")
    method.add_argument("--inputs", default=PAPER_INPUTS,
                        help=f"comma-separated input kinds: {','.join(CHOICES.INPUT_KINDS)} "
                             f"(default: the paper's four, {PAPER_INPUTS})")
    method.add_argument("--order", default="auto",
                        help="model order per block: auto (chosen per block by held-out generation error) or "
                             "a positive integer")
    method.add_argument("--method", default=CHOICES.METHODS[0], choices=CHOICES.METHODS)
    method.add_argument("--blocks", default="auto", metavar=BLOCK_CHOICES,
                        help="body-part blocks: automatic bone collections, none (one model), or named ones")
    method.add_argument("--normalize", default=CHOICES.NORMALIZATIONS[0], choices=CHOICES.NORMALIZATIONS)
    method.add_argument("--exclude-root", action="store_true", help="leave the root out of multi-channel inputs")
    method.add_argument("--no-feedthrough", action="store_true", help="no direct input-to-output term (D = 0)")
    method.add_argument("--references-exclude-clip", action="store_true",
                        help="reconstruction: median/average/dba inputs from the other clips only (needs 3 clips); "
                             "the model is still fitted to the clip, so this is not a held-out evaluation")
    method.add_argument("--evaluate", default="reconstruction", metavar="reconstruction|generation|both",
                        help="comma-separated evaluations: reconstruction (the paper's, in-sample) and/or "
                             "generation (leave one performer out; needs 3 clips)")
    method.add_argument("--warm-frames", type=int, default=10, metavar="W",
                        help="generation: frames of the held-out clip its initial state comes from (10)")
    method.add_argument("--preset", default="default", choices=PRESET_NAMES,
                        help="paper: the paper's protocol as MATLAB n4sid runs it (D = 0, order from the Hankel "
                             "singular values in 1..10, raw Euler, unnormalised inputs, root included, per-clip); "
                             "it overrides those options")
    method.add_argument("--compare-preset", choices=PRESET_NAMES, metavar="|".join(PRESET_NAMES),
                        help="also run the group with this preset's own options (sharing only the clips, "
                             "--inputs, --blocks, --evaluate, --warm-frames, --band, --horizon, --frame-range and "
                             "the --max-order bound) and put both runs in the reports and presets.svg (Figs. 5-6 "
                             "side by side); the other options apply to the --preset run, which alone goes into "
                             "the .blend")
    method.add_argument("--model", default="auto", choices=("auto", "per-clip", "group"),
                        help="per-clip (the paper), group (one model per body part for all clips), or auto "
                             "(default): per-clip for reconstruction; in generation group when 3 or more clips "
                             "train it, else per-clip")
    method.add_argument("--representation", choices=CHOICES.REPRESENTATIONS,
                        help="rotations of the identified output and multi-channel inputs: euler (the paper) or "
                             "rotation_vector (per bone, relative to the group's mean orientation); default: the "
                             "core's, chosen by generation error")
    method.add_argument("--prior", choices=CHOICES.PRIORS,
                        help="a warped group reference the model describes the deviation from: auto (default: none "
                             "in reconstruction, the average in generation), none (the paper), median, average, dba")
    method.add_argument("--performer-offset", choices=CHOICES.PERFORMER_OFFSETS,
                        help="generation: warm (default) adds the performer's posture offset measured on the warm "
                             "frames to the prior; none is the paper")
    method.add_argument("--alignment", choices=("auto",) + CHOICES.ALIGNMENTS,
                        help="how the median/average/dba references are DTW-aligned to a clip: auto (default: closed "
                             "in reconstruction, open in generation), closed (the paper), centred (each clip less "
                             "its mean), open (centred, and a clip may begin and end inside the reference)")
    method.add_argument("--scaling", choices=CHOICES.SCALINGS,
                        help="channel weights before the SVD: channel (unit variance each, default), block (one "
                             "scale per body part) or floor (per channel with a variance floor)")
    method.add_argument("--max-order", type=int, metavar="N", help="upper bound of the automatic order per block")
    method.add_argument("--horizon", default="auto", help="block-Hankel horizon [frames]: auto or an integer >= 2")
    method.add_argument("--band", default="auto",
                        help="DTW Sakoe-Chiba radius [frames]: auto (unconstrained up to 2000 frames, then growing "
                             "like the square root of the length), none, or an integer >= 0")
    method.add_argument("--frame-range", nargs=2, type=int, metavar=("START", "END"),
                        help="use only scene frames START..END (inclusive) of every clip (frames start at 1)")
    generate = parser.add_argument_group("generation from a model (generated_*.bvh, also in the .blend)")
    generate.add_argument("--generate", action="append", default=[], metavar="MODE[:ARGS]",
                          help="drive a model with a new input (repeatable): extend:CYCLES, time:FACTOR, "
                               "scale:FACTOR, transfer:CLIP, reference:median|average|dba:FRAMES, "
                               "sine:period=P,cycles=N[,amplitude=A], pose_distance:period=P,cycles=N[,amplitude=A]")
    generate.add_argument("--generate-clip", metavar="NAME", help="whose model generates (default: the medoid)")
    generate.add_argument("--generate-input", metavar="KIND",
                          help="the model's input kind (default: the first of --inputs)")
    generate.add_argument("--generate-evaluation", choices=("reconstruction", "generation"),
                          help="the clip's own model or the one from the other clips (default: the first evaluated)")
    generate.add_argument("--save-models", metavar="DIR", help="write every model as a JSON model file into DIR")
    generate.add_argument("--load-models", metavar="DIR",
                          help="generate from the model files in DIR (checked against the clips) instead of "
                               "this run's models")
    output = parser.add_argument_group("output")
    output.add_argument("--out", required=True, metavar="DIR", help="folder for the reports, figures and .blend")
    output.add_argument("--name", help="group name (default: from the file names)")
    output.add_argument("--key-tolerance", default=str(KEY_TOLERANCE_DEG), metavar="DEG|none",
                        help="key results and generated clips within this rotation per curve [deg] (locations "
                             "within the distance it moves the end of a leg), keeping only the keys needed; none: "
                             f"a key on every frame (default {KEY_TOLERANCE_DEG})")
    output.add_argument("--sheet", action="store_true", help="render sheet.png, the poses side by side (Figs. 3-4)")
    output.add_argument("--every", type=int, default=30, metavar="N", help="frames between poses on the sheet")
    output.add_argument("--quiet", action="store_true", help="print only the final table")
    args = parser.parse_args(argv)
    if not args.bvh and not args.amc:
        raise BatchError("motion_lds_batch: give clips with --bvh FILE... and/or --asf SKELETON.asf --amc FILE...")
    if bool(args.asf) != bool(args.amc):
        raise BatchError("motion_lds_batch: --asf and --amc go together")
    if args.order != "auto" and not (args.order.isdigit() and int(args.order) >= 1):
        raise BatchError(f"motion_lds_batch: --order must be 'auto' or a positive integer, not {args.order!r}")
    args.evaluate = [e.strip() for e in args.evaluate.replace("both", "reconstruction,generation").split(",")
                     if e.strip()]
    bad = [e for e in args.evaluate if e not in ("reconstruction", "generation")] or (not args.evaluate and [""])
    if bad:
        raise BatchError(f"motion_lds_batch: unknown evaluation {bad[0]!r}; choose reconstruction, generation "
                         "or reconstruction,generation")
    if args.warm_frames < 1:
        raise BatchError("motion_lds_batch: --warm-frames must be at least 1")
    if args.max_order is not None and not 1 <= args.max_order <= 64:
        raise BatchError("motion_lds_batch: --max-order must be between 1 and 64")
    if args.horizon != "auto" and not (args.horizon.isdigit() and int(args.horizon) >= 2):
        raise BatchError(f"motion_lds_batch: --horizon must be 'auto' or an integer >= 2, not {args.horizon!r}")
    if args.band not in ("auto", "none") and not args.band.isdigit():
        raise BatchError(f"motion_lds_batch: --band must be 'auto', 'none' or an integer >= 0, not {args.band!r}")
    if args.frame_range is not None and not 1 <= args.frame_range[0] <= args.frame_range[1]:
        raise BatchError(f"motion_lds_batch: --frame-range needs 1 <= START <= END, not {args.frame_range}")
    if args.every < 1 or args.skip_frames < 0:
        raise BatchError("motion_lds_batch: --every must be at least 1 and --skip-frames at least 0")
    args.key_tolerance = _key_tolerance(args.key_tolerance)
    if args.compare_preset == args.preset:
        raise BatchError(f"motion_lds_batch: --compare-preset {args.compare_preset} is the --preset already; "
                         "compare with another preset")
    return args


def _key_tolerance(text: str) -> float | None:
    """--key-tolerance as a positive angle [deg], or None for a key on every frame."""
    if text == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= 45:  # NaN fails too
        raise BatchError(f"motion_lds_batch: --key-tolerance must be 'none' or an angle in (0, 45] degrees, "
                         f"not {text!r}")
    return value


def script_arguments() -> list[str]:
    """The script's own arguments: after '--' inside Blender, else everything after the script."""
    if "--" in sys.argv:
        return sys.argv[sys.argv.index("--") + 1:]
    return [] if INSIDE_BLENDER else sys.argv[1:]


# ---------------------------------------------------------------------------------------------
# Finding the extension


SUBMODULES = ("core.bvh", "core.acclaim", "core.experiment", "core.group_files", "core.signals", "core.report",
              "core.figures", "core.generate", "core.keyframes", "core.model_file", "core.sheet_layout", "operators.action_io", "operators.bridge",
              "operators.identify", "operators.import_acclaim", "operators.sheet", "operators.generate")


def load_extension(say):
    """The Motion LDS package with the submodules this script uses imported."""
    package = _find_extension(say)
    for name in SUBMODULES:
        importlib.import_module(f"{package.__name__}.{name}")
    return package


def _find_extension(say):
    """Installed and enabled, installed and now enabled, or this checkout."""
    import addon_utils
    import bpy

    for name in bpy.context.preferences.addons.keys():
        if name.rsplit(".", 1)[-1] == EXTENSION_ID:
            say(f"using the installed extension {name}")
            return importlib.import_module(name)
    for module in addon_utils.modules(refresh=False):
        if module.__name__.rsplit(".", 1)[-1] == EXTENSION_ID:
            bpy.ops.preferences.addon_enable(module=module.__name__)
            say(f"enabled the installed extension {module.__name__}")
            return importlib.import_module(module.__name__)
    return load_checkout(say)


def load_checkout(say):
    """Register the extension from this checkout for this process only."""
    ensure_scipy(say)
    spec = importlib.util.spec_from_file_location(EXTENSION_ID, REPO_ROOT / "__init__.py",
                                                  submodule_search_locations=[str(REPO_ROOT)])
    package = importlib.util.module_from_spec(spec)
    sys.modules[EXTENSION_ID] = package
    spec.loader.exec_module(package)
    package.register()
    say(f"using the extension from the checkout {REPO_ROOT}")
    return package


def ensure_scipy(say) -> None:
    """Make scipy importable: Blender does not ship it, the extension bundles its wheel."""
    if importlib.util.find_spec("scipy") is not None:
        return
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    import build_extension

    target = build_extension.TARGETS.get(f"{sys.version_info.major}.{sys.version_info.minor}")
    if target is None:
        raise BatchError(f"motion_lds_batch: no scipy wheel is defined for Python {sys.version.split()[0]}")
    machine = {"x86_64": "x64", "amd64": "x64", "arm64": "arm64", "aarch64": "arm64"}[platform.machine().lower()]
    system = {"Linux": "linux", "Windows": "windows", "Darwin": "macos"}[platform.system()]
    try:
        wheel = build_extension.ensure_wheels(target, [f"{system}-{machine}"], REPO_ROOT / "build" / "wheels",
                                              offline=False)[f"{system}-{machine}"]
    except build_extension.BuildError as error:
        raise BatchError(f"motion_lds_batch: {error}") from None
    site = REPO_ROOT / "build" / "site-packages" / wheel.stem
    if not (site / "scipy").is_dir():
        say(f"unpacking {wheel.name}")
        site.parent.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(dir=site.parent))  # renamed into place when complete
        with zipfile.ZipFile(wheel) as archive:
            archive.extractall(partial)
        os.replace(partial, site)
    sys.path.insert(0, str(site))


# ---------------------------------------------------------------------------------------------
# Clips in, results out


def read_clips(ext, args) -> list:
    """Parse every file with the core readers first: their errors name the file and line."""
    from_bvh = [ext.core.bvh.read_bvh(path, skip_frames=args.skip_frames) for path in args.bvh]
    skeletons = {path: ext.core.acclaim.parse_asf(Path(path)) for path in args.asf}
    asf_for = ext.core.group_files.asf_for
    from_amc = [ext.core.acclaim.parse_amc(Path(path), skeletons[asf_for(path, args.asf)]) for path in args.amc]
    return from_bvh, from_amc


def check_files(args) -> None:
    for path in [*args.bvh, *args.amc, *args.asf]:
        if not Path(path).is_file():
            raise BatchError(f"motion_lds_batch: '{path}': no such file")
        if not os.access(path, os.R_OK):
            raise BatchError(f"motion_lds_batch: '{path}': not readable")


def import_clips(ext, args, motions_bvh, frame_total, scratch: Path) -> list:
    """Blender's BVH importer (and the extension's Acclaim importer); one armature per clip."""
    import bpy

    context = bpy.context
    for obj in list(bpy.data.objects):  # an empty scene, without resetting the loaded extension
        bpy.data.objects.remove(obj)
    objects = []
    for path, motion in zip(args.bvh, motions_bvh):
        source = Path(path).resolve()
        if args.skip_frames:  # the importer reads whole files: give it the clip without its leading frames
            source = scratch / source.name
            ext.core.bvh.write_bvh(motion, source)
        result = bpy.ops.import_anim.bvh(filepath=str(source), update_scene_fps=True, update_scene_duration=False)
        if result != {'FINISHED'}:
            raise BatchError(f"motion_lds_batch: '{path}': Blender's BVH importer failed")
        obj = context.view_layer.objects.active
        obj.name = Path(path).stem
        objects.append(obj)
    for path in args.amc:
        context.scene.render.fps, context.scene.render.fps_base = round(args.amc_fps), 1.0
        skeleton = Path(ext.core.group_files.asf_for(path, args.asf)).resolve()
        obj = ext.operators.import_acclaim.load(context, str(skeleton),
                                                [str(Path(path).resolve())], amc_fps=args.amc_fps,
                                                report=lambda *_: None)
        obj.name = Path(path).stem
        objects.append(obj)
    context.scene.frame_start, context.scene.frame_end = 1, frame_total
    return objects


def configure(ext, args, objects, group_name) -> None:
    import bpy

    settings = bpy.context.scene.motion_lds
    settings.members.clear()
    for obj in objects:
        settings.members.add().object = obj
    settings.group_name = group_name
    kinds = [kind.strip() for kind in args.inputs.split(",") if kind.strip()]
    known = ext.core.signals.INPUT_KINDS
    unknown = [kind for kind in kinds if kind not in known]
    if unknown or not kinds:
        raise BatchError(f"motion_lds_batch: unknown input kind {unknown[0] if unknown else '(none)'!r}; "
                         f"choose from {','.join(known)}")
    settings.inputs = set(kinds)
    settings.order_auto = args.order == "auto"
    if args.order != "auto":
        settings.order = int(args.order)
    settings.evaluate = set(args.evaluate)
    settings.warm_frames, settings.model, settings.preset = args.warm_frames, args.model, args.preset
    settings.method, settings.normalize = args.method, args.normalize
    settings.exclude_root, settings.feedthrough = args.exclude_root, not args.no_feedthrough
    settings.references_exclude_clip = args.references_exclude_clip
    for name in ("representation", "prior", "performer_offset", "scaling", "alignment"):
        if getattr(args, name) is not None:  # None: the core's default, which the panel's property holds
            setattr(settings, name, getattr(args, name))
    settings.reduce_keys = args.key_tolerance is not None
    if args.key_tolerance is not None:
        settings.key_tolerance = args.key_tolerance
    settings.use_blocks = args.blocks != "none"
    if args.blocks == "none":
        return
    bpy.ops.motion_lds.assign_body_parts()
    if args.blocks != "auto":
        wanted = [name.strip() for name in args.blocks.split(",") if name.strip()]
        offered = {block.name for block in settings.blocks}
        missing = [name for name in wanted if name not in offered]
        if missing:
            raise BatchError(f"motion_lds_batch: bone collection '{missing[0]}' not found on '{objects[0].name}' "
                             f"(it has: {', '.join(sorted(offered)) or 'none'})")
        for block in settings.blocks:
            block.use = block.name in wanted


def identify(ext, args, say):
    import bpy

    job = ext.operators.identify.IdentificationJob(bpy.context, max_order=args.max_order)
    band = {"auto": "auto", "none": None}.get(args.band) if not args.band.isdigit() else int(args.band)
    horizon = "auto" if args.horizon == "auto" else int(args.horizon)
    settings = dataclasses.replace(job.gathered.settings, band=band, horizon=horizon)
    job.replan(settings, frame_range=None if args.frame_range is None else tuple(args.frame_range))
    for done, message in job.steps():
        say(f"[{done:>3}/{job.n_steps}] {message}")
    job.finish(bpy.context)
    say(job.summary())
    return job


def compared_settings(ext, args, job):
    """The core settings of the --compare-preset run: that preset's own options on the shared ones."""
    import bpy

    primary = job.gathered.settings
    bound = args.max_order
    if bound is None and ext.preferences.preferences(bpy.context) is not None:  # as the job resolves it
        bound = ext.preferences.preferences(bpy.context).max_auto_order
    shared = {name: getattr(primary, name) for name in SHARED_WITH_COMPARED}
    own = ext.core.experiment.PRESETS[args.compare_preset]
    return ext.core.experiment.preset_settings(args.compare_preset, **{**shared, "max_order": bound, **own})


def run_compared(ext, args, job, say) -> dict:
    """{preset: ExperimentResult} of --compare-preset (empty without it), on the job's clips and frames.

    The core alone runs it: its results go into the reports and presets.svg, not into the scene.
    """
    if args.compare_preset is None:
        return {}
    name = args.compare_preset
    try:
        experiment = ext.core.experiment.Experiment(job.gathered.motions, compared_settings(ext, args, job))
        for done, message in experiment.steps():
            say(f"[{done:>3}/{experiment.n_steps}] preset {name}: {message}")
    except ValueError as error:
        raise ValueError(f"--compare-preset {name}: {error}") from None
    return {name: experiment.result}


def report_document(ext, args, job, compared: dict) -> dict:
    """The report.json document of the run (with ``presets`` when a preset was compared)."""
    import bpy

    files = [str(Path(f).resolve()) for f in [*args.bvh, *args.amc]]
    report = ext.core.report.build_report(job.experiment.result, job.experiment.group,
                                          blender=bpy.app.version_string, files=files, preset=args.preset,
                                          compared=compared)
    owner = bpy.context.scene.motion_lds.results_owner
    action_io = ext.operators.action_io
    keys = ext.core.keyframes.combined(filter(None, (action_io.key_report(action) for action in bpy.data.actions
                                                     if action.get(action_io.OWNER_PROPERTY) == owner)))
    if keys is not None:
        report["keys"] = keys.as_dict()
    return report


def write_outputs(ext, args, job, report: dict, compared: dict, staging: Path, say) -> list[Path]:
    """Every output into ``staging``; returns their paths (moved into --out by the caller)."""
    import bpy

    result = job.experiment.result
    written = {
        "report.json": ext.core.report.report_json(report),
        "report.csv": ext.core.report.report_csv(report),
        "rmse.svg": ext.core.figures.rmse_figure(result),
        "inputs.svg": ext.core.figures.inputs_figure(result) if ext.core.figures.has_input_channels(result) else None,
        "presets.svg": ext.core.figures.presets_figure({args.preset: result, **compared}) if compared else None,
    }
    paths = []
    for name, text in written.items():
        if text is not None:
            (staging / name).write_text(text, encoding="utf-8")
            paths.append(staging / name)
    if args.sheet:
        say("rendering the comparison sheet")
        with silenced(stderr=True):  # Blender's render chatter and the headless EGL warning
            paths.append(render_sheet(ext, args, job, staging / "sheet.png"))
    with silenced():
        # compressed: keys and model texts shrink about 20 times, and Blender opens it as any other file
        bpy.ops.wm.save_as_mainfile(filepath=str(staging / "result.blend"), copy=True, check_existing=False,
                                    compress=True)
    paths.append(staging / "result.blend")
    return paths


def render_sheet(ext, args, job, path: Path) -> Path:
    """The medoid's rows (original, each input over a ghost of the original, Generate's clips) every
    ``--every`` frames, as in Figs. 3-4, as the panel's Render Comparison Sheet draws them."""
    import bpy

    settings = bpy.context.scene.motion_lds
    result = job.experiment.result
    clip = result.medoid or result.clips[0]
    sheet = ext.operators.sheet
    # the title says which frames of the files the sheet starts from when --skip-frames dropped some
    note = f"file frames from {args.skip_frames + 1} (--skip-frames {args.skip_frames})" if args.skip_frames else ""
    title = ext.core.sheet_layout.title(settings.group_name, clip, result.settings.evaluate, note=note)
    # a --frame-range run shows the frames its results cover, as the panel's Render Comparison Sheet does
    return sheet.render_sheet(bpy.context, sheet.comparison_rows(settings, clip), every=args.every, filepath=path,
                              group_name=settings.results_owner, frames=sheet.result_frames(settings, clip),
                              title=title)


def load_models(ext, args) -> dict:
    """{(clip, kind, evaluation): (SourceModel, None)} from --load-models (empty without it)."""
    if not args.load_models:
        return {}
    return {(s.clip, s.kind, s.evaluation): (s, None) for s in ext.core.model_file.load_all(args.load_models)}


def model_sources(ext, job) -> list:
    """Every model of the run as a :class:`core.generate.SourceModel`."""
    result = job.experiment.result
    return [ext.core.generate.source_model(result, clip, kind, evaluation) for evaluation in result.settings.evaluate
            for clip in result.clips for kind in result.settings.inputs]


def generate_clips(ext, args, job, loaded: dict, staging: Path, say) -> list[Path]:
    """Each --generate mode applied to the chosen model: generated_*.bvh in ``staging``, armatures in the scene.

    Every clip is generated before the first file or armature is written.
    """
    import bpy

    result, motions = job.experiment.result, job.gathered.motions
    for source, _ in loaded.values():  # a model file for another skeleton is refused even when unused
        try:
            source.check_clip(motions[0])
        except ValueError as error:
            raise BatchError(f"motion_lds_batch: the {source.kind} model of clip '{source.clip}' in "
                             f"'{args.load_models}' does not fit these clips: {error}") from None
    if not args.generate:
        return []
    generate = ext.core.generate
    clip = args.generate_clip or result.medoid or _medoid(ext, motions)
    kind = args.generate_input or result.settings.inputs[0]
    evaluation = args.generate_evaluation or result.settings.evaluate[0]
    models = loaded or {key: (generate.source_model(result, *key), result.get(*key).input)
                        for key in ((c, k, e) for e in result.settings.evaluate for c in result.clips
                                    for k in result.settings.inputs)}
    if (clip, kind, evaluation) not in models:
        offered = ", ".join(f"{c}/{k}/{e}" for c, k, e in models)
        raise BatchError(f"motion_lds_batch: no {evaluation} model of clip '{clip}' with the {kind} input "
                         f"(models: {offered})")
    source, own_input = models[(clip, kind, evaluation)]
    clips = [generate.generate(source, generate.build_input(text, source, motions, own_input=own_input), motions)
             for text in args.generate]
    paths = []
    for motion in clips:
        path = staging / ("generated_" + re.sub(r"[^A-Za-z0-9._-]+", "_", f"{kind} {motion.name}") + ".bvh")
        ext.core.bvh.write_bvh(ext.core.bvh.with_identity_rest(motion, axes=_file_axes()), path)
        settings = bpy.context.scene.motion_lds
        ext.operators.generate.write_generated(bpy.context, job.gathered, motion, owner=settings.results_owner,
                                               key_tolerance_deg=ext.operators.bridge.key_tolerance(settings))
        say(f"generated {motion.name} ({motion.n_frames} frames) with the {kind} model ({evaluation})")
        paths.append(path)
    return paths


def _file_axes():
    """Armature space -> BVH axes: the inverse of the importers' axis conversion (-Z forward, Y up)."""
    from bpy_extras.io_utils import axis_conversion

    return [list(row) for row in axis_conversion(from_forward='-Z', from_up='Y').to_3x3().transposed()]


def _medoid(ext, motions) -> str:
    if len(motions) < 2:
        return motions[0].name
    return motions[ext.core.signals.GroupAlignment(motions).medoid].name


def publish(paths: list[Path], out: Path) -> list[Path]:
    """Move finished files into ``out`` (each os.replace is atomic on one file system)."""
    out.mkdir(parents=True, exist_ok=True)
    published = []
    for path in paths:
        target = out / path.name
        os.replace(path, target)
        published.append(target)
    return published


def check_output_folder(out: Path) -> tuple[Path, Path]:
    """(output folder, the folder to stage files in): the nearest existing one, which must be writable."""
    out = out.resolve()
    if out.exists() and not out.is_dir():
        raise BatchError(f"motion_lds_batch: output '{out}' exists and is not a folder")
    existing = out if out.exists() else next(p for p in out.parents if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise BatchError(f"motion_lds_batch: output folder '{out}' cannot be written")
    return out, existing


@contextlib.contextmanager
def writing_into(out: Path):
    """An OSError while writing the outputs names the output folder, not the staged file inside it."""
    try:
        yield
    except OSError as error:
        raise BatchError(f"motion_lds_batch: output folder '{out}' cannot be written: "
                         f"{error.strerror or error}") from None


@contextlib.contextmanager
def silenced(enabled: bool = True, *, stderr: bool = False):
    """Mute stdout (and stderr if asked), including Blender's C-level prints, while enabled.

    Errors still surface: they are exceptions, printed by :func:`main` after this exits.
    """
    if not enabled:
        yield
        return
    descriptors = (1, 2) if stderr else (1,)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in descriptors}
    try:
        with open(os.devnull, "w") as devnull:
            for fd in descriptors:
                os.dup2(devnull.fileno(), fd)
            with contextlib.redirect_stdout(devnull):
                yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)


def run(args, say) -> int:
    out, writable = check_output_folder(Path(args.out))
    if args.save_models:
        check_output_folder(Path(args.save_models))
    check_files(args)
    import bpy  # noqa: F401  (after argument checks, so --help and bad arguments are fast)

    ext = load_extension(say)
    for text in args.generate:  # mode texts are checked before any work
        ext.core.generate.parse_mode(text)
    motions_bvh, motions_amc = read_clips(ext, args)
    files = ext.core.group_files
    if len(motions_bvh) > 1:  # Acclaim clips share their one ASF; mixed groups are checked on the armatures
        files.check_same_skeleton([(p, m.skeleton.bone_names) for p, m in zip(args.bvh, motions_bvh)])
    files.check_same_rate([*args.bvh, *args.amc], [m.fps for m in motions_bvh] + [args.amc_fps] * len(motions_amc))
    frames = [m.n_frames for m in [*motions_bvh, *motions_amc]]
    group_name = args.name or files.group_name([*args.bvh, *args.amc])
    with writing_into(out):
        staging = Path(tempfile.mkdtemp(prefix=".motion_lds-", dir=writable))  # same file system: atomic moves
    try:
        with silenced():  # the importers' own parse/progress chatter
            objects = import_clips(ext, args, motions_bvh, max(frames), staging)
        say(f"imported {len(objects)} clips: " + ", ".join(f"{o.name} ({n} frames)" for o, n in zip(objects, frames)))
        for scratch_file in staging.iterdir():
            scratch_file.unlink()
        with silenced():
            configure(ext, args, objects, group_name)
        loaded = load_models(ext, args)
        job = identify(ext, args, say)
        compared = run_compared(ext, args, job, say)
        generated = generate_clips(ext, args, job, loaded, staging, say)
        models = model_sources(ext, job) if args.save_models else []
        with writing_into(out), silenced(args.quiet):
            report = report_document(ext, args, job, compared)
            paths = write_outputs(ext, args, job, report, compared, staging, say)
        with writing_into(out):
            published = publish(generated + paths, out)
        if models:
            published += ext.core.model_file.save_all(models, Path(args.save_models))
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    say("wrote " + ", ".join(str(p) for p in published))
    result = job.experiment.result
    print(f"\n{group_name}: mean rotation RMSE per clip and input (medoid {result.medoid})")
    print("\n\n".join(result.format_table(evaluation) for evaluation in result.settings.evaluate))
    for name, other in compared.items():
        print(f"\npreset {name}: mean rotation RMSE per clip and input (medoid {other.medoid})")
        print("\n\n".join(other.format_table(evaluation) for evaluation in other.settings.evaluate))
    if compared:
        print("\n" + ext.core.report.presets_table(report))
    return 0


def _show_warnings(say) -> None:
    """Warnings (identification warnings, also in report.json) as one progress line each on stdout, so
    that stderr holds only the one line of an error and --quiet mutes them."""
    warnings.showwarning = lambda message, category, *_: say(f"warning: {category.__name__}: {message}")


def main() -> int:
    started = time.perf_counter()
    try:
        args = parse_arguments(script_arguments())
        say = (lambda message: None) if args.quiet else (lambda message: print(message, flush=True))
        _show_warnings(say)
        status = run(args, say)
        say(f"done in {time.perf_counter() - started:.1f} s")
        return status
    except BatchError as error:
        print(error, file=sys.stderr)
    except (ValueError, OSError) as error:
        print(f"motion_lds_batch: {error}", file=sys.stderr)
    except RuntimeError as error:  # bpy.ops reports an operator's ERROR as RuntimeError("Error: ...")
        print(f"motion_lds_batch: {str(error).strip().removeprefix('Error: ').splitlines()[0]}", file=sys.stderr)
    except Exception as error:  # a bug, not bad input: still one line, and a different status
        print(f"motion_lds_batch: internal error: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    return 2


if __name__ == "__main__":
    status = main()
    if INSIDE_BLENDER:
        sys.exit(status)
    # With the bpy module, Python's interpreter teardown can crash inside Blender (SIGSEGV) after
    # rendering; everything is written and flushed by now, so leave with the real status.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
