"""ControlCore: modes, failsafes and bumpless enable, with a real allocator and fake states."""

import logging
import re
from dataclasses import dataclass, field

import numpy as np
import pytest

from rovd import DOFS
from rovd.config import HoldSpec, MoveSpec, SinusoidSpec, load_config
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore, Mode
from rovd.control.safe_state import steady_force


@dataclass
class FakeState:
    x: np.ndarray = field(default_factory=lambda: np.array([1.0, -2.0, 2.0, 0.3]))
    v: np.ndarray = field(default_factory=lambda: np.zeros(4))
    valid: np.ndarray = field(default_factory=lambda: np.ones(4, dtype=bool))
    x_dot: np.ndarray = field(default_factory=lambda: np.zeros(4))


@pytest.fixture
def core(jhurov_path):
    cfg = load_config(jhurov_path)
    return ControlCore(cfg, Allocator(cfg.thrusters))


def test_off_until_enabled_gives_zero_current(core):
    res = core.step(0.0, 0.01, FakeState())
    assert res.mode is Mode.OFF
    assert np.all(res.currents == 0.0) and np.all(res.tau == 0.0)


def test_enable_is_bumpless(core):
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=10.0)
    res = core.step(10.0, 0.0, s)
    assert res.mode is Mode.ACTIVE
    np.testing.assert_allclose(res.x_d, s.x, atol=1e-12)  # the reference starts where we are
    np.testing.assert_allclose(res.v_d, 0.0, atol=1e-12)
    # ...so the only force is the model's buoyancy feedforward, not a position-error kick.
    np.testing.assert_allclose(res.tau, [-1.96, 1.73, -31.01, 0.1197], atol=1e-9)
    assert not res.tracking.any()  # still on the approach to each sinusoid's start


def test_reference_reaches_the_sinusoid_after_the_approach(core):
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    switch = core.refs[0].switch_t
    r = core.step(switch + 0.5, 0.01, s)
    assert r.tracking[0]
    cfg = core.cfg.trajectory["x1"]
    # Centred on the enable position (offset unset), Table VI amplitude and frequency.
    assert r.x_d[0] == pytest.approx(s.x[0] + cfg.amplitude * np.cos(cfg.omega * 0.5))


def test_stale_dof_is_disabled_and_others_go_on(core):
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    s.valid = np.array([False, False, True, True])
    res = core.step(0.01, 0.01, s, stale_sensors=["sharps"])
    assert res.mode is Mode.ACTIVE
    assert list(res.enabled) == [False, False, True, True]
    assert res.tau[0] == 0.0 and res.tau[1] == 0.0 and res.tau[2] != 0.0
    assert (logging.WARNING, "x1 disabled: sharps stale") in core.events


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        (
            {"amplifier_faults": ["amplifier 3: SWITCH ON DISABLED while commanding"]},
            "amplifier 3: SWITCH ON DISABLED while commanding",
        ),
        ({"lateness": 0.3}, "loop overrun"),  # past daemon.overrun_limit_s = 0.25 s
    ],
)
def test_failsafes_zero_every_amplifier_and_latch(core, kwargs, reason):
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    res = core.step(0.01, 0.01, s, **kwargs)
    assert res.mode is Mode.FAULT and reason in res.reason
    assert np.all(res.currents == 0.0)
    res = core.step(0.02, 0.01, s)  # the cause is gone: still latched
    assert res.mode is Mode.FAULT and np.all(res.currents == 0.0)
    with pytest.raises(RuntimeError, match="reset first"):
        core.enable(["x1"], s, 0.03)
    core.reset()
    assert core.mode is Mode.OFF


def test_nan_state_never_reaches_an_amplifier(core):
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    s.v = np.array([np.nan, 0.0, 0.0, 0.0])  # a NaN the estimator still calls valid
    res = core.step(0.01, 0.01, s)
    assert res.mode is Mode.FAULT
    assert "non-finite state or reference in x1" in res.reason
    assert np.all(res.currents == 0.0)


