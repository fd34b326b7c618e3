"""Output folders Motion LDS writes into: what it owns there, its staging, and one run at a time.

A run writes only inside its output folder and replaces or removes only what Motion LDS itself
wrote there:

- every top-level file a run writes is listed, with its SHA-256, in the folder's record
  (:data:`RECORD_FILE`); a file that is not listed, or whose bytes changed since, is never
  replaced;
- a folder published whole (a library group) carries its own mark (:data:`FOLDER_MARK`) listing
  its files and hashes and the inputs it was made from; it is replaced only while it holds
  exactly those files, unchanged;
- staging (temporary files and folders) is named after the writing process's host and id; a
  later run removes only staging whose process is gone;
- one run holds an output folder at a time (:func:`hold`), and a second run is told which.

An output folder that is, holds or sits inside an input is refused (:func:`check_apart`).

The module uses only the standard library (and core._files): the batch loads it before numpy or Blender.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import socket
import sys
import time
import uuid
from pathlib import Path

from ._files import chmod_as_created

PROGRAM = "motion_lds"
PREFIX = ".motion_lds-"  # every name Motion LDS gives its own bookkeeping and staging
RECORD_FILE = PREFIX + "owned.json"
FOLDER_MARK = PREFIX + "owned.json"  # the same name inside a folder published whole
LOCK_FILE = PREFIX + "lock"
STAGING_MARK = PREFIX + "staging"  # inside every staging folder: it was made by Motion LDS
RECORD_SCHEMA = 1
_STAGING = re.compile(re.escape(PREFIX)
                      + r"(?P<kind>[a-z]+)-(?P<host>[A-Za-z0-9_.]+)-(?P<pid>[0-9]+)-[0-9a-f]{8}(-.*)?$")


class OutputError(ValueError):
    """An output folder or file that a run must not write; the message is one line naming it."""


# ---------------------------------------------------------------------------------------------
# Inputs and outputs apart


def check_apart(outputs: dict[str, Path], inputs) -> None:
    """Refuse an output that is, holds or sits inside an input.

    Parameters
    ----------
    outputs : dict
        ``{what the user called it (e.g. "--out"): folder}``.
    inputs : iterable of path-like
        Input files and folders.

    Raises
    ------
    OutputError
        Naming the output and the input.
    """
    resolved_inputs = [Path(p).resolve() for p in inputs]
    for label, folder in outputs.items():
        out = Path(folder).resolve()
        for source in resolved_inputs:
            if out == source:
                relation = "is the input"
            elif _inside(out, source):
                relation = "lies inside the input"
            elif _inside(source, out):
                relation = "holds the input"
            else:
                continue
            raise OutputError(f"{label} '{out}' {relation} '{source}': choose an output folder apart from "
                              "the inputs (Motion LDS never writes among its inputs)")


def _inside(path: Path, folder: Path) -> bool:
    return folder != path and folder in path.parents


# ---------------------------------------------------------------------------------------------
# What Motion LDS owns in a folder


def sha256_of(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: Path) -> str | None:
    """SHA-256 of a regular file's bytes; None for anything else (a folder, a FIFO, missing)."""
    try:
        if not path.is_file():
            return None
        digest = hashlib.sha256()
        with open(path, "rb") as stream:
            for block in iter(lambda: stream.read(1 << 20), b""):
                digest.update(block)
        return digest.hexdigest()
    except OSError:
        return None


def read_record(folder: Path) -> dict[str, list[str]]:
    """``{file name: [sha256, ...]}`` of the top-level files Motion LDS wrote into ``folder`` (empty if none).

    A name holds two hashes only while a write is under way (the old bytes and the new), so a run
    stopped between the record and the rename still owns whichever of the two the file holds.
    """
    files = _read_mark(Path(folder) / RECORD_FILE).get("files", {})
    return {name: [hashes] if isinstance(hashes, str) else list(hashes) for name, hashes in files.items()}


def _read_mark(path: Path) -> dict:
    """A record or folder mark, validated; ``{}`` for a missing, unreadable or foreign one."""
    try:
        if not path.is_file():
            return {}
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return {}
    if not isinstance(document, dict) or document.get("program") != PROGRAM:
        return {}
    files = document.get("files")
    if not isinstance(files, dict) or not all(isinstance(k, str) and _is_hashes(v) for k, v in files.items()):
        return {}
    return document


def _is_hashes(value) -> bool:
    return isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, str) for v in value))


