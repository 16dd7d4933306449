"""World ↔ body with heading (Table I): known rotations, round trips, heading-error wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rovd.frames import (
    body_to_world,
    body_to_world_velocity,
    position_error_body,
    world_to_body,
    world_to_body_velocity,
    wrap_angle,
)

finite = st.floats(-1e3, 1e3, allow_nan=False)
angle = st.floats(-20.0, 20.0, allow_nan=False)


def test_known_headings() -> None:
    # heading east (90 deg): moving east (world x2) is surge, moving north is to port (-sway)
    assert world_to_body(0.0, 1.0, math.pi / 2) == pytest.approx((1.0, 0.0), abs=1e-15)
    assert world_to_body(1.0, 0.0, math.pi / 2) == pytest.approx((0.0, -1.0), abs=1e-15)
    assert world_to_body(1.0, 0.0, 0.0) == (1.0, 0.0)
    assert body_to_world(1.0, 0.0, math.pi) == pytest.approx((-1.0, 0.0), abs=1e-15)


@given(finite, finite, angle)
def test_round_trip_and_norm(a: float, b: float, psi: float) -> None:
    u, v = world_to_body(a, b, psi)
    assert math.hypot(u, v) == pytest.approx(math.hypot(a, b), rel=1e-12, abs=1e-9)
    assert body_to_world(u, v, psi) == pytest.approx((a, b), rel=1e-12, abs=1e-9)


@given(st.lists(finite, min_size=4, max_size=4), angle)
def test_velocity_vectors(xd: list[float], psi: float) -> None:
    vb = world_to_body_velocity(xd, psi)
    assert vb[2] == xd[2] and vb[3] == xd[3]
    np.testing.assert_allclose(body_to_world_velocity(vb, psi), xd, rtol=1e-12, atol=1e-9)


def test_position_error_rotated_and_heading_wrapped() -> None:
    x_p = np.array([1.0, 1.0, 5.0, math.pi / 2])
    x_d = np.array([1.0, 3.0, 5.5, -math.pi + 0.1])
    e = position_error_body(x_d, x_p)
    # 2 m east of a vehicle heading east is 2 m ahead
    assert e[:3] == pytest.approx([2.0, 0.0, 0.5], abs=1e-12)
    assert e[3] == pytest.approx(math.pi / 2 + 0.1)  # -270 deg + 0.1 rad is +90 deg + 0.1 rad
    assert -math.pi <= e[3] < math.pi


@given(angle)
def test_wrap_range(a: float) -> None:
    w = float(wrap_angle(a))
    assert -math.pi <= w < math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
