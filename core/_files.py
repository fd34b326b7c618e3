"""Reading the text files the core parses (BVH, ASF, AMC), with one ValueError per way a file can be unusable."""

from __future__ import annotations

import os
import stat

# Letters whose English name starts with a vowel sound: a format's initialism takes "an" ("an ASF", "a BVH").
_AN_LETTERS = frozenset("AEFHILMNORSX")


def read_text_file(path, kind: str, source: str | None = None, *, fallback_encoding: str | None = None,
                   keep_bom: bool = False) -> str:
    """The text of a ``kind`` file (e.g. ``"BVH"``), decoded as UTF-8 with or without a BOM.

    Parameters
    ----------
    path : str or os.PathLike
    kind : str
        The format's name, used in error messages.
    source : str, optional
        Names the file in error messages; default ``path``.
    fallback_encoding : str, optional
        Decodes a file that is not UTF-8; ``None``: such a file is an error.
    keep_bom : bool
        Leave a UTF-8 byte-order mark as the text's first character (``"\ufeff"``) instead of dropping it.

    Returns
    -------
    str
        The whole file, line endings as written.

    Raises
    ------
    ValueError
        ``"<kind> file '<source>': ..."`` for a file that is missing or unreadable, is not a regular
        file (a FIFO or a device would block or never end), is binary
        (has a NUL byte) or, without ``fallback_encoding``, is not UTF-8.
    """
    path = os.fspath(path)
    source = path if source is None else source
    try:
        check_regular(path)
        with open(path, "rb") as stream:
            data = stream.read()
    except OSError as exc:
        raise ValueError(f"{kind} file '{source}': cannot be read ({exc.strerror or exc})") from exc
    except ValueError as exc:
        raise ValueError(f"{kind} file '{source}': {exc}") from None
    nul = data.find(b"\0")
    if nul >= 0:
        article = "an" if kind[0] in _AN_LETTERS else "a"
        raise ValueError(f"{kind} file '{source}': is binary (NUL byte at offset {nul}), "
                         f"not {article} {kind} text file")
    try:
        return data.decode("utf-8" if keep_bom else "utf-8-sig")
    except UnicodeDecodeError as exc:
        if fallback_encoding is None:
            raise ValueError(f"{kind} file '{source}': is not UTF-8 text "
                             f"(undecodable byte at offset {exc.start})") from None
        return data.decode(fallback_encoding)


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def check_regular(path) -> None:
    """ValueError ``"is not a regular file (a FIFO)"`` unless ``path`` (symbolic links followed) is one.

    Checked before opening: opening a FIFO blocks until a writer comes, and reading ``/dev/zero``
    never ends. OSError when ``path`` cannot be inspected (missing, no permission).
    """
    mode = os.stat(path).st_mode
    if not stat.S_ISREG(mode):
        what = next((name for test, name in _KINDS if test(mode)), "not a file")
        raise ValueError(f"is not a regular file ({what})")


def chmod_as_created(path, mode: int = 0o666) -> None:
    """Give ``path`` the permissions ``open`` would: ``mode`` less the umask.

    ``tempfile.mkstemp`` creates files private (0600); a file it stages is published beside outputs
    that follow the umask, and must not differ from them.
    """
    mask = os.umask(0o022)
    os.umask(mask)
    os.chmod(path, mode & ~mask)
