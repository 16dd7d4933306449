"""The safe states' forces on the model of eq. (3): what they do to the vehicle they model."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovd.control.safe_state import (
    OpenLoopAscent,
    return_target,
    steady_force,
)

JHUROV_X3 = (1603.3, 1766.84, 0.0, -31.01)  # Table III heave [m, d_q, d_l, b]


def fly(plan: OpenLoopAscent, z0: float, w0: float, seconds: float, h: float = 0.01):
    """Eq. (3) integrated under the plan's force: m dw/dt = tau - d_q w|w| - d_l w - b."""
    m, d_q, d_l, b = plan.psi
    z, w, deepest, t = z0, w0, z0, plan.t0
    while t < plan.t0 + seconds:
        tau = plan.force(t)
        w += h * (tau - d_q * w * abs(w) - d_l * w - b) / m
        z += h * w
        deepest = max(deepest, z)
        t += h
    return z, w, deepest


def test_the_steady_forces_are_eq_3_at_rest_and_at_the_rate():
    assert steady_force(JHUROV_X3, 0.0) == JHUROV_X3[3]
    assert steady_force(JHUROV_X3, -0.1) == pytest.approx(-31.01 - 1766.84 * 0.01)
    assert return_target(10.3, 0.5, 10.0, 0.2) == pytest.approx(9.8)
    assert return_target(0.1, 0.5, 0.8, 0.2) == pytest.approx(0.65)  # narrower than 2 margins


@settings(max_examples=40, deadline=None)
@given(w0=st.floats(-0.1, 0.13), z0=st.floats(1.0, 10.0))
def test_a_heavy_vehicle_is_braked_then_rises_to_the_safe_depth_and_stops(w0, z0):
    plan = OpenLoopAscent.plan(0.0, z0, w0, 0.5, 0.1, 0.05, JHUROV_X3)
    z, w, deepest = fly(plan, z0, w0, plan.t_end + 10.0)
    # it sinks no further than braking at 0.05 m/s^2 takes (v^2 / 2a), never more
    assert deepest - z0 <= max(w0, 0.0) ** 2 / (2 * 0.05) + 1e-3
    # it rose to the safe depth, on the model exactly ...
    assert z == pytest.approx(0.5, abs=1e-2) or z0 + max(w0, 0.0) ** 2 / 0.1 < 0.5
    # ... and is left at rest, the buoyancy cancelled
    assert abs(w) < 1e-3


def test_a_vehicle_sinking_at_0_1_m_s_is_stopped_within_a_tenth_of_a_metre():
    plan = OpenLoopAscent.plan(0.0, 5.0, 0.1, 0.5, 0.1, 0.05, JHUROV_X3)
    _z, _w, deepest = fly(plan, 5.0, 0.1, 10.0)
    assert deepest - 5.0 == pytest.approx(0.1, abs=5e-3)  # 0.1^2 / (2 * 0.05)
    steady = OpenLoopAscent(0.0, -0.1, 0.1, 1.0, JHUROV_X3, 1e9)  # the steady force alone
    _z, _w, deepest_steady = fly(steady, 5.0, 0.1, 20.0)
    assert deepest_steady - 5.0 > 0.2  # what the steady ascent force alone lets it sink
