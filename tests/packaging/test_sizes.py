"""Modules a newcomer can read whole: no module over 500 lines and no class over 300 in the
daemon's packages (rovd/, drivers/), unless its docstring (the module's, or the class's) says
why, in a paragraph that begins ``Size:``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MODULE_LINES = 500
CLASS_LINES = 300
FILES = sorted(p for d in ("rovd", "drivers") for p in (ROOT / d).rglob("*.py"))


def _reason(node: ast.Module | ast.ClassDef) -> str | None:
    doc = ast.get_docstring(node) or ""
    for para in doc.split("\n\n"):
        if para.lstrip().startswith("Size:"):
            return para.strip()
    return None


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_and_classes_are_small_or_say_why(path: Path):
    text = path.read_text(encoding="utf-8")
    tree = ast.parse(text)
    if _reason(tree) is not None:
        return
    lines = text.count("\n")
    assert lines <= MODULE_LINES, f"{path.relative_to(ROOT)}: {lines} lines; split it by job"
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
            if _reason(node) is None:
                assert n <= CLASS_LINES, f"{path.relative_to(ROOT)}: {node.name} is {n} lines"


def test_the_scan_sees_the_packages():
    names = {p.name for p in FILES}
    assert {"controllers.py", "estimator.py", "cia402.py"} <= names
