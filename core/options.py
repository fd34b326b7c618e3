"""Every option of an experiment, defined once: type, choices, default, bounds, help and where it applies.

:data:`OPTIONS` is the one table. :class:`core.experiment.Settings`, its validation and
:meth:`~core.experiment.Settings.as_dict`, the settings of ``docs/report.schema.json``, the
command lines of ``scripts/motion_lds_batch.py`` and ``scripts/motion_lds_library.py``, the
panel's scene properties and ``docs/options.md`` are all made from it. The standard library
only, so the batch can load it before numpy or scipy are importable; ``python -m core.options``
from the repository root rewrites the two generated documents.
"""

from __future__ import annotations

import argparse
import json
import math
import numbers
import re
from dataclasses import dataclass, field
from pathlib import Path

from . import choices as named

EVALUATIONS = ("reconstruction", "generation")
MODELS = ("auto", "per-clip", "group")
ORDER_RULES = ("auto", "in-sample", "hankel")  # besides a fixed integer order
DEFAULT_WARM_FRAMES = 10  # [frames]
DEFAULT_AMC_FPS = 120.0  # [Hz] AMC files do not store their rate; CMU and HDM05 record at 120
MAX_ORDER = 64  # the largest order per block any surface offers
DEFAULT_MAX_AUTO_ORDER = 24  # the extension preference's bound of the automatic order
AUTO_BAND_FRAMES = 2000  # [frames] clips up to this long are aligned by an unconstrained DTW under band "auto"
GENERATION_PRIOR = "average"  # what prior "auto" means in generation (measured best, see the prior option)
GENERATION_ALIGNMENT = "open"  # what alignment "auto" means in generation (measured best)
# "auto": the paper's per-clip models for reconstruction; in generation the group model when at least
# GROUP_MODEL_MIN_TRAINING clips train it (its order is then validated by leaving one out), else the
# nearest clip's model. bench/generation.py: when this rule was set, the group model halved the
# held-out error on the four CMU walks (3 training clips) and lost on the three-performer HDM05
# actions (2 training clips). With today's defaults the two tie on the walks but for the sine input
# (per-clip 4.37, group 4.48 deg; README, per-clip against group models).
GROUP_MODEL_MIN_TRAINING = 3
MIN_GENERATION_CLIPS = 3

_INTEGER_TEXT = re.compile(r"[0-9]+")  # ASCII digits only: int() would also take '²' or '٣'
_NUMBER_TEXT = re.compile(r"[0-9]+(\.[0-9]*)?([eE][-+]?[0-9]+)?|\.[0-9]+([eE][-+]?[0-9]+)?")


_SAME_AS_NAME = object()  # a choice's value is its name unless it says otherwise (band's "none" is None)


@dataclass(frozen=True)
class Choice:
    """One named value of an option: ``name`` on command lines and in the panel, ``value`` in Settings."""

    name: str
    label: str
    help: str
    research: bool = False
    value: object = _SAME_AS_NAME

    @property
    def setting(self):
        """The value :class:`core.experiment.Settings` holds for this choice."""
        return self.name if self.value is _SAME_AS_NAME else self.value


