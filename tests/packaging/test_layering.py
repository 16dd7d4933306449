"""Layering (DESIGN.md): the drivers know nothing of control, control and estimation do no I/O,
the daemon never imports the bench, and the bench uses the daemon's public names only."""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PURE = ("rovd/control", "rovd/estimation", "rovd/frames.py")
IO_MODULES = {
    "asyncio", "serial", "socket", "time", "threading", "os", "select", "zmq", "can", "canopen",
    "subprocess", "signal",
}  # fmt: skip


def _imports(path: Path) -> Iterator[tuple[str, list[str]]]:
    """(module, names) of every absolute import in ``path``."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, [a.name for a in node.names]


def _files(*places: str) -> list[Path]:
    out: list[Path] = []
    for p in places:
        path = ROOT / p
        out += [path] if path.is_file() else sorted(path.rglob("*.py"))
    return out


def test_the_drivers_load_nothing_of_the_daemon() -> None:
    code = (
        "import sys, pkgutil, importlib, rovd.drivers, rovd.drivers.can\n"
        "for pkg in (rovd.drivers, rovd.drivers.can):\n"
        "    for m in pkgutil.iter_modules(pkg.__path__, pkg.__name__ + '.'):\n"
        "        importlib.import_module(m.name)\n"
        "bad = sorted(m for m in sys.modules if m.startswith('rovd.')\n"
        "             and not m.startswith('rovd.drivers'))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


def test_the_package_root_imports_nothing() -> None:
    assert not list(_imports(ROOT / "rovd" / "__init__.py"))


def test_control_and_estimation_do_no_io() -> None:
    for path in _files(*PURE):
        for module, _ in _imports(path):
            assert module.split(".")[0] not in IO_MODULES, (path.relative_to(ROOT), module)


def test_the_daemon_never_imports_the_bench() -> None:
    for path in _files("rovd", "drivers"):
        for module, _ in _imports(path):
            assert not module.startswith("rovd.hil"), (path.relative_to(ROOT), module)


def test_the_bench_uses_public_names_only() -> None:
    for path in _files("hil"):
        for module, names in _imports(path):
            if not module.startswith("rovd"):
                continue
            private = [p for p in module.split(".") if p.startswith("_")]
            private += [n for n in names if n.startswith("_")]
            assert not private, (path.relative_to(ROOT), module, private)


def test_only_the_command_lines_import_the_command_lines() -> None:
    """argparse, exit codes and stderr are ``rovd.cli``'s; the library below it (analysis
    included) is called by it and never calls back (the bench, its own tool, may use it)."""
    for path in _files("rovd", "drivers"):
        rel = path.relative_to(ROOT)
        if rel.parts[:2] == ("rovd", "cli") or rel == Path("rovd/__main__.py"):
            continue
        for module, names in _imports(path):
            into_cli = module == "rovd.cli" or module.startswith("rovd.cli.")
            assert not into_cli and not (module == "rovd" and "cli" in names), (rel, module)
