"""ControlCore's public operations: validated, all or nothing, the gain ramp owned by the core."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rovd import DOFS
from rovd.config import SinusoidSpec, load_config
from rovd.control.allocation import Allocator
from rovd.control.commands import GainRamp
from rovd.control.controllers import Law
from rovd.control.core import ControlCore, GainsOutsideRegion, Mode


def still(x: tuple[float, ...] = (-0.2, 0.0, 2.0, 0.0)) -> SimpleNamespace:
    """A vehicle at rest at ``x`` with every state valid."""
    z = np.zeros(4)
    return SimpleNamespace(x=np.array(x), v=z, valid=np.ones(4, dtype=bool), x_dot=z)


@pytest.fixture
def core(jhurov_path):
    cfg = load_config(jhurov_path)
    far = cfg.daemon.envelope.model_copy(
        update={"max_position_error": (1e3,) * 4, "max_saturated_s": None}
    )
    cfg = cfg.model_copy(update={"daemon": cfg.daemon.model_copy(update={"envelope": far})})
    return ControlCore(cfg, Allocator(cfg.thrusters))


def view(core: ControlCore) -> dict:
    return {
        "settings": [core.settings(d) for d in DOFS],
        "cfg": core.cfg.model_dump(mode="json"),
        "mode": core.mode,
        "enabled": core.enabled.tolist(),
        "refs": [id(r) for r in core.refs],
    }


@pytest.mark.parametrize(
    "bad",
    [
        {},
        {"kp": 0.0},
        {"kd": -1.0},
        {"kp": float("nan")},
        {"gamma": [1.0, -1.0, 0.0, 0.0]},
        {"gamma": [1.0, 1.0]},
        {"eps": -0.1},
        {"kp": 900.0, "eps": float("inf")},  # a good kp does not go in with a bad eps
        {"kp": 900.0, "ramp_s": -1.0},
    ],
)
def test_bad_gains_are_refused_and_change_nothing(core, bad):
    core.enable(["x1"], still(), 0.0)
    before = view(core)
    with pytest.raises(ValueError):
        core.set_gains("x1", **bad)
    assert view(core) == before


def test_the_core_ramps_kp_in_its_own_step(core):
    st = still()
    core.set_trajectory("x1", SinusoidSpec(kind="sinusoid", amplitude=0.0, omega=1.0), 0.0)
    core.enable(["x1"], still((0.0, 0.0, 2.0, 0.0)), 0.0)  # reference at 0, 0.2 m short
    kp0 = core.settings("x1").kp
    taus = [core.step(t, 0.01, st).tau[0] for t in np.arange(0.01, 1.0, 0.01)]
    core.set_gains("x1", kp=kp0 - 250.0, ramp_s=1.0)  # to Table XI's set A (inside the region)
    assert core.settings("x1").ramping and core.settings("x1").kp == kp0  # not yet
    assert core.cfg.control.dof["x1"].kp == kp0 - 250.0  # what ``config`` reports
    taus += [core.step(t, 0.01, st).tau[0] for t in np.arange(1.0, 3.0, 0.01)]
    steps = np.abs(np.diff(taus))
    assert steps.max() < 0.02 * 250.0 * 0.2  # an instant change would take 50 N at once
    assert taus[-1] == pytest.approx(taus[0] - 250.0 * 0.2, rel=1e-6)
    assert core.settings("x1").kp == kp0 - 250.0 and not core.settings("x1").ramping


def test_gains_of_a_disabled_dof_apply_at_once(core):
    core.set_gains("x2", kp=123.0, kd=45.0, gamma=[1.0, 2.0, 3.0, 4.0], eps=0.5, ramp_s=5.0)
    g = core.settings("x2")
    assert (g.kp, g.kd, g.gamma, g.eps, g.ramping) == (123.0, 45.0, [1, 2, 3, 4], 0.5, False)
    c = core.cfg.control.dof["x2"]
    assert (c.kp, c.kd, c.gamma, c.eps) == (123.0, 45.0, (1.0, 2.0, 3.0, 4.0), 0.5)


def test_set_law_validates_and_reports(core):
    before = view(core)
    with pytest.raises(ValueError):
        core.set_law("x1", 17)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        core.set_law("x9", Law.PD)
    assert view(core) == before
    core.set_law("x1", Law.EANL)
    assert core.settings("x1").law is Law.EANL and core.settings("x1").adaptive
    assert core.cfg.control.dof["x1"].controller == "EANL"


def test_checkpoint_restore_undoes_every_operation(core):
    st = still()
    core.enable(["x1", "x3"], st, 0.0)
    core.step(0.01, 0.01, st)
    cp = core.checkpoint()
    before, events = view(core), list(core.events)
    psi_before = core.controller.psi.copy()
    core.set_law("x1", Law.ANL)
    core.set_gains("x3", kp=1000.0, ramp_s=1.0)
    core.set_trajectory("x3", SinusoidSpec(kind="sinusoid", amplitude=0.1, omega=0.5), 0.02)
    core.set_psi("x1", [100.0, 10.0, 0.0, 0.0])
    core.disable(["x1"])
    core.fault("test")
    core.restore(cp)
    assert view(core) == before and core.events == events
    np.testing.assert_array_equal(core.controller.psi, psi_before)
    assert core.mode is Mode.ACTIVE
    # the checkpoint is not aliased: it restores the same state again after more changes
    core.step(0.02, 0.01, st)
    core.set_gains("x3", kp=1000.0)
    core.restore(cp)
    assert view(core) == before


def test_a_ramp_between_the_smallest_gains_never_reaches_zero():
    """Half of the smallest float rounds to 0: (1 - a) kp + a kp at a = 0.5 was kp = 0. (The
    ramp itself: the stability region now refuses such a kp, test_a_kp_without_restoring_force.)"""
    ramp = GainRamp(0.0, 1.0, 5e-324, 5e-324, 100.0, 80.0)
    for t in (0.0, 0.5, 1.0):
        assert ramp.at(t)[0] == 5e-324


def test_a_kp_without_restoring_force_is_refused(core):
    """kp so small that kp T²/m is 0: Jury's P(1) = a > 0 fails (a pole at z = 1)."""
    with pytest.raises(GainsOutsideRegion) as e:
        core.set_gains("x4", kp=5e-324)
    assert e.value.bound.name == "loop_rate"
    assert core.settings("x4").kp == 250.0
