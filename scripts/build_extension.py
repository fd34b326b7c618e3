"""Build the Motion LDS extension zips, one per platform and Blender Python, with Blender's own builder.

Two packages share the id ``motion_lds`` and have non-overlapping Blender ranges:

=======  ============  ========================  ===========================================
python   Blender       scipy wheels              zip name
=======  ============  ========================  ===========================================
3.11     4.2 to 5.0    scipy 1.15.3 cp311        ``motion_lds-VERSION-cp311-PLATFORM.zip``
3.13     5.1 and up    scipy 1.15.3 cp313        ``motion_lds-VERSION-cp313-PLATFORM.zip``
=======  ============  ========================  ===========================================

numpy is never bundled (Blender ships it). The scipy wheels are downloaded with
``pip download`` into ``build/wheels/<cpXY>/<platform>/`` (gitignored) and reused from
there afterwards, so a second build needs no network. Each build assembles a clean
staging copy of the extension (``build/staging/<cpXY>/``) with a generated manifest and
runs ``blender_ext.py build --split-platforms`` and then ``blender_ext.py validate`` on
every zip.

Usage::

    python scripts/build_extension.py                       # every platform, both Pythons
    python scripts/build_extension.py --platform linux-x64 --python 3.11 --offline
    python scripts/build_extension.py --platform linux-x64 --python 3.11 --reuse   # tests: built once per sources

Runs on Python 3.11+ (the builder's requirement); the builder is found in a bpy wheel
(``.venv/blender-*`` of this checkout or the running interpreter's ``bpy``) unless
``--blender-ext`` names it.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
MANIFEST = "blender_manifest.toml"
EXTENSION_DIRS = ("core", "props", "adapters", "operators", "ui")
EXTENSION_FILES = ("__init__.py", "preferences.py", "LICENSE", "LICENSE.txt", "README.md")
IGNORED = shutil.ignore_patterns("__pycache__", "*.pyc", ".*")

# pip ``--platform`` tags accepted for each Blender platform, newest first; pip also
# accepts older macOS versions than the one named.
PIP_PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_12_0_arm64",),
    "macos-x64": ("macosx_11_0_x86_64",),
}


class BuildError(Exception):
    """A build step failed; the message is one line for the user."""


@dataclass(frozen=True)
class Target:
    """One package: the Blender Python it is for and the Blender range that bundles that Python."""

    python: str
    scipy: str
    blender_min: str
    blender_max: str | None

    @property
    def tag(self) -> str:
        return "cp" + self.python.replace(".", "")


TARGETS = {
    "3.11": Target(python="3.11", scipy="1.15.3", blender_min="4.2.0", blender_max="5.1.0"),
    "3.13": Target(python="3.13", scipy="1.15.3", blender_min="5.1.0", blender_max=None),
}


def find_builder(explicit: Path | None) -> Path:
    """Path of ``blender_ext.py``: the given one, else the newest found in a bpy wheel."""
    if explicit is not None:
        if not explicit.is_file():
            raise BuildError(f"builder not found: {explicit}")
        return explicit
    relative = "scripts/addons_core/bl_pkg/cli/blender_ext.py"
    roots = list(REPO_ROOT.glob(".venv/blender-*/lib/python3.*/site-packages/bpy"))
    spec = importlib.util.find_spec("bpy")  # locates without importing bpy
    if spec is not None and spec.origin:
        roots.append(Path(spec.origin).parent)
    candidates = [path for root in roots for path in root.glob(f"*/{relative}")]
    if not candidates:
        raise BuildError("Blender's blender_ext.py not found: create .venv/blender-* (./dev test-blender) "
                         "or pass --blender-ext")
    return max(candidates, key=lambda path: tuple(int(p) for p in path.parents[4].name.split(".")))


def wheel_folder(cache: Path, target: Target, platform: str) -> Path:
    return cache / target.tag / platform


def cached_wheels(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.whl")) if folder.is_dir() else []


def ensure_wheels(target: Target, platforms: list[str], cache: Path, *, offline: bool) -> dict[str, Path]:
    """The scipy wheel of ``target`` for each platform, downloaded into the cache when missing."""
    wheels = {}
    for platform in platforms:
        folder = wheel_folder(cache, target, platform)
        prefix = f"scipy-{target.scipy}-{target.tag}-"
        found = [path for path in cached_wheels(folder) if path.name.startswith(prefix)]
        if not found and not offline:
            download_wheel(target, platform, folder)
            found = [path for path in cached_wheels(folder) if path.name.startswith(prefix)]
        if not found:
            how = "run without --offline to download it" if offline else "pip download found nothing"
            raise BuildError(f"no scipy {target.scipy} {target.tag} wheel for {platform} in {folder} ({how})")
        if len(found) > 1:
            raise BuildError(f"several scipy wheels for {platform} in {folder}: {[p.name for p in found]}")
        wheels[platform] = found[0]
    return wheels


def download_wheel(target: Target, platform: str, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
               "--only-binary=:all:", "--no-deps", "--python-version", target.python,
               "--implementation", "cp", "--dest", str(folder)]
    for tag in PIP_PLATFORMS[platform]:
        command += ["--platform", tag]
    command.append(f"scipy=={target.scipy}")
    print(f"downloading scipy {target.scipy} {target.tag} for {platform}", flush=True)
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise BuildError(f"pip download of scipy {target.scipy} {target.tag} for {platform} failed: {last}")


def generated_manifest(source: str, target: Target, platforms: list[str], wheel_paths: list[str]) -> str:
    """The checkout's manifest with the Blender range, platforms and wheels of ``target``."""
    generated_keys = ("blender_version_min", "blender_version_max", "platforms", "wheels")
    lines = source.splitlines()
    first_table = next((i for i, line in enumerate(lines) if line.lstrip().startswith("[")), len(lines))
    head = [line for line in lines[:first_table]
            if not re.match(rf"\s*({'|'.join(generated_keys)})\s*=", line)]
    if any(re.match(r"\s*(platforms|wheels)\s*=\s*\[[^\]]*$", line) for line in head):
        raise BuildError(f"{MANIFEST}: write 'platforms' and 'wheels' on one line each")
    quoted = ", ".join(f'"{p}"' for p in platforms)
    added = [f'blender_version_min = "{target.blender_min}"']
    if target.blender_max is not None:
        added.append(f'blender_version_max = "{target.blender_max}"')
    added.append(f"platforms = [{quoted}]")
    added.append("wheels = [\n" + "".join(f'  "{path}",\n' for path in wheel_paths) + "]")
    text = "\n".join(head).rstrip() + "\n\n# Generated by scripts/build_extension.py.\n" \
        + "\n".join(added) + "\n\n" + "\n".join(lines[first_table:]) + "\n"
    manifest = tomllib.loads(text)
    if manifest.get("wheels") != wheel_paths or manifest.get("platforms") != platforms:
        raise BuildError(f"{MANIFEST}: generated manifest did not parse back as written")
    return text


