"""Files and folders that appear whole or not at all, replacing only what Motion LDS itself wrote.

The rules of what a run may touch in its output folder are :mod:`core.owned_output`'s; this
module applies them to the library's index files and group folders.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from core import owned_output

WRITER = "motion_lds_library"


def write_atomically(path: Path, text: str) -> None:
    """Write one top-level file of the output folder whole, if it is absent or Motion LDS's own."""
    owned_output.write_owned(path.parent, path.name, text.encode("utf-8"), WRITER)


def publish_folder(out: Path, name: str, texts: dict[str, str], inputs: dict[str, str] | None = None) -> Path:
    """Write ``texts`` ({file name: text}, in order) into ``out/<name>/`` as a whole.

    The files and the folder's mark (their hashes and the ``inputs``, {path: sha256}, they were
    made from) go into a staging folder that is then renamed. An existing ``out/<name>`` is
    replaced only when it is a folder Motion LDS published and holds nothing else: it is
    renamed aside and removed afterwards, so ``out/<name>`` is at every moment absent, the old
    complete folder, or the new complete one.

    Raises
    ------
    core.owned_output.OutputError
        ``out/<name>`` exists and is not Motion LDS's own; nothing is written.
    """
    owned_output.check_replaceable(out, [name])
    files = {file_name: text.encode("utf-8") for file_name, text in texts.items()}
    with owned_output.staged_in(out, "group") as staging:
        for file_name, data in files.items():
            (staging / file_name).write_bytes(data)
        (staging / owned_output.STAGING_MARK).unlink()
        (staging / owned_output.FOLDER_MARK).write_bytes(owned_output.folder_mark(files, inputs, WRITER))
        owned_output.as_published(staging)
        target = out / name
        aside = None
        if target.exists():
            owned_output.check_replaceable(out, [name])  # again, just before it is moved
            aside = out / owned_output.temporary_name("aside")
            os.replace(target, aside)
            (aside / owned_output.STAGING_MARK).write_text("set aside\n", encoding="utf-8")
        try:
            os.replace(staging, target)
        except OSError:
            if aside is not None and not target.exists():  # put the old complete folder back
                (aside / owned_output.STAGING_MARK).unlink()
                os.replace(aside, target)
            raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return target

