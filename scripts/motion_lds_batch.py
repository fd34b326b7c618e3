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
import errno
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
OUTPUTS = ("report.json", "report.csv", "rmse.svg", "inputs.svg", "presets.svg", "result.blend")
# What a compared preset shares with the primary run: the group, its inputs and blocks, what is evaluated
# and how the data are cut; every identification option comes from the preset itself.
SHARED_WITH_COMPARED = ("inputs", "blocks", "evaluate", "warm_frames", "band", "horizon")
FULL_DISK_BYTES = 1 << 20  # [bytes] less free space than this where a save failed: say the disk is full
EXIT_INTERRUPTED = 130  # the shell's status for SIGINT


def _load_core_modules(*names: str):
    """Standard-library modules of this checkout's core (the table of options, the output rules, text), read
    before numpy, scipy or the extension are loaded: the core package is loaded under a name of its own."""
    name = "motion_lds_batch_core"
    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / "core" / "__init__.py",
                                                  submodule_search_locations=[str(REPO_ROOT / "core")])
    package = importlib.util.module_from_spec(spec)
    sys.modules[name] = package
    spec.loader.exec_module(package)
    return [importlib.import_module(f"{name}.{module}") for module in names]


OPTIONS, OWNED, TEXT, CHOICES = _load_core_modules("options", "owned_output", "text", "choices")
KEY_TOLERANCE_DEG = CHOICES.KEY_TOLERANCE_DEG
WRITER = "motion_lds_batch"
PRESET_NAMES = tuple(OPTIONS.PRESETS)
BLOCKS_HELP = ("body-part blocks: automatic bone collections, none (one model), or the named bone collections "
               "(comma-separated)")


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
    source.add_argument("--amc-fps", type=float, default=OPTIONS.DEFAULT_AMC_FPS,
                        help=f"frame rate of the AMC files [Hz] ({OPTIONS.DEFAULT_AMC_FPS:g})")
    source.add_argument("--skip-frames", type=int, default=0, metavar="N",
                        help="drop the first N frames of every BVH clip (CMU BVH: 1, a reference pose)")
    method = parser.add_argument_group("identification (docs/options.md)")
    OPTIONS.add_arguments(method, blocks_help=BLOCKS_HELP)
    method.add_argument("--preset", default="default", choices=PRESET_NAMES,
                        help="paper: the paper's protocol as MATLAB n4sid runs it (D = 0, order from the Hankel "
                             "singular values in 1..10, raw Euler, unnormalised inputs, root included, per-clip); "
                             "its values are defaults, and the options given explicitly win")
    method.add_argument("--compare-preset", choices=PRESET_NAMES, metavar="|".join(PRESET_NAMES),
                        help="also run the group with this preset's own options (sharing only the clips, "
                             "--inputs, --blocks, --evaluate, --warm-frames, --band, --horizon, --frame-range and "
                             "the --max-order bound) and put both runs in the reports and presets.svg (Figs. 5-6 "
                             "side by side); the other options apply to the --preset run, which alone goes into "
                             "the .blend")
    method.add_argument("--frame-range", nargs=2, type=int, metavar=("START", "END"),
                        help="use only scene frames START..END (inclusive) of every clip (frames start at 1)")
    generate = parser.add_argument_group("generation from a model (generated_*.bvh, also in the .blend)")
    generate.add_argument("--generate", action="append", default=[], metavar="MODE[:ARGS]",
                          help="drive a model with a new input (repeatable): extend:CYCLES, time:FACTOR, "
                               "scale:FACTOR, transfer:CLIP, reference:median|average|dba:FRAMES, "
                               "sine:[period=P,]cycles=N[,amplitude=A], "
                               "pose_distance:[period=P,]cycles=N[,amplitude=A] "
                               "(no period: the clip's own cycle)")
    generate.add_argument("--no-keep-feet-planted", action="store_true",
                          help="leave the feet as the model generates them, sliding or not (by default each ankle "
                               "is held still where it touches the ground, the legs bent to reach it)")
    generate.add_argument("--allow-outside-envelope", action="store_true",
                          help="write a generated clip that leaves its source clip's envelope (joint rotation "
                               "ranges, root height and speed, per-frame change), flagged in its name and the log, "
                               "instead of refusing it (exit 2)")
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
    try:
        args.chosen = OPTIONS.chosen_values(args)  # what the user set explicitly: it wins over the preset
    except ValueError as error:
        raise BatchError(f"motion_lds_batch: {error}") from None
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
              "core.figures", "core.generate", "core.guard", "core.keyframes", "core.limits", "core.locomotion",
              "core.model_file", "core.sheet_layout", "adapters.action_io", "adapters.bridge", "adapters.sheet",
              "operators.identify", "operators.import_acclaim", "operators.generate")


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
    """Every input exists, is a regular file (a FIFO would block the readers), is readable, and is given once."""
    seen = {}
    for path in [*args.bvh, *args.amc, *args.asf]:
        if not Path(path).exists():
            raise BatchError(f"motion_lds_batch: '{path}': no such file")
        if not Path(path).is_file():
            raise BatchError(f"motion_lds_batch: '{path}': not a regular file")
        if not os.access(path, os.R_OK):
            raise BatchError(f"motion_lds_batch: '{path}': not readable")
        identity = os.stat(path)
        key = (identity.st_dev, identity.st_ino)  # the same file under two names, links included
        if key in seen:
            raise BatchError(f"motion_lds_batch: '{path}' and '{seen[key]}' are the same file; give each clip once")
        seen[key] = path