@dataclass(frozen=True)
class Option:
    """One option of :class:`core.experiment.Settings`.

    Attributes
    ----------
    name : str
        The Settings field, report key and panel property; the command-line flag is ``--name-with-dashes``.
    kind : {"enum", "set", "bool", "int", "number", "blocks"}
        One choice; a non-empty set of choices (a tuple, in the given order); a flag; an integer
        within ``minimum..maximum`` or a named choice; a number >= ``minimum`` or a named choice;
        body-part blocks ("auto", "none" or ``{block: bone names}``).
    default : object
        The Settings default.
    label, help : str
        Short name (panel) and one-line description (command lines, tooltips, docs).
    choices : tuple of Choice
        The named values (for "int" and "number" besides the numbers).
    minimum, maximum : int or float or None
        Bounds of the numbers (inclusive).
    evaluations : tuple of str
        The evaluations the option changes.
    research : bool
        A research option: measured, kept and tested, but not one a user needs.
    noun : str
        What a value is called in error messages ("unknown input kind 'x'").
    panel_value : int or float or None
        The number the panel shows before one is chosen ("int"/"number" options with named choices).
    aliases : dict of str to tuple
        Command-line words standing for a set of choices ("both").
    """

    name: str
    kind: str
    default: object
    label: str
    help: str
    choices: tuple = ()
    minimum: object = None
    maximum: object = None
    evaluations: tuple = EVALUATIONS
    research: bool = False
    noun: str = ""
    panel_value: object = None
    aliases: dict = field(default_factory=dict)

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def names(self) -> tuple:
        """Every choice's name."""
        return tuple(choice.name for choice in self.choices)

    @property
    def settings_values(self) -> tuple:
        """Every choice's value as Settings holds it."""
        return tuple(choice.setting for choice in self.choices)

    @property
    def optional(self) -> bool:
        """None is a value ("not set") besides the choices."""
        return self.default is None and None not in self.settings_values

    def describe(self, *, as_text: bool = True) -> str:
        """The valid values in words, for error messages and help: as typed (``as_text``) or as Settings holds them."""
        named_part = ", ".join(repr(name) if as_text else repr(value)
                               for name, value in zip(self.names, self.settings_values))
        if self.kind == "int":
            numbers_part = (f"an integer from {self.minimum} to {self.maximum}" if self.maximum is not None else
                            "a non-negative integer" if self.minimum == 0 else f"an integer >= {self.minimum}")
        elif self.kind == "number":
            numbers_part = f"a number >= {self.minimum}"
        elif self.kind == "bool":
            return "True or False"
        else:
            return f"one of {named_part}"
        return f"{named_part} or {numbers_part}" if named_part else numbers_part

    def check(self, value):
        """``value`` as Settings holds it (sets become tuples); ValueError naming the option and its choices."""
        noun = self.noun or self.name.replace("_", " ")
        if self.kind == "enum":
            if isinstance(value, str) and value in self.names:
                return value
            raise ValueError(f"unknown {noun} {value!r}; choose from {self.names}")
        if self.kind == "set":
            values = (value,) if isinstance(value, str) else tuple(value)
            if not values:
                raise ValueError(f"no {noun}s chosen; choose from {self.names}")
            for item in values:
                if item not in self.names:
                    raise ValueError(f"unknown {noun} {item!r}; choose from {self.names}")
            if len(set(values)) != len(values):
                raise ValueError(f"{noun}s repeated in {values}")
            return values
        if self.kind == "bool":
            if _is_bool(value):
                return bool(value)
            raise ValueError(f"{self.name} must be True or False, got {value!r}")
        if self.kind == "blocks":
            if value in ("auto", "none") or hasattr(value, "items") and not isinstance(value, str):
                return value
            raise ValueError(f"{self.name} must be 'auto', 'none' or a mapping of block names to bone names, "
                             f"got {value!r}")
        if value is None or isinstance(value, str):
            if value in self.settings_values or value is None and self.optional:
                return value
        elif self._in_bounds(value):
            return value
        raise ValueError(f"{self.name} must be {self.describe(as_text=False)}, got {value!r}")

    def _in_bounds(self, value) -> bool:
        if _is_bool(value):
            return False
        kind = numbers.Integral if self.kind == "int" else numbers.Real
        if not isinstance(value, kind) or not math.isfinite(value) or value < self.minimum:
            return False
        return self.maximum is None or value <= self.maximum

    def parse(self, text: str):
        """The value of a command-line text; ValueError("--flag must be ..., not 'text'")."""
        if self.kind == "set":
            words = self.aliases.get(text) or [word.strip() for word in text.split(",") if word.strip()]
            return self._checked_text(text, words)
        if self.kind == "blocks":
            words = tuple(word.strip() for word in text.split(",") if word.strip())
            if not words:
                raise ValueError(f"{self.flag} must be auto, none or bone collection names, not {text!r}")
            return text if text in ("auto", "none") else words  # names: bone collections, resolved in Blender
        for choice in self.choices:
            if text == choice.name:
                return choice.setting
        if self.kind == "int" and _INTEGER_TEXT.fullmatch(text):
            return self._checked_text(text, int(text))
        if self.kind == "number" and _NUMBER_TEXT.fullmatch(text):
            return self._checked_text(text, float(text))
        return self._checked_text(text, text)

    def _checked_text(self, text: str, value):
        try:
            return self.check(value)
        except ValueError:
            what = f"a comma-separated list of {', '.join(self.names)}" if self.kind == "set" else self.describe()
            if self.aliases:
                what += f" (or {', '.join(self.aliases)})"
            raise ValueError(f"{self.flag} must be {what}, not {text!r}") from None

    def examples(self) -> tuple:
        """Valid values covering every choice and both bounds: what the contract test runs through every surface."""
        if self.kind == "bool":
            return (True, False)
        if self.kind == "set":
            return tuple((name,) for name in self.names) + (self.names,)
        named_values = self.settings_values
        if self.kind in ("int", "number"):
            top = self.maximum if self.maximum is not None else self.minimum + 7
            numbers_part = (self.minimum, top) if self.kind == "int" else (float(self.minimum), 0.5, 2.0)
            return named_values + numbers_part
        return named_values

    def to_json(self, value):
        """``value`` (valid) as report.json holds it."""
        if self.kind == "set":
            return list(value)
        if self.kind == "blocks" and not isinstance(value, str):
            return {block: list(bones) for block, bones in value.items()}
        return value

    def schema(self) -> dict:
        """The JSON schema of the value in report.json."""
        described = {"description": self.help}
        named_values = [choice.setting for choice in self.choices]
        if self.kind == "enum":
            return {**described, "enum": named_values}
        if self.kind == "set":
            return {**described, "type": "array", "items": {"enum": named_values}, "minItems": 1,
                    "uniqueItems": True}
        if self.kind == "bool":
            return {**described, "type": "boolean"}
        if self.kind == "blocks":
            return {**described, "oneOf": [{"enum": named_values},
                                           {"type": "object", "additionalProperties": {"type": "array",
                                                                                        "items": {"type": "string"}}}]}
        number = {"type": "integer" if self.kind == "int" else "number", "minimum": self.minimum}
        if self.maximum is not None:
            number["maximum"] = self.maximum
        alternatives = [number] + ([{"enum": named_values}] if named_values else []) + \
            ([{"type": "null"}] if self.optional else [])
        return {**described, "oneOf": alternatives} if len(alternatives) > 1 else {**described, **number}


