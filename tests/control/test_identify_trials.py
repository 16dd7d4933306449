"""ControlCore's identification trials: the mode gate, open loop on one DOF while the others
hold, the envelope abort at zero thrust, the end of a trial, e-stop and failsafes."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import pytest

from rovd.config import HoldSpec, RovdConfig, SinusoidSpec, deep_merge, load_config
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore, Mode
from rovd.control.excitation import thrust_at


@dataclass
class FakeState:
    x: np.ndarray = field(default_factory=lambda: np.array([1.0, -2.0, 2.0, 0.3]))
    v: np.ndarray = field(default_factory=lambda: np.zeros(4))
    valid: np.ndarray = field(default_factory=lambda: np.ones(4, dtype=bool))
    x_dot: np.ndarray = field(default_factory=lambda: np.zeros(4))


def make_core(jhurov_path, **over) -> ControlCore:
    base = load_config(jhurov_path)
    holds = {"trajectory": {d: {"kind": "hold"} for d in ("x1", "x2", "x3", "x4")}}
    cfg = RovdConfig.model_validate(deep_merge(base.model_dump(), deep_merge(holds, over)))
    return ControlCore(cfg, Allocator(cfg.thrusters))


@pytest.fixture
def core(jhurov_path) -> ControlCore:
    return make_core(jhurov_path)


def holding(core: ControlCore, s: FakeState, now: float = 0.0) -> None:
    core.enable(["x1", "x2", "x3", "x4"], s, now)
    core.step(now, 0.01, s)


def surge_thrust(core: ControlCore, at: float) -> float:
    p = core.cfg.identify.profiles["surge"]
    return core.cfg.vehicle.model["x1"].b + thrust_at(p, at)


def test_a_trial_is_refused_unless_identification_mode_is_on(core):
    s = FakeState()
    holding(core, s)
    before = core.checkpoint()
    with pytest.raises(RuntimeError, match="identification mode is off"):
        core.start_trial("x1", "surge", s, 0.0)
    assert core.trial is None and core.refs == before.parts["commands"]["refs"]
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    assert core.trial is not None and core.trial.dof == "x1"


def test_identification_mode_needs_profiles_and_no_fault(jhurov_path):
    base = load_config(jhurov_path)
    cfg = RovdConfig.model_validate({**base.model_dump(), "identify": {}})
    core = ControlCore(cfg, Allocator(cfg.thrusters))
    with pytest.raises(ValueError, match="no identification profiles configured"):
        core.set_identify_mode(True, 0.0)
    core = make_core(jhurov_path)
    core.fault("e-stop: test")
    with pytest.raises(ValueError, match="in fault"):
        core.set_identify_mode(True, 0.0)
    assert not core.identify_mode


def test_a_trial_needs_its_dof_enabled_and_at_rest(core):
    s = FakeState()
    core.set_identify_mode(True, 0.0)
    with pytest.raises(RuntimeError, match="x1 is not enabled"):
        core.start_trial("x1", "surge", s, 0.0)
    core.enable(["x1"], s, 0.0)
    core.set_trajectory("x1", SinusoidSpec(kind="sinusoid", amplitude=0.5, omega=0.39), 0.0)
    with pytest.raises(RuntimeError, match="x1 is moving on its trajectory"):
        core.start_trial("x1", "surge", s, 3.0)
    s.valid = np.array([False, True, True, True])
    core.set_trajectory("x1", HoldSpec(kind="hold"), 3.0)
    with pytest.raises(RuntimeError, match="state not valid"):
        core.start_trial("x1", "surge", s, 30.0)


def test_open_loop_thrust_on_one_dof_while_the_others_hold(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    pushed = 0.0
    for now in (0.01, 1.0, 1.5625, 3.0):
        res = core.step(now, 0.01, s)
        pushed = max(pushed, abs(res.tau[0]))
        assert res.mode is Mode.ACTIVE
        assert res.tau[0] == pytest.approx(surge_thrust(core, now))  # the profile, open loop
        assert res.control.tau_ff[0] == res.tau[0] and res.control.tau_p[0] == 0.0
        np.testing.assert_allclose(res.x_d, s.x)  # every DOF (x1 too) references its start
        np.testing.assert_allclose(res.v_d, 0.0)
    assert pushed == pytest.approx(40.0 - 1.96)  # the first sine's crest at a quarter period
    # The thrust is what the allocation delivers on x1: the others get their law's τ.
    np.testing.assert_allclose(res.tau[1:], [1.73, -31.01, 0.1197], atol=1e-9)


def test_leaving_the_envelope_ends_the_trial_at_zero_thrust_with_a_reason(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    core.events.clear()
    core.step(1.0, 0.01, s)
    s.x = s.x + np.array([0.81, 0.0, 0.0, 0.0])  # max_excursion of x1 is 0.8 m
    res = core.step(1.01, 0.01, s)
    assert core.trial is None
    assert not res.enabled[0] and res.enabled[1:].all() and res.mode is Mode.ACTIVE
    assert res.tau[0] == 0.0
    # x1's own thrusters (the aft pair also yaws) carry only the other DOFs' τ now.
    alloc = core.allocator.allocate(np.array([0.0, *res.tau[1:]]))
    np.testing.assert_allclose(res.currents, alloc.currents)
    warn = [m for lvl, m in core.events if lvl == logging.WARNING]
    assert warn == [
        "identification x1 'surge' ended early: x1 0.81 m from the start > 0.8 m; zero thrust on x1"
    ]


def test_too_fast_also_ends_it(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    s.v = np.array([-0.51, 0.0, 0.0, 0.0])
    res = core.step(0.5, 0.01, s)
    assert core.trial is None and not res.enabled[0] and res.tau[0] == 0.0


def test_e_stop_during_a_trial_wins_and_turns_identification_off(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    core.step(1.0, 0.01, s)
    core.fault("e-stop: operator")
    res = core.step(1.01, 0.01, s)
    assert res.mode is Mode.FAULT and core.trial is None and not core.identify_mode
    assert np.all(res.currents == 0.0) and np.all(res.tau == 0.0)
    assert (logging.WARNING, "identification x1 'surge' ended: fault: e-stop: operator") in (
        core.events
    )
    core.reset()
    holding(core, s, 2.0)
    with pytest.raises(RuntimeError, match="identification mode is off"):
        core.start_trial("x1", "surge", s, 2.0)  # turned on again explicitly, or nothing


@pytest.mark.parametrize("kwargs", [{"lateness": 0.3}, {"amplifier_faults": ["amplifier 1: lost"]}])
def test_any_failsafe_ends_the_trial(core, kwargs):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    res = core.step(1.0, 0.01, s, **kwargs)
    assert res.mode is Mode.FAULT and core.trial is None and np.all(res.currents == 0.0)


def test_a_stale_sensor_ends_the_trial_with_its_dof(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    s.valid = np.array([False, False, True, True])
    res = core.step(1.0, 0.01, s, stale_sensors=["sharps"])
    assert core.trial is None and not res.enabled[0] and res.tau[0] == 0.0
    assert res.mode is Mode.ACTIVE  # x3 and x4 hold on


def test_at_its_duration_the_dof_goes_back_to_its_controller_holding_where_it_is(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    end = core.trial.end_t
    s.x = s.x + np.array([0.3, 0.0, 0.0, 0.0])  # where the trial left it
    res = core.step(end, 0.01, s)
    assert core.trial is None and res.enabled[0]
    assert res.x_d[0] == pytest.approx(s.x[0])  # bumpless from its state: no pull back
    assert res.tau[0] == pytest.approx(-1.96)  # NL's feedforward b only: no error, no kick
    assert core.identify_mode  # still on: the next trial needs no new permission


def test_stop_turn_off_and_hold_station_end_the_trial_the_same_way(core):
    s = FakeState()
    for end in ("stop", "mode off", "hold"):
        holding(core, s)
        core.set_identify_mode(True, 0.0)
        core.start_trial("x1", "surge", s, 0.0)
        if end == "stop":
            core.stop_trial("x1", 0.5)
        elif end == "mode off":
            core.set_identify_mode(False, 0.5)
        else:
            core.hold_station(0.5)  # what a lost operator heartbeat does
        assert core.trial is None and core.enabled[0]
        res = core.step(0.5, 0.01, s)
        assert res.tau[0] == pytest.approx(-1.96)
    with pytest.raises(RuntimeError, match="no identification trial running on x2"):
        core.stop_trial("x2", 1.0)


def test_the_trial_dof_cannot_be_given_a_trajectory_meanwhile(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    with pytest.raises(ValueError, match="x1 is in an identification trial"):
        core.set_trajectory("x1", HoldSpec(kind="hold"), 0.5)
    core.set_trajectory("x2", HoldSpec(kind="hold"), 0.5)  # the others can


def test_a_chirp_is_tracked_by_the_dof_own_controller(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    trial = core.start_trial("x1", "chirp", s, 0.0)
    assert not trial.open_loop
    res = core.step(20.0, 0.01, s)
    ref = trial.reference.sample(20.0)
    assert res.x_d[0] == pytest.approx(ref.x) and res.v_d[0] == pytest.approx(ref.v)
    assert res.control.tau_p[0] != 0.0  # the law acts on the chirp's error


def test_disabling_the_trial_dof_ends_the_trial_at_once(core):
    s = FakeState()
    holding(core, s)
    core.set_identify_mode(True, 0.0)
    core.start_trial("x1", "surge", s, 0.0)
    core.disable(["x1"], "disabled by operator")
    core.enable(["x1"], s, 0.5)  # in the same tick boundary: back under its controller
    assert core.trial is None
    res = core.step(1.5625, 0.01, s)
    assert res.tau[0] == pytest.approx(-1.96)  # its law, not the profile's 38 N