def test_enable_refuses_a_dof_without_valid_state(core):
    s = FakeState()
    s.valid = np.array([True, True, False, True])
    with pytest.raises(RuntimeError, match="x3"):
        core.enable(["x3"], s, 0.0)
    assert core.mode is Mode.OFF


def _anl_core(jhurov_path, **daemon):
    cfg = load_config(jhurov_path)
    dofs = {d: c.model_copy(update={"controller": "ANL"}) for d, c in cfg.control.dof.items()}
    hold = {d: HoldSpec(kind="hold") for d in cfg.control.dof}  # references that stay put
    update = {"control": cfg.control.model_copy(update={"dof": dofs}), "trajectory": hold}
    if daemon:
        update["daemon"] = cfg.daemon.model_copy(update=daemon)
    cfg = cfg.model_copy(update=update)
    return ControlCore(cfg, Allocator(cfg.thrusters))


def test_saturation_freezes_adaptation_on_the_same_tick_and_while_the_error_decays(jhurov_path):
    core = _anl_core(jhurov_path)
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    core.step(0.0, 0.0, s)
    psi0 = core.controller.psi[0].copy()
    s.x = s.x - np.array([0.9, 0, 0, 0])  # 0.9 m behind in surge: kp*0.9 = 450 N, past 200 N
    s.v = np.array([-0.05, 0.0, 0.0, 0.0])  # and a velocity error, which ANL adapts on
    r1 = core.step(0.01, 0.01, s)
    assert r1.saturated[0]
    np.testing.assert_array_equal(core.controller.psi[0], psi0)  # not even this tick
    np.testing.assert_array_equal(r1.psi[0], psi0)
    # tau was recomputed with the held estimates: feedforward is psi0 . X, nothing learnt.
    assert r1.control.tau_ff[0] == pytest.approx(psi0[3])
    s.x = s.x + np.array([0.8, 0, 0, 0])  # back within thrust: no saturation...
    r2 = core.step(0.02, 0.01, s)
    assert not r2.saturated[0]
    np.testing.assert_array_equal(core.controller.psi[0], psi0)  # ...but still held
    hold = 2 * core.cfg.vehicle.model["x1"].m / core.cfg.control.dof["x1"].kd
    core.step(0.01 + hold + 0.01, 0.01, s)
    assert not np.array_equal(core.controller.psi[0], psi0)  # adapts again after the hold


def test_losing_every_position_sensor_holds_heading_and_ascends_open_loop(core):
    """The JHUROV is heavy (b3 = -31 N): zero thrust would let it sink. With SHARPS and the
    Paroscientific stale, x1 and x2 go out, x4 holds on the gyro, x3 rises open loop."""
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    s.valid = np.array([False, False, False, True])
    res = core.step(0.01, 0.01, s, stale_sensors=["sharps", "paro"])
    assert res.mode is Mode.SAFE and "x3: paro stale: ascending open loop" in res.reason
    assert list(res.enabled) == [False, False, False, True]
    assert res.safe[2] == "ascend (open loop)"
    psi = core.cfg.vehicle.model["x3"].psi
    assert res.tau[2] < psi[3] < 0  # more upward than the weight: it rises
    assert np.any(res.currents != 0.0)
    # at rest when it was lost: up to 0.1 m/s at 0.05 m/s^2, then the steady ascent's force
    steady = core.step(2.5, 0.01, s, stale_sensors=["sharps", "paro"]).tau[2]
    assert steady == pytest.approx(steady_force(psi, -0.1))
    assert (logging.WARNING, "x3 disabled: paro stale") in core.events