def _is_bool(value) -> bool:
    """A Python or numpy bool (by its type's name: the table imports no numpy)."""
    return isinstance(value, bool) or type(value).__name__ == "bool_"


def _choices(texts: dict, research=()) -> tuple:
    """Choices from {name: (label, help)}, in order; those in ``research`` are research choices."""
    return tuple(Choice(name, label, text, research=name in research) for name, (label, text) in texts.items())


_AUTO_BAND_TEXT = (f"unconstrained for clips up to {AUTO_BAND_FRAMES} frames; for longer groups a radius growing like "
                   "the square root of the longest clip's length, so the cost stays below quadratic")

INPUT_CHOICES = _choices({
    "median": ("Median", "The group's DTW medoid, time-warped onto each clip"),
    "average": ("Average", "Members warped onto the medoid's timeline and averaged, then warped onto each clip"),
    "dba": ("DBA", "DTW barycenter averaging started from the medoid"),
    "pose_distance": ("Pose Distance", "One channel: distance of the root-relative pose from the first frame"),
    "sine": ("Sine", "One channel: a sine with period fitted to the clip (baseline)"),
    "zero": ("Zero", "No input: the Motion Texture baseline (B = D = 0)"),
    "phase": ("Phase", "Three channels: the clip's progress along the group's average (by DTW) and its sine "
                       "and cosine"),
    "principal": ("Principal", "The group's average warped onto the clip, on the members' top principal "
                               "components"),
    "block_pose_distance": ("Block Pose Distance", "One pose-distance channel per body-part block"),
}, research=named.RESEARCH_INPUTS)

