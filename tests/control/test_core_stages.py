"""ControlCore as a composition: the three timed stages are ``step``, and a checkpoint holds
every part's state."""

from dataclasses import dataclass, field

import numpy as np
import pytest

from rovd import DOFS
from rovd.config import load_config
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore, Mode


@dataclass
class FakeState:
    x: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 2.0, 0.0]))
    v: np.ndarray = field(default_factory=lambda: np.zeros(4))
    valid: np.ndarray = field(default_factory=lambda: np.ones(4, dtype=bool))
    x_dot: np.ndarray = field(default_factory=lambda: np.zeros(4))


@pytest.fixture
def cfg(jhurov_path):
    return load_config(jhurov_path)


def test_the_three_stages_are_the_tick(cfg):
    whole, staged = (ControlCore(cfg, Allocator(cfg.thrusters)) for _ in range(2))
    s = FakeState()
    for core in (whole, staged):
        core.enable(DOFS, s, 0.0)
    for k in range(1, 160):
        now = 0.01 * k
        # The vehicle wanders off its references (the laws and the adaptation act), then a
        # non-finite state: the fault path too.
        s.x = np.array([0.05 * np.sin(now), -0.03 * now, 2.0 + 0.02 * np.cos(now), 0.01 * now])
        s.v = np.array([0.05 * np.cos(now), -0.03, -0.02 * np.sin(now), 0.01])
        if k == 150:
            s.x[1] = np.nan
        a = whole.step(now, 0.01, s)
        frame = staged.step_references(now, 0.01, s)
        staged.step_control(frame)
        b = staged.step_allocation(frame)
        assert a.mode is b.mode and a.reason == b.reason
        for name in ("currents", "tau", "x_d", "v_d", "dx_body", "psi", "saturated", "enabled"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), (k, name)
    assert whole.mode is Mode.FAULT
    assert whole.events == staged.events


def _view(core: ControlCore) -> dict:
    """Everything a failsafe changes, part by part."""
    return {
        "mode": (core.mode, core.reason),
        "enabled": core.enabled.tolist(),
        "refs": [id(r) for r in core.refs],
        "safe": list(core.safe),
        "open_loop": list(core.supervisor.actions.open_loop),
        "saturated_since": core.saturation.since.tolist(),
        "psi": core.controller.psi.tolist(),
        "events": list(core.events),
    }


def test_restore_undoes_a_safe_state_in_every_part(cfg):
    core = ControlCore(cfg, Allocator(cfg.thrusters))
    s = FakeState()
    core.enable(DOFS, s, 0.0)
    core.step(0.01, 0.01, s)
    before, cp = _view(core), core.checkpoint()
    s.valid = np.array([True, True, False, True])  # depth lost: the open-loop ascent
    res = core.step(0.02, 0.01, s)
    assert res.mode is Mode.SAFE and core.supervisor.actions.open_loop[2] is not None
    core.restore(cp)
    assert _view(core) == before