def test_an_open_loop_ascent_is_bounded_then_cancels_the_buoyancy(core):
    s = FakeState()  # at 2.0 m, at rest; safe depth = min_depth 0.5 m
    core.enable(["x3"], s, now=0.0)
    core.step(0.0, 0.0, s)
    s.valid = np.array([True, True, False, True])
    core.step(0.01, 0.01, s, stale_sensors=["paro"])
    psi = core.cfg.vehicle.model["x3"].psi
    # 2 s to 0.1 m/s (0.1 m risen), 1.3 m at 0.1 m/s, 2 s to rest (0.1 m): over at 17 s
    assert core.step(14.9, 0.01, s).tau[2] == pytest.approx(steady_force(psi, -0.1))
    res = core.step(17.1, 0.01, s)
    assert res.tau[2] == pytest.approx(psi[3]) and res.safe[2] == "neutral (open loop)"


def test_a_sinking_vehicle_that_loses_depth_is_braked_before_it_rises(core):
    s = FakeState(x_dot=np.array([0.0, 0.0, 0.1, 0.0]))  # sinking at 0.1 m/s
    core.enable(["x3"], s, now=0.0)
    core.step(0.0, 0.0, s)
    s.valid = np.array([True, True, False, True])
    tau = core.step(0.01, 0.01, s, stale_sensors=["paro"]).tau[2]
    psi = core.cfg.vehicle.model["x3"].psi
    # braked at 0.05 m/s^2 (m a = 80 N) against its weight and drag: 45 N beyond the ascent's
    assert tau < steady_force(psi, -0.1) - 40.0


def test_heave_back_from_open_loop_ascends_closed_loop_from_its_state(core):
    s = FakeState()
    core.enable(["x3"], s, now=0.0)
    s.valid = np.array([True, True, False, True])
    core.step(0.01, 0.01, s, stale_sensors=["paro"])
    s.valid = np.ones(4, dtype=bool)
    s.x = np.array([1.0, -2.0, 1.8, 0.3])
    res = core.step(0.02, 0.01, s)
    assert res.mode is Mode.SAFE and res.safe[2] == "ascend" and res.enabled[2]
    assert res.x_d[2] == pytest.approx(1.8)  # bumpless from where the vehicle is
    end = core.step(100.0, 0.01, s)
    assert end.x_d[2] == pytest.approx(0.5)  # and up to the safe depth, held there


def test_losing_the_state_of_the_only_enabled_dof_is_a_fault(core):
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    s.valid = np.array([False, True, True, True])
    res = core.step(0.01, 0.01, s, stale_sensors=["sharps"])
    assert res.mode is Mode.FAULT
    assert "no DOF left with a valid state" in res.reason and "x1: sharps stale" in res.reason
    assert np.all(res.currents == 0.0)


def test_a_suspect_sensor_is_named_in_the_reason(core):
    s = FakeState()
    core.enable(["x1", "x2", "x3"], s, now=0.0)
    s.valid = np.array([False, False, True, True])
    core.step(0.01, 0.01, s, suspect_sensors={"sharps": "7 fixes unreachable"})
    assert (logging.WARNING, "x1 disabled: sharps suspect (7 fixes unreachable)") in core.events


def test_no_force_step_when_the_approach_hands_over_to_the_sinusoid(core):
    s = FakeState(x=np.array([0.0, 0.0, 2.0, 0.0]))
    core.enable(["x1"], s, now=0.0)
    t1 = core.refs[0].switch_t
    # Hold the measured state on the reference, so tau is the feedforward alone.
    before = core.step(t1 - 1e-6, 0.0, s)
    after = core.step(t1 + 1e-6, 0.0, s)
    assert abs(after.tau[0] - before.tau[0]) < 0.05  # N; the m*a_d step was ~20 N before


def _core_with(jhurov_path, **envelope):
    cfg = load_config(jhurov_path)
    env = cfg.daemon.envelope.model_copy(update=envelope)
    cfg = cfg.model_copy(update={"daemon": cfg.daemon.model_copy(update={"envelope": env})})
    return ControlCore(cfg, Allocator(cfg.thrusters))


