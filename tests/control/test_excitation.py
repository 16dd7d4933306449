"""Identification excitations: thrust profiles, the chirp, a trial's envelope and its plan."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from rovd.config import RovdConfig, deep_merge, load_config
from rovd.config.identify import ChirpProfile, ThrustProfile
from rovd.control.excitation import (
    Chirp,
    plan_trial,
    sequence_seconds,
    thrust_at,
)


def thrust(segments, duration=100.0, **kw) -> ThrustProfile:
    return ThrustProfile(kind="thrust", segments=segments, duration_s=duration, **kw)


def test_sines_and_doublets_in_turn_then_repeated_until_the_duration():
    p = thrust(
        [
            {"shape": "sine", "amplitude": 10.0, "frequency": 0.25, "cycles": 2, "rest_s": 1.0},
            {"shape": "step", "amplitude": -5.0, "hold_s": 2.0, "rest_s": 0.5},
        ],
        duration=20.0,
    )
    assert sequence_seconds(p) == pytest.approx(8.0 + 1.0 + 4.0 + 0.5)
    assert thrust_at(p, 1.0) == pytest.approx(10.0)  # a quarter period of 0.25 Hz
    assert thrust_at(p, 3.0) == pytest.approx(-10.0)
    assert thrust_at(p, 8.5) == 0.0  # the rest after the sine
    assert thrust_at(p, 9.5) == -5.0  # the doublet: first half at the amplitude ...
    assert thrust_at(p, 11.5) == 5.0  # ... then mirrored
    assert thrust_at(p, 13.2) == 0.0
    assert thrust_at(p, 13.5 + 1.0) == pytest.approx(10.0)  # the sequence again
    assert thrust_at(p, 20.0) == 0.0 and thrust_at(p, 25.0) == 0.0  # over
    assert thrust_at(p, -0.1) == 0.0
    # Whole cycles: a sine starts and ends at zero thrust (no step at its edges).
    assert abs(thrust_at(p, 7.999)) < 0.02 and abs(thrust_at(p, 1e-3)) < 0.02


@pytest.mark.parametrize(
    "bad",
    [
        {"shape": "sine", "amplitude": 0.0, "frequency": 0.1},
        {"shape": "sine", "amplitude": 5.0, "frequency": 0.0},
        {"shape": "sine", "amplitude": math.nan, "frequency": 0.1},
        {"shape": "step", "amplitude": 0.0, "hold_s": 1.0},
        {"shape": "step", "amplitude": 5.0, "hold_s": -1.0},
        {"shape": "ramp", "amplitude": 5.0},
    ],
)
def test_bad_segments_are_refused(bad):
    with pytest.raises(ValidationError):
        thrust([bad])


def chirp(**kw) -> Chirp:
    args = {"x0": 0.4, "amplitude": 0.3, "f0": 0.02, "f1": 0.15, "t0": 5.0, "duration": 60.0}
    return Chirp(**{**args, "ramp": 10.0, **kw})


def test_chirp_starts_and_ends_at_rest_and_its_derivatives_are_exact():
    c = chirp()
    for t in (4.0, 5.0, 65.0, 70.0):  # before, at the start, at the end, after
        r = c.sample(t)
        assert (r.x, r.v, r.a) == pytest.approx((0.4, 0.0, 0.0), abs=1e-12)
    # Near the start and end the fade keeps x_d, v_d, a_d continuous (no kick to τ).
    for t in (5.0 + 1e-4, 65.0 - 1e-4):
        r = c.sample(t)
        assert abs(r.x - 0.4) < 1e-9 and abs(r.v) < 1e-6 and abs(r.a) < 1e-3
    ts = np.linspace(5.0, 65.0, 60001)
    s = [c.sample(t) for t in ts]
    x, v, a = (np.array([getattr(r, k) for r in s]) for k in ("x", "v", "a"))
    h = ts[1] - ts[0]
    np.testing.assert_allclose(np.gradient(x, h)[1:-1], v[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(v, h)[1:-1], a[1:-1], atol=1e-5)
    assert np.max(np.abs(x - 0.4)) == pytest.approx(0.3, rel=1e-3)


def test_chirp_sweeps_from_f0_to_f1():
    c = chirp(ramp=0.0)
    # x - x0 = A sin φ(s), φ = 2π (f0 s + (f1 - f0) s² / 2T): it crosses x0 where φ = kπ.
    ts = np.linspace(5.0, 65.0, 600001)
    y = np.array([c.sample(t).x for t in ts]) - 0.4
    inside = (ts[1:] > 5.001) & (ts[1:] < 64.999)
    zc = ts[1:][(np.sign(y[1:]) != np.sign(y[:-1])) & inside] - 5.0
    k = (0.15 - 0.02) / 60.0
    want = [(-0.02 + math.sqrt(0.02**2 + k * n)) / k for n in range(1, 20)]
    want = [w for w in want if w < 60.0]
    assert len(zc) == len(want) == 10
    np.testing.assert_allclose(zc, want, atol=2e-4)


def test_chirp_fade_must_fit_in_its_duration():
    ChirpProfile(kind="chirp", amplitude=0.3, f0=0.02, f1=0.1, duration_s=60.0)  # 15 s fades
    with pytest.raises(ValidationError, match="ramp_s"):
        ChirpProfile(kind="chirp", amplitude=0.3, f0=0.1, f1=0.2, duration_s=10.0, ramp_s=6.0)


@pytest.fixture(scope="module")
def cfg(jhurov_path) -> RovdConfig:
    return load_config(jhurov_path)


def test_plan_refuses_what_is_not_configured_or_not_possible(cfg):
    with pytest.raises(ValueError, match="no identification profile 'nope'; profiles: chirp"):
        plan_trial(cfg, "x1", "nope", 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="'heave' is for x3, not x1"):
        plan_trial(cfg, "x1", "heave", 0.0, 0.0, 0.0)
    big = {
        "kind": "thrust",
        "duration_s": 10.0,
        "segments": [{"shape": "sine", "amplitude": 500.0, "frequency": 0.1}],
    }
    wide = {"kind": "chirp", "amplitude": 0.9, "f0": 0.02, "f1": 0.1, "duration_s": 60.0}
    fast = {"kind": "chirp", "amplitude": 0.3, "f0": 0.02, "f1": 0.5, "duration_s": 60.0}
    over = {"identify": {"profiles": {"big": big, "wide": wide, "fast": fast}}}
    c = RovdConfig.model_validate(deep_merge(cfg.model_dump(), over))
    with pytest.raises(ValueError, match=r"up to 502 .*at most 200"):
        plan_trial(c, "x1", "big", 0.0, 0.0, 0.0)  # the model's b = -1.96 N comes on top
    with pytest.raises(ValueError, match="would leave x1's envelope"):
        plan_trial(c, "x1", "wide", 0.0, 0.0, 0.0)  # amplitude beyond max_excursion
    with pytest.raises(ValueError, match=r"peak speed 0\.942"):
        plan_trial(c, "x1", "fast", 0.0, 0.0, 0.0)  # 2π f1 A beyond max_speed


def test_a_trial_offsets_thrust_by_the_model_buoyancy_and_keeps_its_envelope(cfg):
    t = plan_trial(cfg, "x3", "heave", 2.0, 2.0, now=100.0)
    assert t.open_loop and t.end_t == pytest.approx(160.4)
    assert t.thrust(100.0) == pytest.approx(-31.01)  # b: the thrust that holds it still
    first = cfg.identify.profiles["heave"].segments[0]
    assert t.thrust(100.0 + 0.25 / first.frequency) == pytest.approx(-31.01 + first.amplitude)
    assert t.envelope_problem(2.59, 0.39) is None
    assert "x3 0.61 m from the start > 0.6 m" in t.envelope_problem(2.61, 0.0)
    assert "x3 speed 0.41 m/s > 0.4 m/s" in t.envelope_problem(2.0, -0.41)
    assert t.envelope_problem(math.nan, 0.0) is not None  # NaN is outside every envelope
    assert t.envelope_problem(2.0, math.inf) is not None
    yaw = plan_trial(cfg, "x4", "yaw", math.pi - 0.1, math.pi - 0.1, now=0.0)
    assert yaw.envelope_problem(-math.pi + 0.1, 0.0) is None  # 0.2 rad across the wrap


def test_the_trial_envelope_must_lie_inside_the_vehicle_failsafes(cfg):
    over = {"identify": {"max_excursion": [0.8, 1.2, 0.5, 0.8]}}
    with pytest.raises(
        ValidationError,
        match=r"max_excursion of x2 \(1.2\) must be below daemon.envelope.max_position_error",
    ):
        RovdConfig.model_validate(deep_merge(cfg.model_dump(), over))