def import_clips(ext, args, motions_bvh, frame_total, scratch: Path) -> list:
    """Blender's BVH importer (and the extension's Acclaim importer); one armature per clip."""
    import bpy

    context = bpy.context
    for obj in list(bpy.data.objects):  # an empty scene, without resetting the loaded extension
        bpy.data.objects.remove(obj)
    objects = []
    for path, motion in zip(args.bvh, motions_bvh):
        source = Path(path).resolve()
        # the importer reads whole files, in one layout: give it the clip without its leading frames, and a
        # file it would misread (a BOM, a brace beside ROOT) as the copy the core writes of what it read
        if args.skip_frames or motion.metadata["blender_layout_problem"]:
            source = scratch / source.name
            ext.core.bvh.write_bvh(motion, source)
        result = bpy.ops.import_anim.bvh(filepath=str(source), update_scene_fps=True, update_scene_duration=False)
        if result != {'FINISHED'}:
            raise BatchError(f"motion_lds_batch: '{path}': Blender's BVH importer failed")
        obj = context.view_layer.objects.active
        obj.name = TEXT.printable(Path(path).stem)  # clip names are printed: no terminal escapes
        objects.append(obj)
    for path in args.amc:
        context.scene.render.fps, context.scene.render.fps_base = round(args.amc_fps), 1.0
        skeleton = Path(ext.core.group_files.asf_for(path, args.asf)).resolve()
        obj = ext.operators.import_acclaim.load(context, str(skeleton),
                                                [str(Path(path).resolve())], amc_fps=args.amc_fps,
                                                report=lambda *_: None)
        obj.name = TEXT.printable(Path(path).stem)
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
    settings.preset = args.preset
    if args.frame_range is not None:
        settings.use_frame_range = True
        settings.frame_start, settings.frame_end = 0, args.frame_range[1]
        settings.frame_start = args.frame_range[0]
    settings.reduce_keys = args.key_tolerance is not None
    if args.key_tolerance is not None:
        settings.key_tolerance = args.key_tolerance
    blocks = args.chosen.get("blocks", "auto")
    settings.use_blocks = blocks != "none"
    if blocks == "none":
        return
    bpy.ops.motion_lds.assign_body_parts()
    if blocks != "auto":
        offered = {block.name for block in settings.blocks}
        missing = [name for name in blocks if name not in offered]
        if missing:
            raise BatchError(f"motion_lds_batch: bone collection '{missing[0]}' not found on '{objects[0].name}' "
                             f"(it has: {', '.join(sorted(offered)) or 'none'})")
        for block in settings.blocks:
            block.use = block.name in blocks


