"""The packages import only what their layer allows, and the core does no I/O."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = {
    "topology": set(),
    "kinematics": {"topology"},
    "planner": {"topology", "kinematics"},
    "hw_bridge": {"topology", "kinematics"},
    "api": {"topology", "kinematics", "planner", "hw_bridge"},
}
PURE = ("topology", "kinematics", "planner")
IO_MODULES = {"socket", "serial", "sqlite3", "subprocess", "httpx", "fastapi", "uvicorn", "pty"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_layering(package: str) -> None:
    for path in sorted((ROOT / package).rglob("*.py")):
        project = _imports(path) & set(ALLOWED)
        bad = project - ALLOWED[package] - {package}
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("package", PURE)
def test_core_does_no_io(package: str) -> None:
    for path in sorted((ROOT / package).rglob("*.py")):
        bad = _imports(path) & IO_MODULES
        assert not bad, f"{path.relative_to(ROOT)} imports I/O modules {sorted(bad)}"
        text = path.read_text(encoding="utf-8")
        for call in ("open(", "print("):
            assert f" {call}" not in text and f"\n{call}" not in text, (path, call)


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_public_names_exist(package: str) -> None:
    pkg = importlib.import_module(package)
    for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}."):
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", []):
            assert hasattr(module, name), f"{info.name}.__all__ names missing {name}"