def stage(target: Target, wheels: dict[str, Path], staging: Path) -> Path:
    """A clean copy of the extension's files with the generated manifest and the wheels."""
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    for name in EXTENSION_FILES:
        if (REPO_ROOT / name).is_file():
            shutil.copy2(REPO_ROOT / name, staging / name)
    for name in EXTENSION_DIRS:
        if (REPO_ROOT / name).is_dir():
            shutil.copytree(REPO_ROOT / name, staging / name, ignore=IGNORED)
    (staging / "wheels").mkdir()
    wheel_paths = []
    for wheel in wheels.values():
        destination = staging / "wheels" / wheel.name
        try:
            os.link(wheel, destination)
        except OSError:
            shutil.copy2(wheel, destination)
        wheel_paths.append(f"./wheels/{wheel.name}")
    source = (REPO_ROOT / MANIFEST).read_text(encoding="utf-8")
    text = generated_manifest(source, target, list(wheels), wheel_paths)
    (staging / MANIFEST).write_text(text, encoding="utf-8")
    return staging


def run_builder(builder: Path, *arguments: str) -> str:
    result = subprocess.run([sys.executable, str(builder), *arguments], capture_output=True, text=True)
    if result.returncode != 0:
        output = " | ".join(line.strip() for line in (result.stdout + result.stderr).splitlines() if line.strip())
        raise BuildError(f"blender_ext.py {arguments[0]} failed: {output}")
    return result.stdout


def check_zip(path: Path, platform: str, wheel: Path) -> None:
    """The zip holds the extension, the manifest and exactly the wheel of its platform."""
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        manifest = tomllib.loads(archive.read(MANIFEST).decode("utf-8"))
    wheels = [name for name in names if name.endswith(".whl")]
    if wheels != [f"wheels/{wheel.name}"]:
        raise BuildError(f"{path.name}: expected only wheels/{wheel.name}, found {wheels}")
    if any(name.split("/")[0] in ("tests", "bench", "scripts", "docs", ".venv", "dist", "build") for name in names):
        raise BuildError(f"{path.name}: contains development files")
    if manifest["build"]["generated"]["platforms"] != [platform]:
        raise BuildError(f"{path.name}: manifest platforms are {manifest['build']['generated']['platforms']}")


def build(target: Target, platforms: list[str], *, builder: Path, output_dir: Path, cache: Path,
          offline: bool) -> list[Path]:
    """Build and validate the zips of ``target`` for ``platforms``; return their paths."""
    wheels = ensure_wheels(target, platforms, cache, offline=offline)
    staging = stage(target, wheels, REPO_ROOT / "build" / "staging" / target.tag)
    run_builder(builder, "validate", str(staging))
    version = tomllib.loads((staging / MANIFEST).read_text(encoding="utf-8"))["version"]
    output_dir.mkdir(parents=True, exist_ok=True)
    stem = output_dir / f"motion_lds-{version}-{target.tag}.zip"
    run_builder(builder, "build", "--source-dir", str(staging), "--output-filepath", str(stem),
                "--split-platforms")
    zips = []
    for platform, wheel in wheels.items():
        path = output_dir / f"{stem.stem}-{platform.replace('-', '_')}.zip"
        if not path.is_file():
            raise BuildError(f"builder did not produce {path}")
        check_zip(path, platform, wheel)
        run_builder(builder, "validate", str(path))
        zips.append(path)
    return zips