OPTIONS = (
    Option("inputs", "set", named.PAPER_INPUTS, "Inputs", "input kinds to identify and reconstruct with "
           "(the paper's four by default)", INPUT_CHOICES, noun="input kind"),
    Option("blocks", "blocks", "auto", "Body-Part Blocks",
           "body-part blocks: automatic from bone names, none (one model for the whole body), or named ones",
           _choices({"auto": ("Auto", "Blocks from the bone names"), "none": ("None", "One model for the body")})),
    Option("order", "int", "auto", "Order",
           "model order per block: auto (held-out generation error), in-sample (best fit on the identification "
           "data; it overfits), hankel (largest gap of the Hankel singular values, MATLAB n4sid's rule) or a number",
           _choices({"auto": ("Auto", "Chosen per block by held-out generation error on the clips the model may see"),
                     "in-sample": ("In-Sample", "Best simulation fit on the identification data (it overfits)"),
                     "hankel": ("Hankel", "The largest gap of the Hankel singular values (MATLAB n4sid's rule)")}),
           minimum=1, maximum=MAX_ORDER, panel_value=8),
    Option("method", "enum", named.METHODS[0], "Method", "subspace identification method", _choices({
        "moesp": ("MOESP", "Multivariable output-error state-space (Verhaegen)"),
        "n4sid": ("N4SID", "Numerical subspace state-space identification (Van Overschee & De Moor)"),
        "cva": ("CVA", "Canonical variate analysis (Larimore)")})),
    Option("feedthrough", "bool", True, "Feedthrough (D)", "estimate a direct input-to-output term D"),
    Option("stable", "bool", True, "Enforce Stability", "keep every eigenvalue of A inside the unit circle"),
    Option("normalize", "enum", named.NORMALIZATIONS[0], "Normalisation", "input normalisation", _choices({
        "none": ("None", "Inputs in the clips' own units (the paper)"),
        "max": ("Max", "Each input channel scaled to max |1|"),
        "standard": ("Standard", "Each input channel to zero mean and unit variance")}), noun="normalisation"),
    Option("exclude_root", "bool", False, "Exclude Root",
           "leave the root bone's channels out of multi-channel inputs (the output keeps them)"),
    Option("horizon", "int", "auto", "Horizon",
           "block rows of the past and future block-Hankel matrices [frames]: auto (per body part, the largest "
           "well-posed one) or a number", _choices({"auto": ("Auto", "The largest well-posed horizon per body part")}),
           minimum=2, maximum=1000, panel_value=6),
    Option("band", "int", "auto", "DTW Band",
           f"Sakoe-Chiba radius of every DTW [frames]: auto ({_AUTO_BAND_TEXT}), none (full DTW) or a radius",
           (Choice("auto", "Auto", _AUTO_BAND_TEXT[0].upper() + _AUTO_BAND_TEXT[1:]),
            Choice("none", "None", "Full DTW: any frame may be matched with any other", value=None)),
           minimum=0, panel_value=50),
    Option("references_exclude_clip", "bool", False, "References Without Clip",
           "build each clip's median/average/DBA input from the other clips (needs 3); the model is still fitted "
           "to the clip, so this is not a held-out evaluation", evaluations=("reconstruction",)),
    Option("max_order", "int", None, "Maximum Automatic Order",
           "upper bound of the automatic order per block (default: the largest order the rule tries)",
           minimum=1, maximum=MAX_ORDER),
    Option("evaluate", "set", ("reconstruction",), "Evaluate",
           "evaluations: reconstruction (the paper's, in-sample) and/or generation (leave one performer out; "
           "needs 3 clips)", _choices({
               "reconstruction": ("Reconstruction", "The paper's protocol: each clip's model fitted to that clip "
                                                    "and simulated with its input (in-sample)"),
               "generation": ("Generation", "Leave one performer out: models and references from the other clips, "
                                            "the held-out clip generated from its own input")}), noun="evaluation",
           aliases={"both": EVALUATIONS}),
    Option("warm_frames", "int", DEFAULT_WARM_FRAMES, "Warm Frames",
           "frames of a held-out clip its initial state is estimated from (not scored)",
           minimum=1, maximum=1000, evaluations=("generation",)),
    Option("model", "enum", "auto", "Model", "one model per clip (the paper) or per body part for the group",
           _choices({"auto": ("Auto", f"Per clip in reconstruction (the paper); in generation group when "
                                      f"{GROUP_MODEL_MIN_TRAINING} or more clips train it, else per clip"),
                     "per-clip": ("Per Clip", "One model per clip and body part (the paper); in generation the "
                                              "model of the nearest other clip"),
                     "group": ("Group", "One model per body part shared by the clips, an initial state per clip")})),
    Option("prior", "enum", "auto", "Prior", "a warped group reference the model describes the deviation from",
           _choices({"auto": ("Auto", f"None in reconstruction (the paper); in generation the warped "
                                      f"{GENERATION_PRIOR} of the other clips, which generated every shared group "
                                      "best"),
                     "none": ("None", "The model describes the pose itself (the paper)"),
                     "median": ("Median", "The deviation from the group's medoid warped onto the clip"),
                     "average": ("Average", "The deviation from the group's average warped onto the clip"),
                     "dba": ("DBA", "The deviation from the group's DBA barycenter warped onto the clip")})),
    Option("unwrap", "bool", True, "Unwrap Euler Angles",
           "make Euler angles continuous before identifying (off: the raw channels, as the paper)"),
    Option("representation", "enum", "rotation_vector", "Rotations",
           "rotations of the identified output, multi-channel inputs and prior", _choices({
               "euler": ("Euler", "Euler angles, as the paper"),
               "rotation_vector": ("Rotation Vectors", "Per bone, relative to the group's mean orientation: no "
                                                       "Euler branches or gimbal lock")})),
    Option("performer_offset", "enum", "warm", "Performer Offset",
           "the performer's posture offset from the prior, measured on the warm frames, and how its persistence "
           "is fitted on the training clips", _choices({
               "none": ("None", "No offset (the paper)"),
               "warm": ("Warm Frames", "Shrunk by one factor per body part for its rotations and one for its "
                                       "locations"),
               "warm_global": ("Warm, Global", "One factor for all rotations and one for all locations"),
               "warm_channel": ("Warm, Per Channel", "One factor per channel"),
               "warm_decay": ("Warm, Decaying", "The global factors decaying over time"),
               "warm_auto": ("Warm, Best Grouping", "The grouping that predicts held-out training clips best"),
               "warm_pooled": ("Warm, Pooled", "One factor per channel pulled towards its body part's")},
               research=("warm_global", "warm_channel", "warm_decay", "warm_auto", "warm_pooled")),
           evaluations=("generation",)),
    Option("scaling", "enum", named.SCALINGS[0], "Channel Scaling", "channel weights before the SVD", _choices({
        "channel": ("Per Channel", "Every channel to unit variance"),
        "block": ("Per Body Part", "One scale per body part: channels keep their relative sizes"),
        "floor": ("Variance Floor", "Per channel, but never below a tenth of the body part's typical spread")})),
    Option("ridge", "number", "none", "Ridge", "ridge penalty of B and D: none, auto (chosen with the order by "
           "held-out error; needs order auto) or a number >= 0", _choices({
               "none": ("None", "No penalty"), "auto": ("Auto", "Chosen with the order by held-out error")}),
           minimum=0.0, research=True, panel_value=1.0),
    Option("null_candidate", "bool", True, "No-Model Candidate",
           "with a prior and order auto, the order validation may choose no model at all (the prior and the "
           "performer offset alone)", evaluations=("generation",), research=True),
    Option("alignment", "enum", "auto", "DTW Alignment", "how the median/average/dba references are DTW-aligned to "
           "a clip (inputs and prior; the generation baselines keep the closed DTW)", _choices({
               "auto": ("Auto", f"Closed in reconstruction (the paper); {GENERATION_ALIGNMENT} in generation"),
               "closed": ("Closed Ends", "Classic DTW: a reference's first and last frames meet the clip's"),
               "centred": ("Centred", "Each clip less its own mean: a posture offset does not bend the timing"),
               "open": ("Open Ends", "Centred, and a clip may begin and end inside the reference")})),
    Option("reference_pose", "enum", "trim", "Reference Pose",
           "a clip's leading reference pose (a first frame far from the second, as in CMU's BVH files)", _choices({
               "trim": ("Trim", "The clip is used from its second frame, with a warning"),
               "keep": ("Keep", "Every frame is used")})),
)
BY_NAME = {option.name: option for option in OPTIONS}