def check_replaceable(folder: Path, names) -> None:
    """Every entry of ``names`` in ``folder`` is absent or Motion LDS's own, unchanged.

    Raises
    ------
    OutputError
        Naming the first entry that a run would replace but did not write.
    """
    folder = Path(folder)
    record = read_record(folder)
    for name in names:
        path = folder / name
        if not os.path.lexists(path):
            continue
        if path.is_dir() and not path.is_symlink():
            if not _read_mark(path / FOLDER_MARK):
                raise OutputError(f"'{path}' exists and is a folder Motion LDS did not write: it is left alone; "
                                  "move it away or choose another output folder")
            foreign = foreign_entry(path)
            if foreign is None:
                continue
            raise OutputError(f"'{path}' holds '{foreign}', which Motion LDS did not write: the folder is left "
                              "alone; move that away or choose another output folder")
        if file_sha256(path) not in record.get(name, ()):
            changed = "was changed since Motion LDS wrote it" if name in record else "was not written by Motion LDS"
            raise OutputError(f"'{path}' exists and {changed}: it is left alone; move it away or choose "
                              "another output folder")


def foreign_entry(folder: Path) -> str | None:
    """The first entry of a folder that its mark does not list unchanged (None: the folder is Motion LDS's own)."""
    mark = _read_mark(folder / FOLDER_MARK)
    if not mark:
        return folder.name
    listed = mark["files"]
    for entry in sorted(folder.iterdir(), key=lambda p: p.name):
        if entry.name == FOLDER_MARK:
            continue
        if listed.get(entry.name) is None or entry.is_symlink() or listed[entry.name] != file_sha256(entry):
            return entry.name
    return None


def folder_mark(files: dict[str, bytes], inputs: dict[str, str] | None = None, writer: str = PROGRAM) -> bytes:
    """The mark of a folder published whole with ``files`` ({name: bytes}), made from ``inputs`` ({path: sha256})."""
    document = {"program": PROGRAM, "schema": RECORD_SCHEMA, "writer": writer,
                "files": {name: sha256_of(data) for name, data in files.items()},
                "inputs": dict(sorted((inputs or {}).items()))}
    return (json.dumps(document, indent=1) + "\n").encode()


def record_written(folder: Path, written: dict[str, str], writer: str = PROGRAM, *, pending: bool = False) -> None:
    """Record ``written`` ({file name: sha256}) in ``folder``'s record (atomically replaced).

    ``pending``: the files are about to be replaced, so each name keeps its current hashes beside
    the new one until the write is recorded as done.
    """
    folder = Path(folder)
    files = read_record(folder)
    for name, digest in written.items():
        files[name] = sorted({*files.get(name, ()), digest}) if pending else [digest]
    document = {"program": PROGRAM, "schema": RECORD_SCHEMA, "writer": writer,
                "files": {name: hashes[0] if len(hashes) == 1 else hashes for name, hashes in sorted(files.items())}}
    _replace_bytes(folder, RECORD_FILE, (json.dumps(document, indent=1) + "\n").encode())


def write_owned(folder: Path, name: str, data: bytes, writer: str = PROGRAM) -> Path:
    """Write one top-level file whole (temporary name, then rename) after :func:`check_replaceable`, and record it."""
    folder = Path(folder)
    check_replaceable(folder, [name])
    written = {name: sha256_of(data)}
    record_written(folder, written, writer, pending=True)
    _replace_bytes(folder, name, data)
    record_written(folder, written, writer)
    return folder / name


def _replace_bytes(folder: Path, name: str, data: bytes) -> None:
    temporary = folder / temporary_name("tmp", name)
    try:
        with open(temporary, "xb") as stream:
            stream.write(data)
        as_published(temporary)
        os.replace(temporary, folder / name)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def move_owned(staged: list[Path], folder: Path, writer: str = PROGRAM) -> list[Path]:
    """Move finished files into ``folder`` and record them; every target is checked before the first move."""
    folder = Path(folder)
    check_replaceable(folder, [path.name for path in staged])
    hashes = {path.name: file_sha256(path) for path in staged}
    record_written(folder, hashes, writer, pending=True)
    moved = []
    for path in staged:
        os.replace(path, folder / path.name)
        moved.append(folder / path.name)
    record_written(folder, hashes, writer)
    return moved


# ---------------------------------------------------------------------------------------------
# Staging


def temporary_name(kind: str, name: str = "") -> str:
    """A staging name that carries this process's host and id, so a later run can tell when it is stale."""
    suffix = f"-{name}" if name else ""
    return f"{PREFIX}{kind}-{_host()}-{os.getpid()}-{uuid.uuid4().hex[:8]}{suffix}"


def make_staging(parent: Path, kind: str = "staging") -> Path:
    """A new staging folder in ``parent``, marked as Motion LDS's, named after this process."""
    folder = Path(parent) / temporary_name(kind)
    folder.mkdir()
    (folder / STAGING_MARK).write_text(f"{PROGRAM} staging of process {os.getpid()} on {_host()}\n",
                                       encoding="utf-8")
    return folder