def identify(ext, args, say):
    """The run of the scene's group (members, blocks, frame range and preset from :func:`configure`) with
    the options given on the command line."""
    import bpy

    chosen = {name: value for name, value in args.chosen.items() if name != "blocks"}  # blocks: the scene's
    job = ext.operators.identify.IdentificationJob(bpy.context, chosen=chosen)
    for done, message in job.steps():
        say(f"[{done:>3}/{job.n_steps}] {message}")
    job.finish(bpy.context)
    say(job.summary())
    return job


def compared_settings(ext, args, job):
    """The core settings of the --compare-preset run: that preset's own options on the shared ones."""
    import bpy

    primary = job.gathered.settings
    shared = {name: getattr(primary, name) for name in SHARED_WITH_COMPARED}
    bound = args.chosen.get("max_order")
    if bound is None and ext.preferences.preferences(bpy.context) is not None:  # as the job resolves it
        bound = ext.preferences.preferences(bpy.context).max_auto_order
    if "max_order" not in ext.core.experiment.PRESETS[args.compare_preset]:
        shared["max_order"] = bound
    return ext.core.experiment.preset_settings(args.compare_preset, **shared)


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
    action_io = ext.adapters.action_io
    keys = ext.core.keyframes.combined(filter(None, (action_io.key_report(action) for action in bpy.data.actions
                                                     if action.get(action_io.OWNER_PROPERTY) == owner)))
    if keys is not None:
        report["keys"] = keys.as_dict()
    return report


def write_outputs(ext, args, job, report: dict, compared: dict, staging: Path, say) -> list[Path]:
    """Every output into ``staging``; returns their paths (moved into --out by the caller)."""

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
        save_blend(staging / "result.blend")
    paths.append(staging / "result.blend")
    return paths


def save_blend(path: Path) -> None:
    """A copy of the scene as ``path``; OSError when Blender cannot write it.

    Blender reports a failed save (a full disk included) as RuntimeError("Error: No such file or
    directory"), from renaming the partial file it could not complete; the free space says why.
    """
    import bpy

    try:
        # compressed: keys and model texts shrink about 20 times, and Blender opens it as any other file
        bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True, check_existing=False, compress=True)
    except RuntimeError as error:
        reason = str(error).strip().removeprefix("Error: ").splitlines()[0]
        free = shutil.disk_usage(path.parent).free
        hint = f"; the disk is full ({free} bytes free)" if free < FULL_DISK_BYTES else ""
        raise OSError(errno.EIO, f"Blender could not save {path.name} ({reason}){hint}") from None


def render_sheet(ext, args, job, path: Path) -> Path:
    """The medoid's rows (original, each input over a ghost of the original, Generate's clips) every
    ``--every`` frames, as in Figs. 3-4, as the panel's Render Comparison Sheet draws them."""
    import bpy

    settings = bpy.context.scene.motion_lds
    result = job.experiment.result
    clip = result.medoid or result.clips[0]
    sheet = ext.adapters.sheet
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


def generate_clips(ext, args, job, loaded: dict, staging: Path, say) -> tuple[list[Path], list[dict]]:
    """Each --generate mode applied to the chosen model: generated_*.bvh in ``staging``, armatures in the scene,
    and report.json's ``generated`` entries (foot skate and drift beside the source clip's).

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
        return [], []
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
    clips = [generate.generate(source, generate.build_input(text, source, motions, own_input=own_input), motions,
                               allow_outside_envelope=args.allow_outside_envelope,
                               keep_feet_planted=not args.no_keep_feet_planted) for text in args.generate]
    paths, entries = [], []
    source_clip = job.experiment.group[[m.name for m in job.experiment.group].index(source.clip)]
    for motion in clips:
        path = staging / ("generated_" + re.sub(r"[^A-Za-z0-9._-]+", "_", f"{kind} {motion.name}") + ".bvh")
        ext.core.bvh.write_bvh(ext.core.bvh.with_identity_rest(motion, axes=_file_axes()), path)
        settings = bpy.context.scene.motion_lds
        ext.operators.generate.write_generated(bpy.context, job.gathered, motion, owner=settings.results_owner,
                                               key_tolerance_deg=ext.adapters.bridge.key_tolerance(settings))
        say(f"generated {motion.name} ({motion.n_frames} frames) with the {kind} model ({evaluation})")
        if "outside_envelope" in motion.metadata:  # kept by --allow-outside-envelope: never reported as clean
            say("warning: outside the envelope, kept by --allow-outside-envelope: "
                f"{motion.metadata['outside_envelope']}")
        measured = ext.core.locomotion.beside_source(motion, source_clip)
        if measured:
            say(f"  foot skate {measured['foot_skate']:.2f} leg lengths/s "
                f"(source {measured['source_foot_skate']:.2f}), "
                f"heading drift {measured['heading_drift']:+.1f} deg/s "
                f"(source {measured['source_heading_drift']:+.1f})")
        entries.append({"name": motion.name, "mode": motion.metadata["mode"], "clip": source.clip, "input": kind,
                        "evaluation": evaluation, "frames": motion.n_frames,
                        "outside_envelope": motion.metadata.get("outside_envelope"), **measured})
        paths.append(path)
    return paths, entries


def _file_axes():
    """Armature space -> BVH axes: the inverse of the importers' axis conversion (-Z forward, Y up)."""
    from bpy_extras.io_utils import axis_conversion

    return [list(row) for row in axis_conversion(from_forward='-Z', from_up='Y').to_3x3().transposed()]