# The paper's protocol as MATLAB's n4sid runs it by default: D = 0, order from the Hankel singular
# values in 1..10, x0 estimated, stability not enforced (n4sidOptions EnforceStability false);
# raw Euler channels; inputs unnormalised (the sine and pose distance are max 1 by construction);
# root included; one model per clip. A preset gives defaults: what a user sets explicitly wins.
PRESETS = {
    "default": {},
    "paper": {"feedthrough": False, "stable": False, "order": "hankel", "max_order": 10, "unwrap": False,
              "normalize": "none", "exclude_root": False, "model": "per-clip", "prior": "none",
              "representation": "euler", "performer_offset": "none", "scaling": "channel", "alignment": "closed"},
}
PRESET_TEXT = {
    "default": ("Motion LDS", "The options as set"),
    "paper": ("Paper (MATLAB n4sid)", "The paper's protocol: D = 0, order from the Hankel singular values in 1..10, "
                                      "raw Euler channels, unnormalised inputs, root included, one model per clip"),
}


def preset_values(preset: str, chosen: dict) -> dict:
    """The option values of ``preset`` with ``chosen`` (what the user set explicitly) winning."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {tuple(PRESETS)}")
    unknown = sorted(set(chosen) - set(BY_NAME))
    if unknown:
        raise ValueError(f"unknown option {unknown[0]!r}; choose from {tuple(BY_NAME)}")
    return {**PRESETS[preset], **chosen}


# ---------------------------------------------------------------------------------------------
# Command lines


def add_arguments(group, *, blocks_help: str | None = None) -> None:
    """Every option as a command-line flag of ``group`` (an argparse parser or argument group).

    Nothing is parsed here: each flag keeps its text (None when not given), so :func:`chosen_values`
    knows what the user set and checks it with one message style.
    """
    for option in OPTIONS:
        text = option.help + (" [research]" if option.research else "")
        research = [choice.name for choice in option.choices if choice.research]
        if research:
            text += f" [research: {', '.join(research)}]"
        if option.kind == "bool":
            group.add_argument(option.flag, action=argparse.BooleanOptionalAction, default=None,
                               help=f"{text} (default: {'on' if option.default else 'off'})")
            continue
        if option.kind == "blocks" and blocks_help:
            text = blocks_help
        group.add_argument(option.flag, metavar=_metavar(option), default=None,
                           help=f"{text} (default: {_default_text(option)})")


def _metavar(option: Option) -> str:
    if option.kind == "set":
        return ",".join(option.names) if len(option.names) < 4 else "KIND,..."
    numbers_part = {"int": "N", "number": "X"}.get(option.kind)
    return "|".join(option.names + ((numbers_part,) if numbers_part else ()))


def _default_text(option: Option) -> str:
    if option.default is None:
        return "not set"
    if option.kind == "set":
        return ",".join(option.default)
    return str(option.default)


def chosen_values(namespace) -> dict:
    """{option name: value} of the options given on the command line; ValueError("--flag must be ...")."""
    chosen = {}
    for option in OPTIONS:
        text = getattr(namespace, option.name, None)
        if text is None:
            continue
        chosen[option.name] = text if option.kind == "bool" else option.parse(text)
    return chosen


def cli_text(option: Option, value) -> list:
    """The command-line words that choose ``value`` (valid) for ``option``."""
    if option.kind == "bool":
        return [option.flag if value else "--no-" + option.flag[2:]]
    if option.kind == "set":
        return [option.flag, ",".join(value)]
    if value is None or isinstance(value, str):  # a named choice (band's None is "none")
        return [option.flag, next(choice.name for choice in option.choices if choice.setting == value)]
    return [option.flag, str(value)]


# ---------------------------------------------------------------------------------------------
# Documents


def settings_schema() -> dict:
    """The JSON schema of report.json's ``settings``."""
    return {"type": "object", "required": [option.name for option in OPTIONS], "additionalProperties": False,
            "properties": {option.name: option.schema() for option in OPTIONS}}


