"""The extension's packages import in one direction: core <- props <- adapters <- operators <- ui (read from the
source, no Blender needed)."""

import ast
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
LAYERS = ("core", "props", "adapters", "operators", "ui")  # each may import those before it, never after


def _imported_packages(source: str, package: tuple) -> set:
    """The extension's top-level packages (or root modules such as preferences) that ``source``, a module of
    ``package`` (its path parts from the root), imports relatively."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level:
            target = package[:len(package) - (node.level - 1)] + tuple(node.module.split(".") if node.module else ())
            found.update(target[:1] or [alias.name for alias in node.names])
    return found


def _imports_of(path: Path) -> set:
    return _imported_packages(path.read_text(encoding="utf-8"), path.relative_to(REPO_ROOT).parts[:-1])


@pytest.mark.parametrize("layer", LAYERS)
def test_a_layer_imports_only_itself_and_the_layers_below(layer):
    allowed = set(LAYERS[:LAYERS.index(layer) + 1]) | ({"preferences"} if layer != "core" else set())
    files = sorted((REPO_ROOT / layer).rglob("*.py"))
    assert files
    for path in files:
        assert _imports_of(path) <= allowed, path.relative_to(REPO_ROOT)


def test_relative_imports_resolve_to_their_top_level_package():
    assert _imported_packages("from ..ui.panel import draw", ("operators",)) == {"ui"}
    assert _imported_packages("from . import bridge", ("adapters",)) == {"adapters"}
    assert _imported_packages("from ..motion import Motion", ("core", "acclaim")) == {"core"}
    assert _imported_packages("from .. import preferences", ("operators",)) == {"preferences"}
    assert _imported_packages("import os\nfrom pathlib import Path", ("ui",)) == set()