def _medoid(ext, motions) -> str:
    if len(motions) < 2:
        return motions[0].name
    return motions[ext.core.signals.GroupAlignment(motions).medoid].name


def check_output_folders(args) -> dict[str, Path]:
    """{flag: folder} of the run's outputs, refused when one is, holds or lies inside an input."""
    outputs = {"--out": Path(args.out).resolve()}
    if args.save_models:
        outputs["--save-models"] = Path(args.save_models).resolve()
    for flag, folder in outputs.items():
        if folder.exists() and not folder.is_dir():
            raise BatchError(f"motion_lds_batch: {flag} '{folder}' exists and is not a folder")
    inputs = [*args.bvh, *args.amc, *args.asf, *([args.load_models] if args.load_models else [])]
    try:
        OWNED.check_apart(outputs, inputs)
    except OWNED.OutputError as error:
        raise BatchError(f"motion_lds_batch: {error}") from None
    return outputs


@contextlib.contextmanager
def holding(folders):
    """Hold every output folder for this run (one run per folder); stale staging of dead runs is removed."""
    with contextlib.ExitStack() as stack:
        try:
            for folder in dict.fromkeys(folders):
                stack.enter_context(OWNED.hold(folder, WRITER))
                OWNED.remove_stale_staging(folder)
        except OWNED.OutputError as error:
            raise BatchError(f"motion_lds_batch: {error}") from None
        yield


def check_replaceable(folder: Path, names) -> None:
    """Refuse, before anything is written, to replace an entry Motion LDS did not write."""
    try:
        OWNED.check_replaceable(folder, names)
    except OWNED.OutputError as error:
        raise BatchError(f"motion_lds_batch: {error}") from None


def publish(outputs: list[Path], out: Path, models: list[Path], models_folder: Path | None) -> list[Path]:
    """Move the finished outputs into ``out`` and the model files into ``models_folder``; every target is
    checked before the first move, and each move (os.replace) is atomic on one file system."""
    check_replaceable(out, [path.name for path in outputs])
    if models:
        check_replaceable(models_folder, [path.name for path in models])
    published = OWNED.move_owned(outputs, out, WRITER)
    if models:
        published += OWNED.move_owned(models, models_folder, WRITER)
    return published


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
    check_files(args)
    outputs = check_output_folders(args)
    out, models_folder = outputs["--out"], outputs.get("--save-models")
    with writing_into(out), holding(outputs.values()):
        check_replaceable(out, [*OUTPUTS, "sheet.png"])
        with OWNED.staged_in(out, "batch") as staging:
            ext, job, compared, report, published = run_staged(args, say, out, models_folder, staging)
    group_name = bpy_group_name()
    say("wrote " + ", ".join(str(p) for p in published))
    print_tables(ext, job, compared, report, group_name)
    return 0


