"""ControlCore: modes, failsafes and bumpless enable, with a real allocator and fake states."""

from dataclasses import dataclass, field

import numpy as np
import pytest

from rovd.allocation import Allocator
from rovd.config import load_config
from rovd.loop import ControlCore, Mode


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
    assert any("x1 disabled: sharps stale" in e for e in core.events)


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


def test_saturation_freezes_adaptation_next_tick(jhurov_path):
    cfg = load_config(jhurov_path)
    cfg = cfg.model_copy(
        update={
            "control": cfg.control.model_copy(
                update={
                    "dof": {
                        d: c.model_copy(update={"controller": "ANL"})
                        for d, c in cfg.control.dof.items()
                    }
                }
            )
        }
    )
    core = ControlCore(cfg, Allocator(cfg.thrusters))
    s = FakeState()
    core.enable(["x1", "x2", "x3", "x4"], s, now=0.0)
    s.x = s.x + np.array([5.0, 0, 0, 0])  # 5 m off in surge: kp*5 = 2500 N, far past 200 N
    r1 = core.step(0.01, 0.01, s)
    assert r1.saturated[0]
    psi_before = core.controller.psi[0].copy()
    core.step(0.02, 0.01, s)
    np.testing.assert_array_equal(core.controller.psi[0], psi_before)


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
