"""The one reference builder: how a new reference meets the DOF's present (``Join``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovd.config import HoldSpec, MoveSpec, SinusoidSpec
from rovd.control.references import Join, Limits, build_reference, check_finite, stack
from rovd.control.trajectory import Chain, Hold, Move, PerDof, Sinusoid

LIM = Limits(0.2, 0.05)
SIN = SinusoidSpec(kind="sinusoid", amplitude=0.5, omega=0.3925, phase=0.7)


def xva(ref, t: float) -> tuple[float, float, float]:
    r = ref.sample(t)
    return float(r.x), float(r.v), float(r.a)


def test_from_the_state_the_approach_ends_in_the_sinusoids_own_start_state():
    ref = build_reference(SIN, 1.0, 0.05, 0.0, LIM, 2.0, join=Join.STATE)
    assert isinstance(ref, Chain)
    assert xva(ref, 2.0) == pytest.approx((1.0, 0.05, 0.0))
    before, after = xva(ref, ref.switch_t - 1e-9), xva(ref, ref.switch_t)
    assert before == pytest.approx(after, abs=1e-6)  # x, v and a: no step in m a_d
    x, v, a = after
    assert x == pytest.approx(1.0 + 0.5 * math.cos(0.7))  # centred on x0
    assert v == pytest.approx(-0.5 * 0.3925 * math.sin(0.7))
    assert a == pytest.approx(-0.5 * 0.3925**2 * math.cos(0.7))


@pytest.mark.parametrize(("v0", "start"), [(math.nan, 0.0), (10.0, 0.2), (-10.0, -0.2)])
def test_from_the_state_a_bad_or_fast_velocity_is_not_the_start(v0, start):
    spec = HoldSpec(kind="hold", setpoint=3.0)
    ref = build_reference(spec, 1.0, v0, 7.0, LIM, 0.0, join=Join.STATE)
    assert xva(ref, 0.0) == pytest.approx((1.0, start, 0.0))  # clipped; a measured a unused


def test_from_the_reference_x_v_and_a_are_continuous():
    for spec in (SIN, HoldSpec(kind="hold"), MoveSpec(kind="move", target=4.0, v_max=1, a_max=1)):
        ref = build_reference(spec, 1.0, 0.3, -0.02, LIM, 5.0, join=Join.REFERENCE)
        assert xva(ref, 5.0) == pytest.approx((1.0, 0.3, -0.02), abs=1e-12)
        check_finite(ref, 5.0)


def test_a_hold_without_setpoint():
    here = HoldSpec(kind="hold")
    assert isinstance(build_reference(here, 1.0, 0.3, 0.0, LIM, 0.0, join=Join.STATE), Hold)
    assert isinstance(build_reference(here, 1.0, 0.0, 0.0, LIM, 0.0, join=Join.DIRECT), Hold)
    # While enabled it brakes and comes back to where the reference was.
    ref = build_reference(here, 1.0, 0.3, 0.0, LIM, 0.0, join=Join.REFERENCE)
    assert isinstance(ref, Move) and ref.target == 1.0
    assert xva(ref, ref.duration + 1.0) == (1.0, 0.0, 0.0)


def test_move_limits_are_the_specs_except_from_the_state():
    spec = MoveSpec(kind="move", target=10.0, v_max=1.0, a_max=1.0)
    own = build_reference(spec, 0.0, 0.0, 0.0, LIM, 0.0, join=Join.REFERENCE)
    daemon = build_reference(spec, 0.0, 0.0, 0.0, LIM, 0.0, join=Join.STATE)
    ts = np.linspace(0.0, daemon.duration, 500)
    assert max(abs(xva(own, t)[1]) for t in ts) == pytest.approx(1.0, rel=0.06)
    assert max(abs(xva(daemon, t)[1]) for t in ts) <= LIM.v_max * (1 + 1e-9)


def test_a_heading_goes_the_short_way_round():
    spec = HoldSpec(kind="hold", setpoint=-3.0)  # 0.283 rad past +pi from 3.0
    turn = build_reference(spec, 3.0, 0.0, 0.0, LIM, 0.0, heading=True, join=Join.STATE)
    assert turn.target == pytest.approx(3.0 + (2 * math.pi - 6.0))
    line = build_reference(spec, 3.0, 0.0, 0.0, LIM, 0.0, join=Join.STATE)
    assert line.target == -3.0
    # A sinusoid keeps the winding its approach chose.
    sin = SinusoidSpec(kind="sinusoid", amplitude=0.1, omega=0.5, offset=-3.0)
    ref = build_reference(sin, 3.0, 0.0, 0.0, LIM, 0.0, heading=True, join=Join.STATE)
    assert xva(ref, ref.switch_t)[0] == pytest.approx(3.0 + (2 * math.pi - 6.0) + 0.1)


def test_direct_is_the_trajectory_itself_and_stacks_into_one_sinusoid():
    specs = [SIN, SinusoidSpec(kind="sinusoid", amplitude=0.2, omega=1.0, offset=3.0)]
    refs = [
        build_reference(s, x, 0.0, 0.0, LIM, 1.5, join=Join.DIRECT)
        for s, x in [(SIN, 1), (specs[1], 9)]
    ]
    assert all(isinstance(r, Sinusoid) and r.t0 == 1.5 for r in refs)
    assert xva(refs[0], 1.5)[0] == pytest.approx(1.0 + 0.5 * math.cos(0.7))
    assert xva(refs[1], 1.5)[0] == pytest.approx(3.2)
    both = stack(refs)
    assert isinstance(both, Sinusoid)
    for t in (1.5, 4.0, 11.0):
        np.testing.assert_allclose(both.sample(t).x, PerDof(refs).sample(t).x, rtol=1e-15)
    mixed = stack([refs[0], Hold(2.0)])
    assert isinstance(mixed, PerDof)
    assert list(mixed.sample(3.0).x) == [xva(refs[0], 3.0)[0], 2.0]


def test_an_unreachable_start_is_refused():
    with pytest.raises(ValueError):
        build_reference(HoldSpec(kind="hold", setpoint=1.0), math.inf, 0.0, 0.0, LIM, 0.0)
