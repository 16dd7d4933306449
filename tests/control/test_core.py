"""ControlCore: modes, failsafes and bumpless enable, with a real allocator and fake states."""

import logging
from dataclasses import dataclass, field

import numpy as np
import pytest

from rovd.config import HoldSpec, load_config
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore, Mode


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
        ({"stale_sensors": ["sharps", "paro"]}, "all position sensors stale"),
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


def test_losing_the_state_of_every_enabled_dof_is_a_fault(core):
    s = FakeState()
    core.enable(["x1", "x3"], s, now=0.0)
    s.valid = np.array([False, True, False, True])
    res = core.step(0.01, 0.01, s, stale_sensors=["sharps"])
    assert res.mode is Mode.FAULT
    assert "no DOF left with a valid state" in res.reason and "x1: sharps stale" in res.reason
    assert np.all(res.currents == 0.0)


def test_no_force_step_when_the_approach_hands_over_to_the_sinusoid(core):
    s = FakeState(x=np.zeros(4))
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


@pytest.mark.parametrize(
    ("offset", "velocity", "words"),
    [
        ([0.0, 0.0, -1.2, 0.0], [0.0] * 4, "x3 tracking error 1.20 m > 1 m"),
        ([0.0, 0.0, 0.0, 1.1], [0.0] * 4, "x4 tracking error 1.10 rad > 1 rad"),
        ([0.0] * 4, [1.3, 0.0, 0.0, 0.0], "x1 velocity error 1.30 m/s > 1 m/s"),
    ],
)
def test_tracking_error_beyond_the_envelope_is_a_fault(jhurov_path, offset, velocity, words):
    core = _core_with(jhurov_path)
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    core.step(0.0, 0.0, s)
    s.x, s.v = s.x + np.array(offset), np.array(velocity)
    _assert_fault(core.step(0.01, 0.01, s), core, words)


def test_a_disabled_dof_far_off_is_no_fault(jhurov_path):
    core = _core_with(jhurov_path)
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    s.x = s.x + np.array([0.0, 0.0, 5.0, 0.0])  # x3 is not controlled
    assert core.step(0.01, 0.01, s).mode is Mode.ACTIVE


def test_depth_outside_the_band_is_a_fault(jhurov_path):
    core = _core_with(jhurov_path, min_depth=0.5, max_depth=2.5)
    s = FakeState()  # at 2.0 m
    core.enable(["x1"], s, now=0.0)
    assert core.step(0.0, 0.0, s).mode is Mode.ACTIVE
    s.x = s.x + np.array([0.0, 0.0, 0.6, 0.0])
    _assert_fault(core.step(0.01, 0.01, s), core, "depth 2.60 m below the band's limit 2.5 m")
    core.reset()
    s.x = np.array([1.0, -2.0, 0.3, 0.3])
    core.enable(["x1"], s, now=1.0)
    _assert_fault(core.step(1.0, 0.01, s), core, "depth 0.30 m above the band's limit 0.5 m")


def test_sustained_saturation_is_a_fault(jhurov_path):
    core = _core_with(jhurov_path, max_saturated_s=2.0)
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    s.x = s.x - np.array([0.9, 0.0, 0.0, 0.0])  # 450 N asked of 200 N, for good
    t = 0.0
    while t < 2.0:
        res = core.step(t, 0.01, s)
        assert res.mode is Mode.ACTIVE and res.saturated[0]
        t += 0.01
    _assert_fault(core.step(2.05, 0.01, s), core, "x1 saturated for 2.0")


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


def test_suspect_sensor_is_named_as_the_cause(core):
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    s.valid = np.array([False, False, True, True])
    why = "x1: 5 fixes in a row unreachable, +0.8 m off the track"
    res = core.step(0.01, 0.01, s, suspect_sensors={"sharps": why})
    assert list(res.enabled) == [False, False, True, True]
    assert (logging.WARNING, f"x1 disabled: sharps suspect ({why})") in core.events
    assert not any("stale" in e for _, e in core.events)