def markdown_table() -> str:
    """docs/options.md: every option, its flag, values, default and help."""
    lines = ["# Options", "",
             "Generated from `core/options.py` by `python -m core.options`; a test checks it is current. Every",
             "option is a field of `core.experiment.Settings`, a flag of `scripts/motion_lds_batch.py` and",
             "`scripts/motion_lds_library.py`, a key of report.json's `settings` and (but for `blocks`, made",
             "from bone collections, and `max_order`, the extension's preference) a property of the panel.",
             "Presets give other defaults: what is set explicitly wins.", "",
             "| option | flag | values | default | applies to | help |", "|---|---|---|---|---|---|"]
    for option in OPTIONS:
        values = option.describe().replace("one of ", "")
        research = [choice.name for choice in option.choices if choice.research]
        if research:
            values += f" (research: {', '.join(research)})"
        evaluations = "both" if len(option.evaluations) == 2 else option.evaluations[0]
        name = option.name + (" (research)" if option.research else "")
        flag = f"`{option.flag}` / `--no-{option.flag[2:]}`" if option.kind == "bool" else f"`{option.flag}`"
        lines.append(f"| {name} | {flag} | {values} | `{_default_text(option)}` | {evaluations} | {option.help} |")
    lines += ["", "## Presets", ""]
    for preset, values in PRESETS.items():
        label, text = PRESET_TEXT[preset]
        settings = ", ".join(f"{name} `{value}`" for name, value in values.items()) or "the defaults above"
        lines.append(f"- **{preset}** ({label}): {text}. {settings}.")
    return "\n".join(lines) + "\n"