def _assert_fault(res, core, words):
    assert res.mode is Mode.FAULT and words in res.reason, res.reason
    assert np.all(res.currents == 0.0)
    assert (logging.WARNING, f"fault: {res.reason}") in core.events


def _assert_safe(res, core, words):
    assert res.mode is Mode.SAFE and words in res.reason, res.reason
    assert (logging.WARNING, f"safe: {res.reason}") in core.events


@pytest.mark.parametrize(
    ("offset", "velocity", "words", "i"),
    [
        ([0.0, 0.0, -1.2, 0.0], [0.0] * 4, "x3 tracking error 1.20 m > 1 m", 2),
        ([0.0, 0.0, 0.0, 1.1], [0.0] * 4, "x4 tracking error 1.10 rad > 1 rad", 3),
        ([0.0] * 4, [1.3, 0.0, 0.0, 0.0], "x1 velocity error 1.30 m/s > 1 m/s", 0),
    ],
)
def test_tracking_error_beyond_the_envelope_holds_station(jhurov_path, offset, velocity, words, i):
    core = _core_with(jhurov_path)
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    core.step(0.0, 0.0, s)
    s.x, s.v = s.x + np.array(offset), np.array(velocity)
    res = core.step(0.01, 0.01, s)
    _assert_safe(res, core, words + ": holding station")
    assert res.enabled.all() and res.safe == ("hold",) * 4
    nxt = core.step(0.02, 0.01, s)  # the DOF that failed holds from where the vehicle is
    assert nxt.x_d[i] == pytest.approx(s.x[i], abs=1e-3)
    assert nxt.mode is Mode.SAFE and np.any(nxt.currents != 0.0)


def test_a_dof_that_cannot_even_hold_is_taken_out(jhurov_path):
    core = _core_with(jhurov_path)
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    core.step(0.0, 0.0, s)
    s.x = s.x + np.array([0.0, 1.2, 0.0, 0.0])
    core.step(0.01, 0.01, s)  # x2 holds from here
    s.x = s.x + np.array([0.0, 1.2, 0.0, 0.0])  # and runs away again: it cannot be held
    res = core.step(0.02, 0.01, s)
    assert res.mode is Mode.SAFE and list(res.enabled) == [True, False, True, True]
    assert res.tau[1] == 0.0
    assert any("x2 disabled: cannot hold (x2 tracking error" in e for _, e in core.events)


def test_a_stop_action_is_the_old_zero_current_fault(jhurov_path):
    cfg = load_config(jhurov_path)
    fs = cfg.daemon.failsafe.model_copy(update={"tracking": "stop", "allow_sinking": True})
    cfg = cfg.model_copy(update={"daemon": cfg.daemon.model_copy(update={"failsafe": fs})})
    core = ControlCore(cfg, Allocator(cfg.thrusters))
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    core.step(0.0, 0.0, s)
    s.x = s.x + np.array([0.0, 0.0, -1.2, 0.0])
    _assert_fault(core.step(0.01, 0.01, s), core, "x3 tracking error 1.20 m > 1 m")


def test_a_disabled_dof_far_off_is_no_fault(jhurov_path):
    core = _core_with(jhurov_path)
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    s.x = s.x + np.array([0.0, 0.0, 5.0, 0.0])  # x3 is not controlled, and still in the band
    assert core.step(0.01, 0.01, s).mode is Mode.ACTIVE


def test_a_vehicle_below_the_band_with_heave_off_is_brought_back(jhurov_path):
    core = _core_with(jhurov_path, min_depth=0.5, max_depth=2.5)
    s = FakeState()  # at 2.0 m
    core.enable(["x1"], s, now=0.0)
    assert core.step(0.0, 0.0, s).mode is Mode.ACTIVE
    s.x = s.x + np.array([0.0, 0.0, 0.6, 0.0])  # x3 off: the heavy vehicle sank to 2.6 m
    res = core.step(0.01, 0.01, s)
    _assert_safe(res, core, "x3 at 2.60 m is outside the depth band [0.5, 2.5] m")
    assert "returning to 2.30 m" in res.reason
    assert res.enabled[2] and res.safe[2] == "return" and res.safe[0] == "hold"
    assert core.step(60.0, 0.01, s).x_d[2] == pytest.approx(2.3)  # 0.2 m inside the edge


