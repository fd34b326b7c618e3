"""The named choices of the pipeline, defined once: input kinds, identification methods, normalisations.

Plain tuples and no imports, so the panel, the operators and the headless scripts can read
them before numpy or scipy are importable (the batch script parses its arguments first).
"""

INPUT_KINDS = ("median", "average", "dba", "pose_distance", "sine", "zero")
PAPER_INPUTS = ("median", "average", "pose_distance", "sine")  # the paper's four (Figs. 3-6)
GROUP_INPUTS = ("median", "average", "dba")  # kinds made from the other clips: they need a group
METHODS = ("moesp", "n4sid", "cva")
NORMALIZATIONS = ("none", "max", "standard")
PRIORS = ("auto", "none") + GROUP_INPUTS  # what the model's output is relative to (core.experiment.Settings.prior)
PERFORMER_OFFSETS = ("none", "warm")  # generation: the performer's posture from the warm frames
SCALINGS = ("channel", "block", "floor")  # channel weights before the SVD (core.sysid.identify)
REPRESENTATIONS = ("euler", "rotation_vector")  # rotations of the identified output and inputs
