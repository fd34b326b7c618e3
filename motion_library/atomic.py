"""Files and folders that appear whole or not at all: a temporary name, then one rename."""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
from pathlib import Path

TEMPORARY_PREFIX = ".tmp-"
OLD_PREFIX = ".old-"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _as_created(path: Path, mode: int) -> None:
    """mkstemp/mkdtemp create private (0600/0700) entries; published ones get the usual permissions."""
    os.chmod(path, mode & ~_umask())


def write_atomically(path: Path, text: str) -> None:
    """A temporary file beside ``path``, then ``os.replace``: readers see the old or the new file, whole."""
    descriptor, temporary = tempfile.mkstemp(prefix=f"{TEMPORARY_PREFIX}{path.name}-", dir=path.parent)
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8") as stream:
            stream.write(text)
        _as_created(Path(temporary), 0o666)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def publish_folder(out: Path, name: str, texts: dict[str, str]) -> Path:
    """Write ``texts`` ({file name: text}, in order) into ``out/<name>/`` as a whole.

    The files go into a temporary folder that is then renamed; an existing folder is first
    renamed aside and deleted afterwards, so ``out/<name>`` is at every moment absent, the
    old complete folder, or the new complete one.
    """
    staging = Path(tempfile.mkdtemp(prefix=f"{TEMPORARY_PREFIX}{name}-", dir=out))
    aside = out / f"{OLD_PREFIX}{name}-{uuid.uuid4().hex[:8]}"
    try:
        for file_name, text in texts.items():
            (staging / file_name).write_text(text, encoding="utf-8")
        _as_created(staging, 0o777)
        target = out / name
        if target.exists():
            os.replace(target, aside)
        try:
            os.replace(staging, target)
        except OSError:
            if aside.exists() and not target.exists():  # put the old complete folder back
                os.replace(aside, target)
            raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    shutil.rmtree(aside, ignore_errors=True)
    return target


def remove_leftovers(out: Path) -> None:
    """Temporary and set-aside entries of interrupted writers (never a published group or index file)."""
    for path in out.iterdir():
        if path.name.startswith((TEMPORARY_PREFIX, OLD_PREFIX)):
            if path.is_dir():
                shutil.rmtree(path, ignore_errors=True)
            else:
                path.unlink(missing_ok=True)
