"""The named choices of the pipeline, defined once: input kinds, identification methods, normalisations.

Plain tuples and no imports, so the panel, the operators and the headless scripts can read
them before numpy or scipy are importable (the batch script parses its arguments first).
"""

INPUT_KINDS = ("median", "average", "dba", "pose_distance", "sine", "zero")
PAPER_INPUTS = ("median", "average", "pose_distance", "sine")  # the paper's four (Figs. 3-6)
GROUP_INPUTS = ("median", "average", "dba")  # kinds made from the other clips: they need a group
# Kinds the core offers beside the panel's (Settings, the batch core, bench/generation.py): measured for the
# generation goal, README "Generation against the no-model baselines".
RESEARCH_INPUTS = ("phase", "principal", "block_pose_distance")
CORE_INPUT_KINDS = INPUT_KINDS + RESEARCH_INPUTS
ALIGNED_INPUTS = GROUP_INPUTS + ("phase", "principal")  # kinds read off the DTW alignment to the other clips
BLOCK_INPUTS = GROUP_INPUTS + ("block_pose_distance",)  # kinds with their own columns per body-part block
METHODS = ("moesp", "n4sid", "cva")
NORMALIZATIONS = ("none", "max", "standard")
PRIORS = ("auto", "none") + GROUP_INPUTS  # what the model's output is relative to (core.experiment.Settings.prior)
# generation: the performer's posture from the warm frames, its persistence fitted on the training clips with
# one factor per body-part block for its rotations and one for its locations ("warm"), one for all rotations and one
# for all locations ("warm_global", the first release's), per channel, decaying over time, the grouping that predicts
# held-out training clips best ("warm_auto"), or per channel pooled towards the block
PERFORMER_OFFSETS = ("none", "warm", "warm_global", "warm_channel", "warm_decay", "warm_auto", "warm_pooled")
RIDGES = ("none", "auto")  # B and D ridge penalty: none, or chosen by the order validation (else a number >= 0)
SCALINGS = ("channel", "block", "floor")  # channel weights before the SVD (core.sysid.identify)
REPRESENTATIONS = ("euler", "rotation_vector")
# how a group reference is DTW-aligned to a clip it is warped onto: the classic closed ends (the paper's), each sequence
# less its own mean ("centred": a performer's posture offset does not bend the timing), or centred with open ends
# ("open": the clip may begin and end inside the reference; core.signals.OPEN_END_FRACTION)
ALIGNMENTS = ("closed", "centred", "open")  # rotations of the identified output and inputs
# default rotation tolerance [deg] results are keyed within (core.keyframes): far below their errors (1-10 deg)
KEY_TOLERANCE_DEG = 0.1
