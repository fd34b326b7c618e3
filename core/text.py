"""Text shown on a terminal: names from files and folders with their control characters escaped."""

from __future__ import annotations


def printable(text) -> str:
    """``text`` with every non-printable character (ANSI escapes, newlines, tabs, NUL) written as ``\\xNN``,
    ``\\uNNNN`` or ``\\n``, so that a clip, group or file name prints as what it is, on one line.

    Printable text, non-ASCII letters included, is unchanged; so is ``printable(printable(t))``
    of printable ``t``.
    """
    text = str(text)
    if text.isprintable():
        return text
    return "".join(character if character.isprintable() else character.encode("unicode_escape").decode("ascii")
                   for character in text)