def test_a_vehicle_on_a_returning_reference_outside_the_band_is_left_to_it(jhurov_path):
    core = _core_with(jhurov_path, min_depth=0.5, max_depth=2.5)
    s = FakeState(x=np.array([1.0, -2.0, 2.7, 0.3]))  # outside, and x3 off
    core.set_trajectory("x3", MoveSpec(kind="move", target=2.0, v_max=0.1, a_max=0.05), 0.0)
    core.enable(["x3"], s, now=0.0)  # the reference brings it back: accepted
    assert core.step(0.01, 0.01, s).mode is Mode.ACTIVE


def test_enable_outside_the_band_without_a_way_back_is_refused(jhurov_path):
    core = _core_with(jhurov_path, min_depth=0.5, max_depth=2.5)
    s = FakeState(x=np.array([1.0, -2.0, 2.7, 0.3]))
    core.set_trajectory("x3", HoldSpec(kind="hold"), 0.0)
    with pytest.raises(RuntimeError, match=r"cannot enable x3: the reference ends at 2.70 m"):
        core.enable(["x3"], s, now=0.0)  # a hold here would stay outside
    with pytest.raises(RuntimeError, match=r"x3 at 2.70 m is outside the depth band.*enable x3"):
        core.enable(["x1"], s, now=0.0)  # nothing would bring x3 back
    assert core.mode is Mode.OFF and not core.enabled.any()


def test_recovery_from_an_envelope_fault_by_reset_and_enable_with_a_reference_inside(jhurov_path):
    core = _core_with(jhurov_path, min_depth=0.5, max_depth=2.5)
    s = FakeState()
    core.enable(["x1", "x3"], s, now=0.0)
    core.step(0.0, 0.0, s)
    core.fault("e-stop: operator")  # thrust cut; the heavy vehicle sinks out of the band
    s.x = np.array([1.0, -2.0, 2.9, 0.3])
    core.reset()
    with pytest.raises(RuntimeError):
        core.enable(["x1", "x3"], s, now=1.0)
    core.set_trajectory("x3", MoveSpec(kind="move", target=2.0, v_max=0.1, a_max=0.05), 1.0)
    core.enable(["x1", "x3"], s, now=1.0)
    for t in (1.0, 1.01, 2.0):
        assert core.step(t, 0.01, s).mode is Mode.ACTIVE
    assert core.step(60.0, 0.01, s).x_d[2] == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("dof", "spec", "words"),
    [
        ("x3", MoveSpec(kind="move", target=10.4, v_max=0.1, a_max=0.05), "10.40 m, outside"),
        ("x3", HoldSpec(kind="hold", setpoint=0.2), "outside the depth band [0.5, 10] m"),
        ("x1", HoldSpec(kind="hold", setpoint=25.0), "outside the box's x1 range [-20, 20] m"),
        (
            "x3",
            SinusoidSpec(kind="sinusoid", amplitude=3.0, omega=1.0, offset=5.0),
            "more than 80% of the",
        ),
    ],
)
def test_a_reference_beyond_the_envelope_or_the_thrust_is_refused(jhurov_path, dof, spec, words):
    for enabled in (False, True):
        core = _core_with(jhurov_path)
        s = FakeState(x=np.array([1.0, -2.0, 5.0, 0.3]))
        if enabled:
            core.enable([dof], s, now=0.0)
        before = (core.cfg.trajectory.get(dof), core.refs[DOFS.index(dof)])
        with pytest.raises(ValueError, match=re.escape(words)):
            core.set_trajectory(dof, spec, 0.0)
        assert (core.cfg.trajectory.get(dof), core.refs[DOFS.index(dof)]) == before