def source_digest(target: Target, wheels: dict[str, Path]) -> str:
    """A hash of everything a build of ``target`` is made from: the extension's files, the
    manifest, this script and the wheels' names (not the builder, so the zip of one Python
    serves every Blender of that Python)."""
    files = [REPO_ROOT / MANIFEST, Path(__file__).resolve()]
    files += [REPO_ROOT / name for name in EXTENSION_FILES if (REPO_ROOT / name).is_file()]
    for folder in EXTENSION_DIRS:
        files += sorted(path for path in (REPO_ROOT / folder).rglob("*") if path.is_file()
                        and "__pycache__" not in path.parts and path.suffix != ".pyc"
                        and not path.name.startswith("."))
    digest = hashlib.sha256(repr((target, sorted((p, w.name) for p, w in wheels.items()))).encode())
    for path in files:
        digest.update(str(path.relative_to(REPO_ROOT) if path.is_relative_to(REPO_ROOT) else path.name).encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:20]


def reused_build(target: Target, platforms: list[str], *, builder: Path, zip_cache: Path, cache: Path,
                 offline: bool) -> list[Path]:
    """The zips of ``target`` from ``zip_cache/<source digest>/``, built there first when missing.

    A build goes to a temporary folder that is renamed into place when complete, so a
    cached folder always holds finished, validated zips.
    """
    wheels = ensure_wheels(target, platforms, cache, offline=offline)
    folder = zip_cache / f"{target.tag}-{source_digest(target, wheels)}"
    if not folder.is_dir():
        zip_cache.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(dir=zip_cache, prefix=".partial-"))
        try:
            build(target, platforms, builder=builder, output_dir=partial, cache=cache, offline=offline)
            os.replace(partial, folder)
        except OSError:  # another run finished the same build first
            if not folder.is_dir():
                raise
        finally:
            shutil.rmtree(partial, ignore_errors=True)
        _prune(zip_cache, target, keep=folder)
    zips = [path for platform in platforms for path in folder.glob(f"*-{platform.replace('-', '_')}.zip")]
    if len(zips) != len(platforms):
        raise BuildError(f"{folder}: expected one zip per platform {platforms}, found {[z.name for z in zips]}")
    return zips


def _prune(zip_cache: Path, target: Target, *, keep: Path, n_kept: int = 3) -> None:
    """Remove all but the ``n_kept`` newest cached builds of ``target`` (``keep`` always stays)."""
    builds = sorted(zip_cache.glob(f"{target.tag}-*"), key=lambda path: path.stat().st_mtime, reverse=True)
    for old in [path for path in builds if path != keep][n_kept - 1:]:
        shutil.rmtree(old, ignore_errors=True)


def parse_arguments(argv: list[str] | None) -> argparse.Namespace:
    manifest = tomllib.loads((REPO_ROOT / MANIFEST).read_text(encoding="utf-8"))
    platforms = manifest.get("platforms") or list(PIP_PLATFORMS)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", action="append", choices=platforms,
                        help="build only this platform (repeatable); default: all in the manifest")
    parser.add_argument("--python", choices=(*TARGETS, "all"), default="all",
                        help="Blender's Python: 3.11 (Blender 4.2-5.0), 3.13 (Blender 5.1+) or all")
    parser.add_argument("--output-dir", type=Path, default=REPO_ROOT / "dist")
    parser.add_argument("--wheel-cache", type=Path, default=REPO_ROOT / "build" / "wheels")
    parser.add_argument("--offline", action="store_true", help="use only wheels already in the cache")
    parser.add_argument("--blender-ext", type=Path, default=None, help="path of Blender's blender_ext.py")
    parser.add_argument("--reuse", action="store_true",
                        help="print the zips of an earlier build of the same sources from --zip-cache instead "
                             "of building again (and build there when there is none); --output-dir is unused")
    parser.add_argument("--zip-cache", type=Path, default=REPO_ROOT / "build" / "zips")
    arguments = parser.parse_args(argv)
    arguments.platform = list(dict.fromkeys(arguments.platform or platforms))
    return arguments


def main(argv: list[str] | None = None) -> int:
    if sys.version_info < (3, 11):
        print("build_extension: Python 3.11+ is needed (Blender's builder uses tomllib)", file=sys.stderr)
        return 2
    arguments = parse_arguments(argv)
    targets = list(TARGETS.values()) if arguments.python == "all" else [TARGETS[arguments.python]]
    try:
        builder = find_builder(arguments.blender_ext)
        for target in targets:
            if arguments.reuse:
                paths = reused_build(target, arguments.platform, builder=builder, zip_cache=arguments.zip_cache,
                                     cache=arguments.wheel_cache, offline=arguments.offline)
            else:
                paths = build(target, arguments.platform, builder=builder, output_dir=arguments.output_dir,
                              cache=arguments.wheel_cache, offline=arguments.offline)
            for path in paths:
                print(path)
    except BuildError as error:
        print(f"build_extension: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
