"""Layering rules of DESIGN.md: ``drivers`` never imports ``rovd``; estimation has no I/O."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_drivers_do_not_import_rovd() -> None:
    code = (
        "import sys, drivers, drivers.sharps, drivers.paro, drivers.kvh, drivers.ln200\n"
        "bad = sorted(m for m in sys.modules if m == 'rovd' or m.startswith('rovd.'))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


def test_estimation_is_pure() -> None:
    forbidden = {"asyncio", "serial", "socket", "time", "threading", "os", "select", "zmq"}
    for path in (ROOT / "rovd" / "estimation").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module.split(".")[0]]
            assert not forbidden & set(names), (path.name, names)