def test_an_infeasible_sinusoid_without_offset_is_refused_at_the_enable(jhurov_path):
    core = _core_with(jhurov_path)
    core.set_trajectory("x1", SinusoidSpec(kind="sinusoid", amplitude=3.0, omega=1.0), 0.0)
    with pytest.raises(RuntimeError, match="the thrusters give in that direction"):
        core.enable(["x1"], FakeState(), now=0.0)


def test_a_safe_state_refuses_commands_until_reset_and_estop_still_stops(jhurov_path):
    core = _core_with(jhurov_path)
    s = FakeState()
    core.enable(["x1", "x3"], s, now=0.0)
    core.step(0.0, 0.0, s)
    s.x = s.x + np.array([1.2, 0.0, 0.0, 0.0])
    assert core.step(0.01, 0.01, s).mode is Mode.SAFE
    with pytest.raises(RuntimeError, match="in a safe state"):
        core.enable(["x2"], s, now=0.02)
    with pytest.raises(ValueError, match="in a safe state"):
        core.set_trajectory("x1", HoldSpec(kind="hold", setpoint=0.0), 0.02)
    core.reset()  # the operator takes the DOFs back where their references are
    res = core.step(0.03, 0.01, s)
    assert (
        res.mode is Mode.ACTIVE
        and res.safe == (None,) * 4
        and list(res.enabled[:3])
        == [
            True,
            False,
            True,
        ]
    )
    s.x = s.x + np.array([1.5, 0.0, 0.0, 0.0])
    assert core.step(0.04, 0.01, s).mode is Mode.SAFE
    core.fault("e-stop: operator")
    res = core.step(0.05, 0.01, s)
    assert res.mode is Mode.FAULT and np.all(res.currents == 0.0)


def test_sustained_saturation_holds_station(jhurov_path):
    core = _core_with(jhurov_path, max_saturated_s=2.0)
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    s.x = s.x - np.array([0.9, 0.0, 0.0, 0.0])  # 450 N asked of 200 N, for good
    t = 0.0
    while t < 2.0:
        res = core.step(t, 0.01, s)
        assert res.mode is Mode.ACTIVE and res.saturated[0]
        t += 0.01
    res = core.step(2.05, 0.01, s)
    _assert_safe(res, core, "x1 saturated for 2.0")
    assert core.step(2.06, 0.01, s).x_d[0] == pytest.approx(s.x[0], abs=1e-3)


def test_nan_in_an_estimate_is_a_fault_and_never_reaches_an_amplifier(jhurov_path):
    core = _core_with(jhurov_path)
    s = FakeState()
    core.enable(["x3"], s, now=0.0)
    core.controller.psi[2, 1] = np.nan  # however it got there
    _assert_fault(core.step(0.01, 0.01, s), core, "non-finite estimate in x3")


class BrokenAllocator(Allocator):
    def __init__(self, cfg, how):
        super().__init__(cfg)
        self.how = how

    def allocate(self, tau):
        if self.how == "raise":
            raise np.linalg.LinAlgError("singular")
        return self._zero  # what allocate gives when it cannot allocate (valid=False)


@pytest.mark.parametrize(
    ("how", "words"),
    [("raise", "allocation failed: LinAlgError('singular')"), ("invalid", "allocation refused")],
)
def test_infeasible_allocation_is_a_fault(jhurov_path, how, words):
    cfg = load_config(jhurov_path)
    core = ControlCore(cfg, BrokenAllocator(cfg.thrusters, how))
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    _assert_fault(core.step(0.01, 0.01, s), core, words)


def test_a_stall_is_reported_as_the_stall_even_when_the_amplifiers_dropped_out(core):
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    res = core.step(0.5, 0.5, s, amplifier_faults=["amplifier 1: heartbeat lost"], lateness=0.4)
    assert res.mode is Mode.FAULT and res.reason == "loop overrun: tick 400.0 ms late"


