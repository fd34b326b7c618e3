"""Blender tests run against the built extension, installed into a throw-away user profile.

Before ``bpy`` is imported, ``BLENDER_USER_RESOURCES`` points Blender's whole user
profile (config, scripts, extensions) at a temporary folder, so no real profile is read
or written. The session fixture ``extension`` builds the linux-x64 zip for the running
Python (3.11: the Blender 4.2-5.0 package, 3.13: the 5.1+ package) with
scripts/build_extension.py --reuse (wheels cached in build/wheels/, so later runs work
offline; zips cached in build/zips/ by a hash of the sources, so 4.2, 4.5 and 5.0 and
later runs of an unchanged checkout install the same zip without building),
installs it with ``extensions.package_install_files`` and yields its facts; tests import
the extension's modules from the installed ``bl_ext`` package, never from the checkout
(the fixtures ``core`` and ``action_io`` give them).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
_EXIT_STATUS = pytest.StashKey[int]()
PROFILE = Path(tempfile.mkdtemp(prefix="motion_lds_profile_"))
os.environ["BLENDER_USER_RESOURCES"] = str(PROFILE)

if importlib.util.find_spec("scipy") is not None:  # it would hide whether the bundled wheel is used
    raise RuntimeError(f"scipy is importable in {sys.prefix}: the Blender test venvs must not have scipy")

import bpy  # noqa: E402  (after the profile is redirected)

EXTENSION_ID = "motion_lds"
REPO_NAME = "user_default"
MODULE = f"bl_ext.{REPO_NAME}.{EXTENSION_ID}"
PYTHON = f"{sys.version_info.major}.{sys.version_info.minor}"


@dataclass(frozen=True)
class InstalledExtension:
    module: str  # e.g. "bl_ext.user_default.motion_lds"
    zip_path: Path
    profile: Path
    site_packages: Path  # where Blender puts the extension's wheels
    builder: Path  # the running Blender's blender_ext.py


def blender_builder() -> Path:
    return Path(bpy.utils.system_resource('SCRIPTS')) / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"


def pytest_sessionfinish(session, exitstatus):
    session.config.stash[_EXIT_STATUS] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Remove the profile, then leave without Python's interpreter teardown.

    The bpy module can crash (SIGSEGV) while Python finalises after the tests, which
    would turn a passing run into a failing exit status; pytest has printed its summary
    by now, so the process ends here with pytest's own status.
    """
    shutil.rmtree(PROFILE, ignore_errors=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(config.stash.get(_EXIT_STATUS, 1))


@pytest.fixture(scope="session")
def extension() -> InstalledExtension:
    # --reuse: one build per state of the sources, shared by every Blender of this Python and every run
    command = [sys.executable, str(REPO_ROOT / "scripts" / "build_extension.py"), "--platform", "linux-x64",
               "--python", PYTHON, "--reuse", "--blender-ext", str(blender_builder())]
    result = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
    if result.returncode != 0:
        pytest.fail(f"build failed: {result.stderr.strip()}", pytrace=False)
    zips = [Path(line) for line in result.stdout.splitlines() if line.endswith(".zip")]
    assert len(zips) == 1, result.stdout
    outcome = bpy.ops.extensions.package_install_files(repo=REPO_NAME, filepath=str(zips[0]),
                                                      enable_on_install=True)
    assert outcome == {'FINISHED'}
    assert MODULE in bpy.context.preferences.addons, f"{MODULE} not enabled after install"
    site_packages = PROFILE / "extensions" / ".local" / "lib" / f"python{PYTHON}" / "site-packages"
    return InstalledExtension(module=MODULE, zip_path=zips[0], profile=PROFILE,
                              site_packages=site_packages, builder=blender_builder())


@pytest.fixture
def empty_scene(extension):
    """A factory-empty file; ``read_homefile`` keeps preferences, so the extension stays enabled.

    (``read_factory_settings`` would reset the preferences and disable it.)
    """
    bpy.ops.wm.read_homefile(use_empty=True)
    assert extension.module in bpy.context.preferences.addons
    yield bpy.context.scene
    bpy.ops.wm.read_homefile(use_empty=True)


@pytest.fixture(scope="session")
def action_io(extension):
    """The installed extension's ``adapters.action_io`` module."""
    return importlib.import_module(f"{extension.module}.adapters.action_io")


class InstalledPackage:
    """A package of the installed extension whose attributes are its submodules, imported on first use."""

    def __init__(self, name: str):
        self._name = name  # e.g. "bl_ext.user_default.motion_lds.core"

    def __getattr__(self, module: str):
        if module.startswith("_"):  # no submodule is private; keeps copy, pickle and repr probes off imports
            raise AttributeError(module)
        return importlib.import_module(f"{self._name}.{module}")


@pytest.fixture(scope="session")
def core(extension) -> InstalledPackage:
    """The installed extension's ``core`` package: ``core.synthetic``, ``core.experiment``, ``core.bvh``, ..."""
    return InstalledPackage(f"{extension.module}.core")


@pytest.fixture(scope="session")
def import_walk_group(core):
    """Write a synthetic walk group as BVH files and import each with Blender's BVH importer.

    ``import_walk_group(folder, n_performers=, n_frames=, seed=, update_scene_duration=False)``
    returns the imported armature objects in file order.
    """
    def import_walk_group(folder, *, n_performers: int, n_frames: tuple[int, int], seed: int,
                          update_scene_duration: bool = False) -> list:
        paths = core.synthetic.write_sample_group(folder, actions=("walk",), n_performers=n_performers,
                                                  n_frames=n_frames, seed=seed)
        objects = []
        for path in paths:
            outcome = bpy.ops.import_anim.bvh(filepath=str(path), update_scene_duration=update_scene_duration)
            assert outcome == {'FINISHED'}
            objects.append(bpy.context.view_layer.objects.active)
        return objects

    return import_walk_group
