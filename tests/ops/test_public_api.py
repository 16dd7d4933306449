"""Operations reach the control core through its public API only, and the daemon has no
operations branches: its hooks are a null object until ``Operations`` starts."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import rovd.ops
from rovd.config import load_config
from rovd.ops.operations import NullOps, Operations
from rovd.runtime.daemon import Daemon

OPS = sorted(Path(rovd.ops.__file__).parent.glob("*.py"))


def _reaches_into_the_core(tree: ast.AST) -> list[str]:
    """``core._x``, ``core.controller`` (read or written) and ``controller.<attr>[i] = ...``."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            base = node.value
            name = base.attr if isinstance(base, ast.Attribute) else getattr(base, "id", "")
            if name == "core" and (node.attr.startswith("_") or node.attr == "controller"):
                found.append(f"line {node.lineno}: core.{node.attr}")
    return found


@pytest.mark.parametrize("path", OPS, ids=lambda p: p.name)
def test_ops_use_the_cores_public_api(path):
    assert _reaches_into_the_core(ast.parse(path.read_text())) == []


def test_the_check_sees_a_private_reach():
    bad = "self.core._update_dof_cfg('x1', kp=1)\nself.core.controller.kp[0] = 5\n"
    assert len(_reaches_into_the_core(ast.parse(bad))) == 2


def test_null_ops_has_every_hook_of_operations():
    hooks = {"start", "stopping", "close", "before_tick", "after_tick"}
    for name in hooks:
        assert callable(getattr(NullOps, name)) and callable(getattr(Operations, name))


def test_a_daemon_not_running_has_null_ops(jhurov_path):
    d = Daemon(load_config(jhurov_path))  # nothing is opened before ``run``
    assert isinstance(d.ops, NullOps)
