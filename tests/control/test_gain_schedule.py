"""Degraded gains (rovd.control.gain_schedule): a DOF the estimator reports degraded ramps to
its degraded set and back when it is not, τ continuous; the sets are checked in the degraded
mode's loop, refused with the field and the file named when outside it."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import pytest

from rovd import DOFS
from rovd.config import load_config
from rovd.config.base import ConfigError
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore
from rovd.control.gain_region import degraded_gains_problem, require_inside
from rovd.control.stability import dof_loop, loop_radius

VEHICLE = "config/bluerov2-heavy.toml"
WHY = "dvl: no bottom lock, position from USBL fixes alone"


@dataclass
class State:
    x: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 5.0, 0.0]))
    v: np.ndarray = field(default_factory=lambda: np.zeros(4))
    valid: np.ndarray = field(default_factory=lambda: np.ones(4, dtype=bool))
    x_dot: np.ndarray = field(default_factory=lambda: np.zeros(4))
    degraded: dict[str, str] = field(default_factory=dict)


@pytest.fixture(scope="module")
def cfg():
    return load_config(VEHICLE)


def _gains(core: ControlCore, dof: str) -> tuple[float, float]:
    s = core.settings(dof)
    return s.kp, s.kd


def test_the_vehicle_s_degraded_gains_fly_the_usbl_only_loop_its_normal_ones_cannot(cfg):
    for dof in ("x1", "x2"):
        c = cfg.control.dof[dof]
        over = {"estimation": {"kalman": {dof: {"fix_rate_hz": 1.0, "meas_sigma": 0.1}}}}
        loop = dof_loop(cfg.merged(over, "USBL alone"), dof)
        assert loop_radius(loop, c.kp, c.kd) > 1.2  # the normal gains ring on 1 Hz fixes
        assert loop_radius(loop, c.degraded.kp, c.degraded.kd) < 0.95  # these do not
        assert degraded_gains_problem(cfg, dof) is None
    require_inside(cfg)


def _fly(cfg, core: ControlCore, degrade: bool = True, check=None) -> np.ndarray:
    """Hold with a small wandering error for 15 s, x1, x2 degraded from 2 s to 8 s; τ per tick."""
    s = State()
    core.enable(DOFS, s, 0.0)
    taus = []
    for k in range(1, 1500):
        now = 0.01 * k
        s.x = np.array([0.3 * np.sin(0.7 * now), -0.2, 5.0, 0.0])  # a hold error
        s.v = np.array([0.21 * np.cos(0.7 * now), 0.0, 0.0, 0.0])
        s.degraded = {"x1": WHY, "x2": WHY} if degrade and 2.0 <= now < 8.0 else {}
        taus.append(core.step(now, 0.01, s).tau[:2].copy())
        if check is not None:
            check(now)
    return np.array(taus)


def test_degraded_ramps_down_and_back_with_tau_continuous(cfg):
    core = ControlCore(cfg, Allocator(cfg.thrusters))
    normal = {d: _gains(core, d) for d in ("x1", "x2")}
    ramp = cfg.control.dof["x1"].degraded.ramp_s
    kps = []

    def check(now: float) -> None:
        kps.append(_gains(core, "x1")[0])
        if now == pytest.approx(2.0 + ramp / 2):
            assert core.settings("x1").ramping and core.settings("x1").gain_set == "degraded"
            assert cfg.control.dof["x1"].degraded.kp < kps[-1] < normal["x1"][0]
        if now == pytest.approx(7.9):  # the degraded set, reached
            for d in ("x1", "x2"):
                g = cfg.control.dof[d].degraded
                assert _gains(core, d) == pytest.approx((g.kp, g.kd))
                assert not core.settings(d).ramping

    taus = _fly(cfg, core, check=check)
    for d in ("x1", "x2"):  # back, once the ramp is over
        assert _gains(core, d) == pytest.approx(normal[d])
        assert core.settings(d).gain_set == "normal"
    assert _gains(core, "x3") == (cfg.control.dof["x3"].kp, cfg.control.dof["x3"].kd)
    steps = np.abs(np.diff(taus, axis=0)).max()
    steady = np.abs(np.diff(_fly(cfg, ControlCore(cfg, Allocator(cfg.thrusters)), False), axis=0))
    at_once = cfg.merged(
        {"control": {"dof": {d: {"degraded": {"ramp_s": 0.0}} for d in ("x1", "x2")}}}, "at once"
    )
    jump = np.abs(np.diff(_fly(at_once, ControlCore(at_once, Allocator(at_once.thrusters))), 0))
    assert jump.max() > 5 * steady.max()  # switched at once, the gains' change is a jump
    # ramped: the hold's own steps plus the ramp's share per tick of the gains' change
    c, g = cfg.control.dof["x1"], cfg.control.dof["x1"].degraded
    share = ((c.kp - g.kp) * 0.3 + (c.kd - g.kd) * 0.21) / (ramp * cfg.control.rate_hz)
    assert steps <= steady.max() + 1.1 * share < 0.2 * jump.max()
    assert np.abs(np.diff(kps)).max() < normal["x1"][0] / (ramp * 100) * 1.01  # linear ramp
    lines = [(lvl, line) for lvl, line in core.events if "gains" in line]
    assert [lvl for lvl, _ in lines] == [logging.WARNING] * 2 + [logging.INFO] * 2
    assert f"x1: degraded gains kp {g.kp:g}, kd {g.kd:g}" in lines[0][1] and WHY in lines[0][1]
    # the config keeps the operator's gains: what the schedule flies is not a change of them
    assert core.cfg.control.dof["x1"].kp == normal["x1"][0]


def test_without_degraded_gains_a_degraded_dof_keeps_its_gains(cfg):
    bare = cfg.merged(
        {"control": {"dof": {d: {"degraded": None} for d in ("x1", "x2")}}}, "no degraded"
    )
    assert bare.control.dof["x1"].degraded is None
    core = ControlCore(bare, Allocator(bare.thrusters))
    s = State(degraded={"x1": WHY, "x2": WHY})
    core.enable(DOFS, s, 0.0)
    for k in range(1, 300):
        core.step(0.01 * k, 0.01, s)
    assert _gains(core, "x1") == (bare.control.dof["x1"].kp, bare.control.dof["x1"].kd)
    assert core.settings("x1").gain_set == "normal"
    assert not [line for _, line in core.events if "gains" in line]


def test_degraded_gains_outside_their_loop_are_refused_naming_the_field(cfg):
    bad = cfg.merged({"control": {"dof": {"x2": {"degraded": {"kp": 24.0, "kd": 9.0}}}}}, "ringing")
    assert degraded_gains_problem(bad, "x2")[0] == "degraded mode"
    with pytest.raises(ConfigError) as e:
        ControlCore(bad, Allocator(bad.thrusters))
    msg = str(e.value)
    assert "control.dof.x2.degraded" in msg and "bluerov2-heavy.toml" in msg
    assert "1 Hz" in msg  # the loop it was judged in
    # judged at the rate given: the same gains on 5 Hz fixes are inside
    fast = bad.merged(
        {"control": {"dof": {"x2": {"degraded": {"fix_rate_hz": 5.0, "meas_sigma": 0.01}}}}},
        "5 Hz",
    )
    assert degraded_gains_problem(fast, "x2") is None