def run_staged(args, say, out: Path, models_folder: Path | None, staging: Path):
    """Read, identify, generate and write everything into ``staging``, then publish it."""
    import bpy  # noqa: F401  (after argument checks, so --help and bad arguments are fast)

    ext = load_extension(say)
    for text in args.generate:  # mode texts are checked before any work
        ext.core.generate.parse_mode(text)
    ext.core.limits.check_fps(args.amc_fps, "--amc-fps")
    motions_bvh, motions_amc = read_clips(ext, args)
    files = ext.core.group_files
    if len(motions_bvh) > 1:  # Acclaim clips share their one ASF; mixed groups are checked on the armatures
        files.check_same_skeleton([(p, m.skeleton.bone_names) for p, m in zip(args.bvh, motions_bvh)])
    files.check_same_rate([*args.bvh, *args.amc], [m.fps for m in motions_bvh] + [args.amc_fps] * len(motions_amc))
    frames = [m.n_frames for m in [*motions_bvh, *motions_amc]]
    for text in args.generate:  # a length beyond the frame limit is refused before the clips are imported
        ext.core.guard.check_mode_length(text, max(frames))
    group_name = TEXT.printable(args.name or files.group_name([*args.bvh, *args.amc]))
    scratch = staging / "scratch"
    scratch.mkdir()
    with silenced():  # the importers' own parse/progress chatter
        objects = import_clips(ext, args, motions_bvh, max(frames), scratch)
    say(f"imported {len(objects)} clips: " + ", ".join(f"{o.name} ({n} frames)" for o, n in zip(objects, frames)))
    shutil.rmtree(scratch)
    with silenced():
        configure(ext, args, objects, group_name)
    loaded = load_models(ext, args)
    job = identify(ext, args, say)
    compared = run_compared(ext, args, job, say)
    generated, generated_entries = generate_clips(ext, args, job, loaded, staging, say)
    models = []
    if models_folder is not None:
        models = ext.core.model_file.save_all(model_sources(ext, job), staging / "models")
    with writing_into(out), silenced(args.quiet):
        report = report_document(ext, args, job, compared)
        if generated_entries:
            report["generated"] = generated_entries
        paths = write_outputs(ext, args, job, report, compared, staging, say)
    with writing_into(out):
        published = publish(generated + paths, out, models, models_folder)
    return ext, job, compared, report, published


def bpy_group_name() -> str:
    import bpy

    return bpy.context.scene.motion_lds.group_name


def print_tables(ext, job, compared: dict, report: dict, group_name: str) -> None:
    """The final tables: mean rotation RMSE per clip and input per evaluation, and of a compared preset."""
    result = job.experiment.result
    print(f"\n{group_name}: mean rotation RMSE per clip and input (medoid {result.medoid})")
    print("\n\n".join(result.format_table(evaluation) for evaluation in result.settings.evaluate))
    for name, other in compared.items():
        print(f"\npreset {name}: mean rotation RMSE per clip and input (medoid {other.medoid})")
        print("\n\n".join(other.format_table(evaluation) for evaluation in other.settings.evaluate))
    if compared:
        print("\n" + ext.core.report.presets_table(report))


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
    except KeyboardInterrupt:  # staging is removed on the way out; --out gets nothing from this run
        _error_line("motion_lds_batch: interrupted; nothing was written to the output folder")
        return EXIT_INTERRUPTED
    except BatchError as error:
        _error_line(str(error))
    except (ValueError, OSError) as error:
        _error_line(f"motion_lds_batch: {error}")
    except RuntimeError as error:  # bpy.ops reports an operator's ERROR as RuntimeError("Error: ...")
        _error_line(f"motion_lds_batch: {str(error).strip().removeprefix('Error: ').splitlines()[0]}")
    except Exception as error:  # a bug, not bad input: still one line, and a different status
        _error_line(f"motion_lds_batch: internal error: {type(error).__name__}: {error}")
        return 1
    return 2


def _error_line(message: str) -> None:
    """The one line of an error on stderr: file and clip names in it cannot break the line or the terminal."""
    print(TEXT.printable(message), file=sys.stderr, flush=True)


if __name__ == "__main__":
    status = main()
    if INSIDE_BLENDER:
        sys.exit(status)
    # With the bpy module, Python's interpreter teardown can crash inside Blender (SIGSEGV) after
    # rendering; everything is written and flushed by now, so leave with the real status.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
