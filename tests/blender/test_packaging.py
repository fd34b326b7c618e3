"""The built zip: contents, Blender's validator, install/enable/disable, and scipy from the bundled wheel."""

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import addon_utils
import bpy

TAG = f"cp{sys.version_info.major}{sys.version_info.minor}"
EXPECTED_RANGE = {"cp311": ("4.2.0", "5.1.0"), "cp313": ("5.1.0", None)}


def read_zip(path):
    with zipfile.ZipFile(path) as archive:
        return archive.namelist(), tomllib.loads(archive.read("blender_manifest.toml").decode("utf-8"))


def test_zip_holds_the_extension_and_only_its_platform_wheel(extension):
    names, manifest = read_zip(extension.zip_path)
    assert extension.zip_path.name == f"motion_lds-{manifest['version']}-{TAG}-linux_x64.zip"
    for required in ("__init__.py", "blender_manifest.toml", "core/motion.py", "adapters/action_io.py"):
        assert required in names
    top_level = {name.split("/")[0] for name in names}
    assert not top_level & {"tests", "bench", "scripts", "docs", ".venv", "dist", "build", "requirements"}
    assert not any("__pycache__" in name or name.endswith(".pyc") for name in names)
    wheels = [name for name in names if name.endswith(".whl")]
    assert len(wheels) == 1
    wheel = Path(wheels[0]).name
    assert wheel.startswith(f"scipy-1.15.3-{TAG}-{TAG}-manylinux")
    assert not any("numpy" in name for name in wheels)
    assert manifest["id"] == "motion_lds"
    assert (manifest["blender_version_min"], manifest.get("blender_version_max")) == EXPECTED_RANGE[TAG]
    assert f"./wheels/{wheel}" in manifest["wheels"]
    assert manifest["build"]["generated"] == {"platforms": ["linux-x64"], "wheels": [f"./wheels/{wheel}"]}
    assert manifest["permissions"] == {"files": "Read motion files and write reports"}
    assert len(manifest["tagline"]) <= 64


def test_blender_validator_accepts_the_zip(extension):
    result = subprocess.run([sys.executable, str(extension.builder), "validate", str(extension.zip_path)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_installed_extension_is_enabled(extension):
    assert extension.module in bpy.context.preferences.addons
    assert addon_utils.check(extension.module) == (True, True)
    assert Path(bpy.utils.user_resource('EXTENSIONS')).is_relative_to(extension.profile)


def test_disable_then_enable_in_one_session(extension):
    assert bpy.ops.preferences.addon_disable(module=extension.module) == {'FINISHED'}
    assert extension.module not in bpy.context.preferences.addons
    assert bpy.ops.preferences.addon_enable(module=extension.module) == {'FINISHED'}
    assert extension.module in bpy.context.preferences.addons
    assert addon_utils.check(extension.module) == (True, True)


def test_scipy_comes_from_the_bundled_wheel(extension):
    import numpy
    import scipy
    import scipy.linalg

    assert Path(scipy.__file__).is_relative_to(extension.site_packages)
    assert scipy.__version__ == "1.15.3"
    others = [Path(entry) / "scipy" for entry in sys.path
              if entry and not Path(entry).is_relative_to(extension.site_packages)]
    assert not [path for path in others if path.exists()], "another scipy is on sys.path"
    matrix = numpy.array([[4.0, 1.0], [1.0, 3.0]])
    assert numpy.allclose(scipy.linalg.cholesky(matrix, lower=True) @ scipy.linalg.cholesky(matrix, lower=True).T,
                          matrix)