def settings_doc() -> str:
    """The numpydoc Attributes section of :class:`core.experiment.Settings`."""
    lines = ["Attributes", "----------"]
    for option in OPTIONS:
        lines.append(f"{option.name} : {option.describe()}; default {option.default!r}")
        lines.append(f"    {option.help[0].upper()}{option.help[1:]}.")
        lines += [f"    ``{choice.name}``: {choice.help}." for choice in option.choices]
    return "\n".join(lines)


DOCS = Path(__file__).resolve().parent.parent / "docs"
OPTIONS_DOC = DOCS / "options.md"
REPORT_SCHEMA = DOCS / "report.schema.json"


def report_schema_text() -> str:
    """docs/report.schema.json with its ``settings`` from the table; the rest of the file is kept as written."""
    text = REPORT_SCHEMA.read_text(encoding="utf-8")
    key = '"settings": '
    start = text.index(key, text.index('"properties"')) + len(key)
    end = _closing_brace(text, start)
    indent = start - len(key) - text.rindex("\n", 0, start) - 1
    body = json.dumps(settings_schema(), indent=2, ensure_ascii=False).replace("\n", "\n" + " " * indent)
    return text[:start] + body + text[end + 1:]


def _closing_brace(text: str, start: int) -> int:
    """The index of the brace closing the one at ``start`` (the schema's strings hold no braces)."""
    depth = 0
    for index in range(start, len(text)):
        depth += {"{": 1, "}": -1}.get(text[index], 0)
        if depth == 0:
            return index
    raise ValueError(f"{REPORT_SCHEMA}: the object at character {start} is not closed")


def _check_table() -> None:
    """The table is consistent with itself and the named choices (a broken table fails on import)."""
    for option in OPTIONS:
        option.check(option.default)
    for values in PRESETS.values():
        for name, value in values.items():
            BY_NAME[name].check(value)
    expected = {"inputs": named.CORE_INPUT_KINDS, "performer_offset": named.PERFORMER_OFFSETS,
                "scaling": named.SCALINGS, "method": named.METHODS, "prior": named.PRIORS,
                "normalize": named.NORMALIZATIONS, "alignment": ("auto",) + named.ALIGNMENTS, "ridge": named.RIDGES,
                "representation": named.REPRESENTATIONS, "model": MODELS, "evaluate": EVALUATIONS}
    for name, names in expected.items():
        if BY_NAME[name].names != names:
            raise ValueError(f"options: the choices of {name} are {BY_NAME[name].names}, core.choices has {names}")


_check_table()


if __name__ == "__main__":
    OPTIONS_DOC.write_text(markdown_table(), encoding="utf-8")
    REPORT_SCHEMA.write_text(report_schema_text(), encoding="utf-8")
    print(f"wrote {OPTIONS_DOC} and {REPORT_SCHEMA}")
