"""Shared fixtures of the library tests: a small synthetic library on disk and the CLI as a process."""

import json
import os
import sys
from pathlib import Path

import pytest

from core import owned_output, synthetic
from tests import untouched

REPO_ROOT = Path(__file__).resolve().parents[2]
SCRIPT = REPO_ROOT / "scripts" / "motion_lds_library.py"
FAST = ("--order", "4")  # small models: each group takes about a second
ACTIONS = ("walk", "push", "lift")


def write_library(root: Path, n_groups: int, *, corrupt: bool, n_frames=(60, 75)) -> Path:
    """``n_groups`` synthetic groups of 3 clips (and a group "zz_corrupt" with a truncated BVH)."""
    for index in range(n_groups):
        action = ACTIONS[index % len(ACTIONS)]
        synthetic.write_sample_group(root / f"{action}_{index}", actions=(action,), n_performers=3,
                                     n_frames=n_frames, seed=index)
    if corrupt:
        paths = synthetic.write_sample_group(root / "zz_corrupt", actions=("walk",), n_performers=3,
                                             n_frames=n_frames, seed=99)
        text = Path(paths[1]).read_text()
        Path(paths[1]).write_text(text[: len(text) // 2])
    return root


def run_cli(arguments, timeout=240, **kwargs):
    """The library CLI as a process; it must leave its inputs and the unrelated files in --out as they were."""
    return untouched.run_untouched([sys.executable, SCRIPT], arguments, capture_output=True, text=True,
                                   timeout=timeout, cwd=REPO_ROOT, **kwargs)


def read_index(out: Path) -> dict:
    return json.loads((out / "library.json").read_text())


def by_name(document: dict) -> dict:
    return {group["name"]: group for group in document["groups"]}


def assert_group_complete(folder: Path) -> dict:
    """Every file of a published group is there, and its reports parse."""
    names = {p.name for p in folder.iterdir()}
    assert {"report.json", "report.csv", "rmse.svg", "inputs.svg", "group.json"} <= names, names
    report = json.loads((folder / "report.json").read_text())
    entry = json.loads((folder / "group.json").read_text())
    assert report["source"]["key"] == entry["key"]
    assert report["blender"].startswith("none")
    assert [clip["name"] for clip in report["clips"]] == report["group"]["clips"]
    return report


BOOKKEEPING = (owned_output.RECORD_FILE, owned_output.LOCK_FILE)


def assert_no_leftovers(out: Path) -> None:
    """No staging is left: the only entries of Motion LDS's own besides the outputs are its record and lock."""
    assert not [p.name for p in out.iterdir()
                if p.name.startswith(owned_output.PREFIX) and p.name not in BOOKKEEPING]


@pytest.fixture(scope="session")
def library(tmp_path_factory):
    """6 good groups and one with a corrupt BVH."""
    return write_library(tmp_path_factory.mktemp("library"), 6, corrupt=True)


@pytest.fixture(scope="session")
def first_run(library, tmp_path_factory):
    """The CLI on ``library`` with an embedded LocalCluster of 2 worker processes."""
    out = tmp_path_factory.mktemp("first") / "out"
    completed = run_cli([library, "--out", out, "--workers", 2, *FAST])
    return out, completed


@pytest.fixture
def environment_with_checkout():
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]))


@pytest.fixture(scope="session")
def helpers():
    """This module's helper functions, for the test modules (conftest is not importable by name)."""
    return sys.modules[__name__]


def read_group_entry(folder: Path) -> dict:
    return json.loads((folder / "group.json").read_text())