def remove_stale_staging(folder: Path) -> list[str]:
    """Remove staging of Motion LDS in ``folder`` whose process on this host is gone; returns the names removed.

    Entries of processes still running, of other hosts, and anything not named and marked as
    Motion LDS's staging are left alone.
    """
    removed = []
    for entry in Path(folder).iterdir():
        match = _STAGING.match(entry.name)
        if match is None or match["host"] != _host() or _process_alive(int(match["pid"])):
            continue
        if entry.is_dir() and not entry.is_symlink():
            if not (entry / STAGING_MARK).is_file():
                continue
            shutil.rmtree(entry, ignore_errors=True)
        elif entry.is_file() and match["kind"] == "tmp":
            entry.unlink(missing_ok=True)
        else:
            continue
        removed.append(entry.name)
    return removed


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9_.]", "_", socket.gethostname()) or "host"


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    if sys.platform == "win32":
        return _windows_process_alive(pid)
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _windows_process_alive(pid: int) -> bool:
    import ctypes  # os.kill on Windows terminates the process, so ask the kernel instead

    kernel = ctypes.windll.kernel32
    handle = kernel.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
    if not handle:
        return False
    code = ctypes.c_ulong()
    try:
        kernel.GetExitCodeProcess(handle, ctypes.byref(code))
        return code.value == 259  # STILL_ACTIVE
    finally:
        kernel.CloseHandle(handle)


def as_published(path: Path) -> None:
    """Give a staged file or folder the permissions the user's umask gives, like anything else they create
    (temporary files and folders are made private, 0600 and 0700)."""
    chmod_as_created(path, 0o777 if Path(path).is_dir() else 0o666)


# ---------------------------------------------------------------------------------------------
# One run per output folder


@contextlib.contextmanager
def hold(folder: Path, program: str):
    """Hold ``folder`` (created if missing) for this run; the lock goes with the process, even when it is killed.

    Raises
    ------
    OutputError
        Another run holds the folder (naming its program, process and start), or the folder cannot be made.
    """
    folder = Path(folder)
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"output folder '{folder}' cannot be created ({error.strerror or error})") from None
    if not folder.is_dir():
        raise OutputError(f"output '{folder}' is not a folder")
    lock_path = folder / LOCK_FILE
    stream = _locked(lock_path, folder)
    succeeded = False
    try:
        stream.seek(0)
        stream.truncate()
        stream.write(json.dumps({"program": program, "pid": os.getpid(), "host": socket.gethostname(),
                                 "started": time.strftime("%Y-%m-%d %H:%M:%S")}) + "\n")
        stream.flush()
        yield folder
        succeeded = True
    finally:
        # unlinked while still locked: a run that opened this file meanwhile sees it replaced and retries
        with contextlib.suppress(OSError):  # Windows keeps an open file
            lock_path.unlink()
        stream.close()
        if created and not succeeded:
            _remove_if_empty(folder)


def _locked(lock_path: Path, folder: Path):
    """The lock file, open and locked by this process; it is the file at ``lock_path`` once locked."""
    while True:
        try:
            stream = open(lock_path, "a+", encoding="utf-8")
        except OSError as error:
            raise OutputError(f"output folder '{folder}' cannot be written ({error.strerror or error})") from None
        if not _try_lock(stream):
            stream.close()
            raise OutputError(f"output folder '{folder}' is in use by {_holder(lock_path)}; wait for it to finish "
                              "or choose another output folder")
        try:
            if os.path.samestat(os.fstat(stream.fileno()), os.stat(lock_path)):
                return stream
        except FileNotFoundError:
            pass
        stream.close()  # the holder released and removed it between our open and our lock


def _try_lock(stream) -> bool:
    if sys.platform == "win32":
        import msvcrt

        try:
            stream.seek(0)
            msvcrt.locking(stream.fileno(), msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True
    import fcntl

    try:
        fcntl.flock(stream.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _holder(lock_path: Path) -> str:
    try:
        holder = json.loads(lock_path.read_text(encoding="utf-8"))
        return f"{holder['program']} (process {holder['pid']} on {holder['host']}, started {holder['started']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another Motion LDS run"


def _remove_if_empty(folder: Path) -> None:
    """A folder this run created and left empty (it failed before writing) is removed again."""
    with contextlib.suppress(OSError):
        folder.rmdir()


@contextlib.contextmanager
def staged_in(folder: Path, kind: str = "staging"):
    """A staging folder for one run inside ``folder``, removed afterwards whatever happens."""
    staging = make_staging(folder, kind)
    try:
        yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)
