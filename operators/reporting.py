"""How every operator of Motion LDS reports a failed run: one ERROR line, tracebacks to the console."""

import traceback

import numpy as np


def report_failure(report, error: Exception) -> set:
    """Report why a run stopped as one ERROR line; returns ``{'CANCELLED'}``.

    ``ValueError`` is bad input and its message is for the user. Anything else (numpy's
    ``LinAlgError``, ``MemoryError``, a removed ID) is an internal error: its traceback goes
    to the console. ``LinAlgError`` is no ValueError in numpy 1.24 (Blender 4.2) but is one
    in 1.26 and 2.x (4.5 and later): it counts as internal on all, so every Blender says the same.
    """
    if isinstance(error, ValueError) and not isinstance(error, np.linalg.LinAlgError):
        report({'ERROR'}, " ".join(str(error).split()))
    else:
        traceback.print_exception(type(error), error, error.__traceback__)
        report({'ERROR'}, f"Motion LDS internal error, {type(error).__name__}: {' '.join(str(error).split())} "
                          "(traceback in the system console); nothing was changed")
    return {'CANCELLED'}