def test_every_failsafe_event_is_a_warning(core):
    s = FakeState()
    core.enable(["x1", "x3"], s, now=0.0)
    assert core.events == [(logging.INFO, "active: enabled x1,x3")]
    s.valid = np.array([False, True, True, True])
    core.step(0.01, 0.01, s, stale_sensors=["sharps"])
    core.step(0.02, 0.01, s, amplifier_faults=["amplifier 4: heartbeat lost"])
    assert core.events[1:] == [
        (logging.WARNING, "x1 disabled: sharps stale"),
        (logging.WARNING, "fault: amplifier 4: heartbeat lost"),
    ]


def test_a_doubted_thruster_takes_its_dofs_out_with_the_reason(core):
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    why = "thruster lateral pushes the wrong way (motion shows -0.90 of its thrust, z = -6.0)"
    res = core.step(0.01, 0.01, s, dof_faults={"x2": why, "x4": why})
    assert res.mode is Mode.ACTIVE  # the others go on, as with a stale sensor
    assert res.enabled.tolist() == [True, False, True, False]
    assert res.tau[1] == 0.0 and res.tau[3] == 0.0 and res.tau[2] != 0.0
    warnings = [line for level, line in core.events if level == logging.WARNING]
    assert f"x2 disabled: {why}" in warnings and f"x4 disabled: {why}" in warnings
    assert core.dof_faults == {"x2": why, "x4": why}
    with pytest.raises(RuntimeError, match="x2: thruster lateral"):  # until the verdict clears
        core.enable(["x2"], s, now=0.02)
    core.step(0.02, 0.01, s)  # the daemon's reset cleared it: no dof_faults any more
    core.enable(["x2", "x4"], s, now=0.03)
    assert core.enabled.all()


def test_doubting_every_enabled_dof_is_a_fault(core):
    s = FakeState()
    core.enable(["x2"], s, now=0.0)
    res = core.step(0.01, 0.01, s, dof_faults={"x2": "thruster lateral pushes the wrong way"})
    assert res.mode is Mode.FAULT and "x2: thruster lateral" in res.reason
    assert np.all(res.currents == 0.0)


def test_a_sinking_vehicle_is_turned_back_before_it_leaves_the_band_and_the_return_is_flown(
    jhurov_path,
):
    core = _core_with(jhurov_path, min_depth=0.5, max_depth=2.5)
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    # heave off, sinking at its terminal 0.13 m/s: 2.45 m now, but 0.17 m to stop at 0.05 m/s^2
    s.x, s.x_dot = np.array([1.0, -2.0, 2.45, 0.3]), np.array([0.0, 0.0, 0.13, 0.0])
    res = core.step(0.01, 0.01, s)
    _assert_safe(res, core, "x3 at 2.45 m (stopping at 2.62 m) is outside the depth band")
    first = core.refs[2]
    for k in range(2, 100):  # the vehicle goes on sinking a while: the return is not rebuilt
        s.x = s.x + np.array([0.0, 0.0, 0.0013, 0.0])
        core.step(0.01 * k, 0.01, s)
    assert core.refs[2] is first
    assert sum("outside the depth band" in e for _, e in core.events) == 1
    assert core.step(60.0, 0.01, s).x_d[2] == pytest.approx(2.3)


def test_suspect_sensor_is_named_as_the_cause(core):
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    s.valid = np.array([False, False, True, True])
    why = "x1: 5 fixes in a row unreachable, +0.8 m off the track"
    res = core.step(0.01, 0.01, s, suspect_sensors={"sharps": why})
    assert list(res.enabled) == [False, False, True, True]
    assert (logging.WARNING, f"x1 disabled: sharps suspect ({why})") in core.events
    assert not any("stale" in e for _, e in core.events)
