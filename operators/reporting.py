"""How every operator of Motion LDS reports a failed run: one ERROR line, tracebacks to the console."""

import traceback


def report_failure(report, error: Exception) -> set:
    """Report why a run stopped as one ERROR line; returns ``{'CANCELLED'}``.

    ``ValueError`` is bad input and its message is for the user. Anything else (numpy's
    ``LinAlgError``, which is no ValueError on Blender 4.2's numpy 1.24, ``MemoryError``,
    a removed ID) is an internal error: its traceback goes to the console.
    """
    if isinstance(error, ValueError):
        report({'ERROR'}, " ".join(str(error).split()))
    else:
        traceback.print_exception(type(error), error, error.__traceback__)
        report({'ERROR'}, f"Motion LDS internal error, {type(error).__name__}: {' '.join(str(error).split())} "
                          "(traceback in the system console); nothing was changed")
    return {'CANCELLED'}
