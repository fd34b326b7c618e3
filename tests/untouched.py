"""What a batch or library run must leave as it was: its inputs, and whatever it did not write in its outputs.

Loaded by path from the library and Blender tests' helpers (stdlib only, no core import), so the
same check runs around every command-line run the tests make.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

PREFIX = ".motion_lds-"  # core.owned_output.PREFIX; this module must not import the core it checks
RECORD_FILE = PREFIX + "owned.json"


def file_hashes(root: Path) -> dict[str, str]:
    """{path: sha256} of every regular file at or under ``root``."""
    root = Path(root)
    paths = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in paths}


def _owned_top_level(out: Path) -> set[str]:
    """Top-level names of ``out`` that Motion LDS wrote: its record's files, its marked folders, its bookkeeping."""
    owned = {p.name for p in out.iterdir() if p.name.startswith(PREFIX)}
    try:
        owned |= set(json.loads((out / RECORD_FILE).read_text())["files"])
    except (OSError, ValueError, KeyError):
        pass
    owned |= {p.name for p in out.iterdir() if p.is_dir() and (p / RECORD_FILE).is_file()}
    return owned


def unrelated_hashes(out: Path) -> dict[str, str]:
    """{path: sha256} of the files in an output folder that Motion LDS did not write."""
    out = Path(out)
    if not out.is_dir():
        return {}
    owned = _owned_top_level(out)
    hashes = {}
    for entry in out.iterdir():
        if entry.name not in owned:
            hashes.update(file_hashes(entry))
    return hashes


def command_paths(arguments, output_flags) -> tuple[list[Path], list[Path]]:
    """(input paths, output folders) named on a command line: outputs follow one of ``output_flags``."""
    arguments = [str(a) for a in arguments]
    outputs = [Path(arguments[i + 1]) for i, a in enumerate(arguments[:-1]) if a in output_flags]
    inputs = [Path(a) for a in arguments if not a.startswith("--") and Path(a).exists()
              and Path(a) not in outputs]
    return inputs, outputs


class Untouched:
    """Snapshot of a command's inputs and of the unrelated files in its output folders; :meth:`check` after it ran."""

    def __init__(self, arguments, output_flags=("--out", "--save-models")):
        self.inputs, self.outputs = command_paths(arguments, output_flags)
        self.before = self._hashes()

    def _hashes(self) -> dict[str, str]:
        hashes = {}
        for path in self.inputs:
            hashes.update(file_hashes(path))
        for folder in self.outputs:
            hashes.update(unrelated_hashes(folder))
        return hashes

    def check(self) -> None:
        after = self._hashes()
        changed = sorted(path for path, digest in self.before.items() if after.get(path) != digest)
        assert not changed, f"the run changed or removed files it did not write: {changed}"


def run_untouched(command: list, arguments, **kwargs):
    """``subprocess.run(command + arguments, **kwargs)``, checking that the run left its inputs and the
    unrelated files in its output folders as they were."""
    import subprocess

    guard = Untouched(arguments)
    completed = subprocess.run([*map(str, command), *map(str, arguments)], **kwargs)
    guard.check()
    return completed
