"""Layers import inwards only: core ← models ← io ← stages ← viz ← cli."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vtslam_cli"
OUTER = ("vtslam_cli.models", "vtslam_cli.io", "vtslam_cli.stages", "vtslam_cli.viz", "vtslam_cli.cli")
FORBIDDEN = {
    "core": (*OUTER, "typer", "rich", "matplotlib", "torch", "cv2"),
    "models": (*OUTER[1:], "typer", "rich", "matplotlib"),
    "io": (*OUTER[2:], "typer", "rich"),
    "stages": (*OUTER[3:], "typer"),
    "viz": ("vtslam_cli.cli", "typer"),
}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_point_inwards(layer: str) -> None:
    offenders = []
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        for name in _imports(path):
            if any(name == f or name.startswith(f + ".") for f in FORBIDDEN[layer]):
                offenders.append(f"{path.relative_to(PACKAGE)} imports {name}")
    assert not offenders, "\n".join(offenders)


def test_no_pickle_anywhere() -> None:
    offenders = [str(p) for p in PACKAGE.rglob("*.py") if {"pickle", "dill", "joblib"} & _imports(p)]
    assert not offenders


def test_tests_share_builders_only_through_support() -> None:
    """A test module imports builders from tests.support, never from another test module or conftest."""
    tests_dir = PACKAGE.parent / "tests"
    modules = [p for p in sorted(tests_dir.rglob("*.py")) if p.name.startswith("test_") or p.name == "conftest.py"]
    offenders = [f"{path.relative_to(tests_dir)} imports {name}" for path in modules for name in _imports(path)
                 if name.startswith("tests.") and not name.startswith("tests.support")]
    assert not offenders, "\n".join(offenders)


def test_commands_build_no_payloads() -> None:
    """A command shows the Result its stage built (``as_result``): no command constructs a Result or a Section."""
    offenders = [f"{path.relative_to(PACKAGE)}:{node.lineno} builds a {node.func.id}"
                 for path in sorted((PACKAGE / "cli").glob("*_cmd.py"))
                 for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
                 if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                 and node.func.id in ("Result", "Section")]
    assert not offenders, "\n".join(offenders)
