"""Thrust curves (rovd.control.thrust_curve) and their config (rovd.config.thrusters): the table
rule, interpolation exact at the points, the inverse, the dead band, voltage compensation."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from rovd.config.thrusters import T200_VOLTAGE_EXPONENT, ThrustCurveConfig, ThrusterConfig
from rovd.control.thrust_curve import ThrustCurve

KGF = 9.80665
DEAD = 25.0 / 400.0  # the T200's 1475-1525 us dead band in a +-400 us throttle (§9.4)


def t200_like(points: int = 8) -> tuple[list[float], list[float]]:
    """A T200-shaped table at 16 V: quadratic in the throttle beyond the dead band, 5.25 kgf
    forward and 4.1 kgf in reverse at full throttle (§9.4), ``points`` per side."""
    fwd = [DEAD + (1.0 - DEAD) * k / points for k in range(points + 1)]
    command = [-u for u in reversed(fwd)] + fwd
    thrust = [-4.1 * KGF * ((u - DEAD) / (1 - DEAD)) ** 2 for u in reversed(fwd)] + [
        5.25 * KGF * ((u - DEAD) / (1 - DEAD)) ** 2 for u in fwd
    ]
    return command, thrust


COMMAND, THRUST = t200_like()
CURVE = ThrustCurve(COMMAND, THRUST, 16.0)

volts = st.floats(10.0, 18.0)
outside = st.floats(DEAD, 1.0).filter(lambda u: u > DEAD) | st.floats(-1.0, -DEAD).filter(
    lambda u: u < -DEAD
)
throttle = st.floats(-1.5, 1.5)


def test_exact_at_the_table_points():
    for u, f in zip(COMMAND, THRUST, strict=True):
        assert CURVE.thrust(u) == f
        assert CURVE.thrust(u, 16.0) == f
        if f != 0.0:
            assert CURVE.command(f) == u
            assert CURVE.command(f, 16.0) == u


def test_piecewise_linear_between_points():
    k = 11  # a segment away from the dead band
    u0, u1, f0, f1 = COMMAND[k], COMMAND[k + 1], THRUST[k], THRUST[k + 1]
    for w in (0.25, 0.5, 0.9):
        u = u0 + w * (u1 - u0)
        assert CURVE.thrust(u) == pytest.approx(f0 + w * (f1 - f0), rel=1e-12)


@given(outside, volts)
def test_inverse_undoes_the_curve_outside_the_dead_band(u, v):
    assert CURVE.command(CURVE.thrust(u, v), v) == pytest.approx(u, abs=1e-12)


@given(st.floats(-4.1 * KGF, 5.25 * KGF), st.floats(12.0, 16.0))
def test_the_curve_delivers_what_its_inverse_commands(f, v):
    # within reach at every voltage up to the table's (the reach shrinks below 16 V)
    f_in = max(min(f, CURVE.f_max(v)), CURVE.f_min(v))
    assert CURVE.thrust(CURVE.command(f_in, v), v) == pytest.approx(f_in, abs=1e-9)


@given(throttle, throttle, volts)
def test_thrust_is_monotone_in_the_command(a, b, v):
    lo, hi = min(a, b), max(a, b)
    assert CURVE.thrust(lo, v) <= CURVE.thrust(hi, v)


@given(st.floats(-80.0, 80.0), st.floats(-80.0, 80.0), volts)
def test_command_is_monotone_in_the_thrust(a, b, v):
    lo, hi = min(a, b), max(a, b)
    assert CURVE.command(lo, v) <= CURVE.command(hi, v)


def test_dead_band():
    for u in (-DEAD, -0.03, 0.0, 0.01, DEAD):
        assert CURVE.thrust(u) == 0.0
    assert CURVE.command(0.0) == 0.0
    assert CURVE.command(0.0, 12.0) == 0.0
    # a small thrust: just outside the dead band on its side, never a command that gives none
    assert CURVE.command(1e-6) == pytest.approx(DEAD, abs=1e-4)
    assert CURVE.command(1e-6) > DEAD
    assert CURVE.command(-1e-6) == pytest.approx(-DEAD, abs=1e-4)
    assert CURVE.command(-1e-6) < -DEAD
    assert CURVE.command(math.nan) == 0.0


def test_beyond_the_ends_is_clipped():
    assert CURVE.command(1e3) == 1.0 and CURVE.command(-1e3) == -1.0
    assert CURVE.thrust(1.7) == THRUST[-1] and CURVE.thrust(-3.0) == THRUST[0]
    # at a lower voltage the end is reached sooner
    assert CURVE.command(5.0 * KGF, 12.0) == 1.0
    assert CURVE.command(5.0 * KGF, 16.0) < 1.0


def test_voltage_compensation_reproduces_the_published_t200_maxima():
    # default gamma from the 12 V / 16 V maxima (§9.4): the 16 V table predicts 12 V's
    assert CURVE.voltage_exponent == T200_VOLTAGE_EXPONENT == pytest.approx(1.210, abs=1e-3)
    assert CURVE.f_max(16.0) == 5.25 * KGF and CURVE.f_min(16.0) == -4.1 * KGF
    assert CURVE.f_max(12.0) == pytest.approx(3.7 * KGF, rel=3e-3)
    assert CURVE.f_min(12.0) == pytest.approx(-2.9 * KGF, rel=3e-3)
    assert CURVE.f_max(None) == CURVE.f_max(16.0)
    g = (14.0 / 16.0) ** T200_VOLTAGE_EXPONENT
    assert CURVE.thrust(0.5, 14.0) == pytest.approx(CURVE.thrust(0.5) * g, rel=1e-15)


def test_gamma_zero_ignores_the_voltage():
    flat = ThrustCurve(COMMAND, THRUST, 16.0, voltage_exponent=0.0)
    assert flat.thrust(0.7, 11.0) == flat.thrust(0.7, 16.0)


@pytest.mark.parametrize("v", [0.0, -12.0, math.nan, math.inf])
def test_bad_supply_voltage_is_refused(v):
    with pytest.raises(ValueError, match="supply voltage"):
        CURVE.thrust(0.5, v)
    with pytest.raises(ValueError, match="supply voltage"):
        CURVE.command(10.0, v)


@pytest.mark.parametrize(
    "command, thrust, match",
    [
        ([-1, 0, 1], [-1, 0], "one thrust per command"),
        ([-1, 1], [-1, 1], "at least 3 points"),
        ([-1, 0, 0, 1], [-1, 0, 0, 1], "command must increase"),
        ([-1, 0.5, 0, 1], [-1, 0, 0, 1], "command must increase"),
        ([-1, 0, 0.5, 1], [-1, 0, 2, 1], "must not decrease"),
        ([-1, -0.5, 0, 1], [-1, -1, 0, 1], "flat"),
        ([-1, 0, 1], [0.5, 0.7, 1], "reverse and forward"),
        ([-1, 0, 1], [-1, 0, 0], "reverse and forward"),
        ([-1, -0.5, 0.5, 1], [-1, 0, 0.1, 1], "0 at command 0"),
        ([-1, 0, 1], [-1, 0.2, 1], "0 at command 0"),
        ([-1, 0, 1], [-1, 0, math.inf], "finite"),
    ],
)
def test_bad_tables_are_refused_with_the_rule_they_break(command, thrust, match):
    with pytest.raises(ValueError, match=match):
        ThrustCurve(command, thrust, 16.0)
    with pytest.raises(ValidationError, match=match):
        ThrustCurveConfig(voltage=16.0, command=command, thrust=thrust)


def test_bad_voltage_or_exponent_is_refused():
    with pytest.raises(ValueError, match="voltage"):
        ThrustCurve(COMMAND, THRUST, 0.0)
    with pytest.raises(ValueError, match="voltage_exponent"):
        ThrustCurve(COMMAND, THRUST, 16.0, voltage_exponent=-1.0)


UNIT = {"name": "t", "node_id": 1, "position": (0, 0, 0), "direction": (1, 0, 0)}


def test_a_curve_thruster_config_takes_its_limits_from_the_table():
    t = ThrusterConfig(**UNIT, curve={"voltage": 16.0, "command": COMMAND, "thrust": THRUST})
    assert t.current_limit == 1.0 and t.rated_current == 1.0
    assert t.f_max == 5.25 * KGF and t.f_min == -4.1 * KGF
    # the secants: the linear model with the same limits
    assert t.k_t == pytest.approx(5.25 * KGF) and t.k_t_reverse == pytest.approx(4.1 * KGF)
    assert ThrustCurve.of(t.curve).f_max() == t.f_max


def test_a_linear_curve_is_the_k_t_model():
    linear = ThrusterConfig(
        **UNIT, curve={"voltage": 16.0, "command": [-10, 0, 10], "thrust": [-75, 0, 100]}
    )
    kt = ThrusterConfig(**UNIT, k_t=10.0, k_t_reverse=7.5, current_limit=10.0, rated_current=10.0)
    for key in ("k_t", "k_t_reverse", "current_limit", "f_max", "f_min"):
        assert getattr(linear, key) == getattr(kt, key), key
    curve = ThrustCurve.of(linear.curve)
    for i in (-10.0, -3.3, -1e-3, 0.0, 2e-4, 0.7, 6.1, 10.0):
        f = i * kt.k_t if i >= 0 else i * kt.k_t_reverse
        # to the rounding of the table's values (an ulp of 100 N is 1.4e-14 N)
        assert curve.thrust(i) == pytest.approx(f, rel=1e-15, abs=3e-14)
        assert curve.command(f) == pytest.approx(i, rel=1e-15, abs=3e-15)


@pytest.mark.parametrize(
    "extra, match",
    [
        ({"k_t": 10.0}, "k_t = 10 contradicts the curve"),
        ({"k_t_reverse": 7.0}, "k_t_reverse = 7 contradicts the curve"),
        ({"current_limit": 0.8}, "current_limit = 0.8 contradicts the curve"),
    ],
)
def test_a_curve_thruster_refuses_a_second_model(extra, match):
    with pytest.raises(ValidationError, match=match):
        ThrusterConfig(
            **UNIT, **extra, curve={"voltage": 16.0, "command": COMMAND, "thrust": THRUST}
        )


def test_a_curve_thruster_config_survives_a_dump_and_reload():
    # what every config overlay does (deep_merge of model_dump): the derived values come back
    t = ThrusterConfig(**UNIT, curve={"voltage": 16.0, "command": COMMAND, "thrust": THRUST})
    again = ThrusterConfig.model_validate(t.model_dump())
    assert again == t and again.k_t == t.k_t and again.curve == t.curve


@pytest.mark.parametrize("missing", ["k_t", "current_limit", "rated_current"])
def test_a_thruster_without_a_curve_needs_the_linear_model(missing):
    unit = {**UNIT, "k_t": 10.0, "current_limit": 10.0, "rated_current": 10.0}
    del unit[missing]
    with pytest.raises(ValidationError, match=f"{missing} is required"):
        ThrusterConfig(**unit)


gaps = st.lists(st.floats(0.01, 0.5), min_size=1, max_size=6)
steps = st.lists(st.floats(0.01, 50.0), min_size=1, max_size=6)


@st.composite
def tables(draw) -> ThrustCurve:
    """Any valid table: a dead band [lo, hi] around 0 (possibly the single point 0), then
    strictly increasing thrust outside it on either side."""
    lo, hi = -draw(st.floats(0.0, 0.2)), draw(st.floats(0.0, 0.2))
    neg_u, neg_f, pos_u, pos_f = draw(gaps), draw(steps), draw(gaps), draw(steps)
    k = min(len(neg_u), len(neg_f))
    m = min(len(pos_u), len(pos_f))
    command = [lo - sum(neg_u[:i]) for i in range(k, 0, -1)] + [lo]
    thrust = [-sum(neg_f[:i]) for i in range(k, 0, -1)] + [0.0]
    if hi > lo:
        command.append(hi)
        thrust.append(0.0)
    command += [hi + sum(pos_u[: i + 1]) for i in range(m)]
    thrust += [sum(pos_f[: i + 1]) for i in range(m)]
    return ThrustCurve(command, thrust, draw(st.floats(10.0, 50.0)), draw(st.floats(0.0, 2.5)))


@given(tables(), volts)
def test_any_table_is_exact_at_its_points(curve, v):
    for u, f in zip(curve.commands, curve.thrusts, strict=True):
        assert curve.thrust(u) == f
        assert curve.thrust(u, v) == f * curve.gain(v)
        if f != 0.0:
            assert curve.command(f) == u


@given(tables(), st.floats(0.0, 1.0), volts)
def test_any_table_is_inverted_outside_its_dead_band(curve, w, v):
    u = curve.commands
    band = [c for c, f in zip(u, curve.thrusts, strict=True) if f == 0.0]
    lo, hi = min(band), max(band)  # the dead band's edges
    for c in (lo + w * (u[0] - lo), hi + w * (u[-1] - hi)):
        if c not in (lo, hi):
            back = curve.command(curve.thrust(c, v), v)
            assert back == pytest.approx(c, rel=1e-9, abs=1e-9)


@given(tables(), st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=20), volts)
def test_any_table_is_monotone_both_ways(curve, xs, v):
    xs = sorted(xs)
    f = [curve.thrust(x, v) for x in xs]
    assert f == sorted(f)
    span = max(abs(curve.f_min(v)), curve.f_max(v))
    g = [curve.command(x * span, v) for x in xs]
    assert g == sorted(g)
