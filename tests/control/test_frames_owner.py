"""``rovd.frames`` is the one owner of angle wrapping and world ↔ body rotation for the control
core and the gyro reset: the scalar path (a tick's floats) gives the array path's bits."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import rovd
from rovd.estimation import gyro_reset
from rovd.frames import body_to_world_4, world_to_body, world_to_body_4, wrap_angle

ROOT = Path(rovd.__file__).parent
finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(finite)
def test_wrap_of_a_float_is_a_float_with_the_arrays_bits(a: float) -> None:
    w = wrap_angle(a)
    assert type(w) is float
    arr = wrap_angle(np.array([a]))
    assert w == arr[0] and math.copysign(1.0, w) == math.copysign(1.0, arr[0])
    assert -math.pi <= w < math.pi


def test_wrap_of_a_numpy_scalar_is_a_float():
    assert type(wrap_angle(np.float64(4.0))) is float
    assert wrap_angle(4.0) == 4.0 - 2 * math.pi


@given(st.lists(finite, min_size=4, max_size=4), st.floats(-10, 10))
def test_world_to_body_4_rotates_x1_x2_only(w: list[float], psi: float) -> None:
    b = world_to_body_4(w, psi)
    assert tuple(b[:2]) == world_to_body(w[0], w[1], psi)
    assert b[2] == w[2] and b[3] == w[3]
    np.testing.assert_allclose(body_to_world_4(b, psi), w, rtol=1e-9, atol=1e-6)


def _wraps_by_hand(path: Path) -> list[int]:
    """Lines with ``... % (2 * pi)``-like modulo arithmetic."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text())):
        mod = isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mod)
        if mod and "pi" in ast.unparse(node.right):  # type: ignore[attr-defined]
            lines.append(node.lineno)
    return lines


def test_no_angle_wrap_outside_frames_in_control_and_gyro_reset():
    files = [*sorted((ROOT / "control").glob("*.py")), ROOT / "estimation" / "gyro_reset.py"]
    assert {str(p.relative_to(ROOT)): _wraps_by_hand(p) for p in files if _wraps_by_hand(p)} == {}
    assert _wraps_by_hand(ROOT / "frames.py")  # the check sees the one that exists
    assert gyro_reset.wrap is wrap_angle
