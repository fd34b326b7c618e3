"""Which groups a library holds: one subfolder per group, or a manifest CSV with columns group,file."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

from .index import INDEX_FILES

CLIP_SUFFIXES = (".bvh", ".amc")
SKELETON_SUFFIX = ".asf"
MANIFEST_COLUMNS = ("group", "file")


@dataclass(frozen=True)
class Group:
    """One group of clips of one action.

    Attributes
    ----------
    name : str
        Also the name of its output folder.
    files : tuple of str
        Absolute paths, sorted: BVH and AMC clips and the ASF skeletons of the AMC clips.
    """

    name: str
    files: tuple[str, ...]

    def files_with_suffix(self, suffix: str) -> list[str]:
        return [f for f in self.files if f.lower().endswith(suffix)]


def check_group_name(name: str, where: str) -> str:
    """A group name becomes a folder name: no separators, not hidden, not empty, not an index file's name."""
    name = name.strip()
    if not name or name.startswith(".") or any(sep in name for sep in ("/", "\\", "\0")):
        raise ValueError(f"{where}: group name {name!r} cannot be a folder name "
                         "(empty, starts with '.', or holds a path separator)")
    # a group folder beside the index would take an index file's place; case-insensitive file systems
    # hold one of Library.json and library.json
    if name.lower() in INDEX_FILES:
        raise ValueError(f"{where}: group name {name!r} is the name of one of the library's index files "
                         f"({', '.join(INDEX_FILES)}); rename the group")
    return name


def _is_motion_file(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in (*CLIP_SUFFIXES, SKELETON_SUFFIX)


def groups_from_folder(folder) -> list[Group]:
    """One group per subfolder holding BVH or AMC files (hidden and clip-less subfolders are ignored).

    Raises
    ------
    ValueError
        The folder is missing or holds no group.
    """
    folder = Path(folder).resolve()
    if not folder.is_dir():
        raise ValueError(f"library '{folder}': no such folder")
    groups = []
    for sub in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
        files = sorted(str(p) for p in sub.iterdir() if _is_motion_file(p))
        if any(Path(f).suffix.lower() in CLIP_SUFFIXES for f in files):
            groups.append(Group(check_group_name(sub.name, f"library '{folder}'"), tuple(files)))
    if not groups:
        raise ValueError(f"library '{folder}': no subfolder holds BVH or AMC files (one subfolder per group)")
    return groups


def groups_from_manifest(manifest) -> list[Group]:
    """Groups listed in a CSV file with a header ``group,file``; relative files are relative to the manifest.

    Raises
    ------
    ValueError
        Naming the manifest and line: unreadable file, missing columns, empty cells, bad group names.
        A listed file that does not exist is not an error here: its group fails and the others run.
    """
    manifest = Path(manifest).resolve()
    try:
        with open(manifest, newline="", encoding="utf-8-sig") as stream:
            reader = csv.DictReader(stream)
            rows = list(reader)
            header = reader.fieldnames or ()
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise ValueError(f"manifest '{manifest}': cannot be read ({error})") from None
    missing = [c for c in MANIFEST_COLUMNS if c not in header]
    if missing:
        raise ValueError(f"manifest '{manifest}': needs a header line with columns {','.join(MANIFEST_COLUMNS)} "
                         f"(missing {', '.join(missing)})")
    files: dict[str, list[str]] = {}
    for line, row in enumerate(rows, start=2):
        where = f"manifest '{manifest}', line {line}"
        name, file = (row.get("group") or "").strip(), (row.get("file") or "").strip()
        if not file:
            raise ValueError(f"{where}: empty file cell")
        path = Path(os.path.expanduser(file))
        files.setdefault(check_group_name(name, where), []).append(str(path if path.is_absolute()
                                                                       else (manifest.parent / path).resolve()))
    if not files:
        raise ValueError(f"manifest '{manifest}': lists no file")
    return [Group(name, tuple(sorted(set(paths)))) for name, paths in sorted(files.items())]
