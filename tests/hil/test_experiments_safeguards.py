"""rovd's safeguards on and off (``rov-hil experiment safeguards``): the switches act in the
core, each case runs with what it names, and the comparison runs end to end in a short form."""

import json

import numpy as np
import pytest
from rovd.hil.cli import main as hil_main
from rovd.hil.experiments import specs
from rovd.hil.experiments.runner import load, run_case, vehicle_for

from rovd.config import deep_merge, load_config
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore, Mode

from ..control.test_core import FakeState


def _core(jhurov_path, **dof_x1):
    cfg = load_config(jhurov_path)
    x1 = {"controller": "ANL", "gamma": [5000.0, 1.0e5, 0.0, 0.01]} | dof_x1
    cfg = type(cfg).model_validate(deep_merge(cfg.model_dump(), {"control": {"dof": {"x1": x1}}}))
    return ControlCore(cfg, Allocator(cfg.thrusters))


def _saturate(core):
    s = FakeState()
    core.enable(["x1"], s, now=0.0)
    core.step(0.0, 0.0, s)
    psi0 = core.controller.psi[0].copy()
    s.x = s.x - np.array([0.9, 0, 0, 0])  # kp 0.9 m = 450 N, past the 200 N of surge
    s.v = np.array([-0.05, 0.0, 0.0, 0.0])
    r = core.step(0.01, 0.01, s)
    assert r.saturated[0]
    return psi0, s


def test_freeze_on_saturation_off_lets_the_saturated_tick_adapt(jhurov_path):
    on = _core(jhurov_path)
    psi0, _ = _saturate(on)
    np.testing.assert_array_equal(on.controller.psi[0], psi0)  # the default: held
    off = _core(jhurov_path, freeze_on_saturation=False)
    psi0, s = _saturate(off)
    assert not np.array_equal(off.controller.psi[0], psi0)  # adapted on the saturated tick
    after = off.controller.psi[0].copy()
    s.x = s.x + np.array([0.8, 0, 0, 0])
    off.step(0.02, 0.01, s)  # no hold after it either
    assert not np.array_equal(off.controller.psi[0], after)


def test_bumpless_enable_off_steps_onto_the_sinusoid(jhurov_path):
    core = _core(jhurov_path, controller="NL", bumpless_enable=False)
    s = FakeState()
    core.enable(["x1"], s, now=10.0)
    r = core.step(10.0, 0.0, s)
    assert r.mode is Mode.ACTIVE and r.tracking[0]  # on the sinusoid at once
    a = core.cfg.trajectory["x1"].amplitude
    assert r.x_d[0] == pytest.approx(s.x[0] + a)  # a step of the amplitude
    bumpless = _core(jhurov_path, controller="NL")
    bumpless.enable(["x1"], s, now=10.0)
    r2 = bumpless.step(10.0, 0.0, s)
    assert r2.x_d[0] == pytest.approx(s.x[0]) and not r2.tracking[0]
    assert abs(r.tau[0]) > 100 * abs(r2.tau[0])


def test_cases_reach_the_vehicle_config():
    _, base = load("config/hil.toml")
    by = {(c.case, c.label): c for c in specs.safeguards()}
    v = vehicle_for(by["x3-sat", "ANL both off"], base)
    assert v.control.dof["x3"].freeze_on_saturation is False
    lo, hi = v.psi_bounds("x3")
    assert max(hi) >= 1e12 and min(lo) <= -1e12  # no projection
    assert v.control.dof["x1"].freeze_on_saturation is True  # only the case's DOF
    v = vehicle_for(by["x3-sat", "AEL hold off"], base)
    assert v.control.dof["x3"].adapt_hold_s == 0.0 and v.control.dof["x3"].freeze_on_saturation
    v = vehicle_for(by["enable-x1", "NL step"], base)
    assert v.control.dof["x1"].bumpless_enable is False
    d = vehicle_for(by["x3-sat", "ANL"], base)
    assert d.control.dof["x3"].freeze_on_saturation and d.control.dof["x3"].bumpless_enable
    assert d.psi_bounds("x3") == base.psi_bounds("x3")
    # Each switch is measured against the same case with every safeguard on.
    for (case, label), c in by.items():
        if label.endswith(("off", "step")):
            ref = by[case, label.split()[0]]
            assert (c.freeze, c.adapt_hold_s, c.project, c.bumpless) != (True, None, True, True)
            assert (c.controller, c.amplitude, c.kp, c.gamma) == (
                ref.controller,
                ref.amplitude,
                ref.kp,
                ref.gamma,
            )


def test_a_step_enable_kicks_the_thrusters_a_bumpless_one_does_not():
    by = {(c.case, c.label): c for c in specs.safeguards()}
    step = run_case(by["enable-x1", "NL step"], duration=1.0).row
    smooth = run_case(by["enable-x1", "NL"], duration=1.0).row
    assert step["max_tau_step"] > 5 * smooth["max_tau_step"]
    assert step["saturated_s"] > 0.0 == smooth["saturated_s"]


def test_safeguards_experiment_short(tmp_path, capsys):
    code = hil_main(
        ["experiment", "safeguards", "--duration", "1", "--json", "--out", str(tmp_path)]
    )
    assert code == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == len(specs.safeguards())
    for r in rows:
        for k, t in {"experiment": str, "case": str, "controller": str, "dof": str}.items():
            assert isinstance(r[k], t)
        assert r["experiment"] == "safeguards" and isinstance(r["stable"], bool)
        assert set(r["safeguards"]) == {
            "freeze_on_saturation",
            "adapt_hold_s",
            "projection",
            "bumpless_enable",
        }
        for k in ("peak_tau", "max_tau_step", "saturated_s"):
            assert isinstance(r[k], float) and np.isfinite(r[k]) and r[k] >= 0
        if r["stable"]:
            for k in ("x_err", "v_err", "x_err_truth", "v_err_truth"):
                assert isinstance(r[k], float) and np.isfinite(r[k])
        else:
            assert r["x_err"] is None and r["reason"]
    combos = {tuple(r["safeguards"].values()) for r in rows}
    assert combos == {
        (True, None, True, True),
        (False, None, True, True),
        (True, 0.0, True, True),
        (True, None, False, True),
        (False, None, False, True),
        (True, None, True, False),
    }
    pngs = {p.name for p in (tmp_path / "safeguards").glob("*.png")}
    assert "safeguards_enable_tau.png" in pngs and "safeguards_x3_saturation.png" in pngs
