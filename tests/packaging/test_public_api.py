"""The public API (docs/API.md): every installed package declares ``__all__``, every name in it
resolves, the lazy packages list each name once in all three places, and importing a package
imports neither numpy nor pydantic (``rovctl estop`` and a ROS node's start-up pay nothing for
what they do not use)."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_SETUP = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
PACKAGES: list[str] = _SETUP["packages"]
HEAVY = ("numpy", "pydantic")


def _source(package: str) -> Path:
    """The ``__init__.py`` of an installed package name, in the repository's layout
    (``package-dir``: ``rovd.hil.faults`` is ``hil/faults``)."""
    path = package.replace(".", "/")
    for installed, folder in _SETUP["package-dir"].items():
        if package == installed or package.startswith(installed + "."):
            path = folder + package[len(installed) :].replace(".", "/")
    return ROOT / path / "__init__.py"


def test_the_package_list_is_the_installed_one() -> None:
    for package in PACKAGES:
        assert _source(package).is_file(), package
    # and the other way round: a package folder missing from the list is not in the wheel
    listed = {_source(p).parent for p in PACKAGES}
    for top in ("rovd", *_SETUP["package-dir"].values()):
        for init in (ROOT / top).rglob("__init__.py"):
            where = init.parent.relative_to(ROOT)
            assert init.parent in listed, f"{where}/ is not in pyproject's setuptools packages"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_name_in_all_resolves(package: str) -> None:
    module = importlib.import_module(package)
    names = getattr(module, "__all__", None)
    assert names is not None, f"{package} declares no __all__"
    assert len(set(names)) == len(names), f"{package}.__all__ lists a name twice"
    missing = [n for n in names if not hasattr(module, n)]
    assert not missing, f"{package}.__all__ names what it does not have: {missing}"
    assert set(names) <= set(dir(module)), package


def _lazy_lists(tree: ast.Module) -> tuple[set[str], set[str], set[str]] | None:
    """(``__all__``, the TYPE_CHECKING imports, the ``lazy_exports`` map) of a lazy package."""
    declared: set[str] = set()
    typed: set[str] = set()
    lazy: set[str] | None = None
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign):
            target = node.targets[0] if isinstance(node, ast.Assign) else node.target
            if isinstance(target, ast.Name) and target.id == "__all__":
                declared = set(ast.literal_eval(node.value))  # type: ignore[arg-type]
            call = node.value
            if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "lazy_exports":
                where = ast.literal_eval(call.args[1])
                lazy = {name for names in where.values() for name in names}
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom)
                typed |= {a.asname or a.name for a in imp.names}
    defined = {n.name for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef)}
    return None if lazy is None else (declared - defined, typed, lazy)


LAZY = {p: lists for p in PACKAGES if (lists := _lazy_lists(ast.parse(_source(p).read_text())))}


def test_the_heavy_packages_are_lazy() -> None:
    assert {"rovd.config", "rovd.control", "rovd.estimation", "rovd.analysis"} <= set(LAZY)


@pytest.mark.parametrize("package", sorted(LAZY))
def test_a_lazy_package_lists_each_name_in_all_three_places(package: str) -> None:
    declared, typed, lazy = LAZY[package]
    assert declared == lazy, f"{package}: __all__ and lazy_exports differ: {declared ^ lazy}"
    assert declared == typed, f"{package}: __all__ and TYPE_CHECKING differ: {declared ^ typed}"


def test_importing_a_package_imports_neither_numpy_nor_pydantic() -> None:
    # One process, the packages in turn: the first to pull a heavy module is the one named.
    code = (
        "import importlib, sys\n"
        f"for p in {PACKAGES!r}:\n"
        "    importlib.import_module(p)\n"
        f"    heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "    assert not heavy, f'import {p} imported {heavy}'\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr.strip().splitlines()[-1]


def test_a_lazy_name_is_imported_on_first_use_and_kept() -> None:
    code = (
        "import sys, rovd.control\n"
        "assert 'rovd.control.core' not in sys.modules\n"
        "core = rovd.control.ControlCore\n"
        "from rovd.control.core import ControlCore\n"
        "assert core is ControlCore and vars(rovd.control)['ControlCore'] is ControlCore\n"
        "try:\n"
        "    rovd.control.NoSuchName\n"
        "except AttributeError as e:\n"
        "    assert 'NoSuchName' in str(e)\n"
        "else:\n"
        "    raise SystemExit('no AttributeError')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr


def test_a_name_listed_twice_is_refused() -> None:
    from rovd.lazy import lazy_exports

    with pytest.raises(ValueError, match="'X' listed in a and b"):
        lazy_exports("pkg", {"a": ("X",), "b": ("X",)})


def _lazy_map(package: str) -> dict[str, tuple[str, ...]]:
    for node in ast.parse(_source(package).read_text()).body:
        call = getattr(node, "value", None)
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "lazy_exports":
            return ast.literal_eval(call.args[1])
    return {}


@pytest.mark.parametrize("package", sorted(LAZY))
def test_a_lazy_name_is_listed_under_the_module_that_defines_it(package: str) -> None:
    """The package points at each class and function's owner, not at a module that imports it
    (a re-export would break when the importer stops needing the name)."""
    wrong = []
    for module, names in _lazy_map(package).items():
        for name in names:
            obj = getattr(importlib.import_module(module), name)
            owner = getattr(obj, "__module__", None)
            real = (isinstance(obj, type) or callable(obj)) and str(owner).startswith("rovd")
            if real and owner != module:  # (a type alias reports typing's module)
                wrong.append(f"{name}: listed under {module}, defined in {owner}")
    assert not wrong, f"{package}: " + "; ".join(wrong)
