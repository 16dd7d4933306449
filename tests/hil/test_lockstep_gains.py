"""The finding re-run on the lock-step bench: the largest gains the interface now allows in
each DOF hold station on the Table VI vehicle without going bang-bang (before: 1e5 / 1e5 were
allowed in surge, the aft thrusters sat at ±10 A on 64 % of ticks and the saturation failsafe
faulted)."""

import numpy as np
import pytest
from rovd.hil.config import load_hil_config
from rovd.hil.lockstep import LockstepRun

from rovd import DOFS
from rovd.config import RovdConfig, deep_merge, load_config
from rovd.control import gain_region


def station_keeping(dof, which):
    bench, vehicle_path = load_hil_config("config/hil.toml")
    over = {"trajectory": {d: {"kind": "hold"} for d in DOFS}}
    base = RovdConfig.model_validate(deep_merge(load_config(vehicle_path).model_dump(), over))
    lim = gain_region.config_limits(base, dof)
    gains = {which: 0.99 * lim[f"{which}_max"]}
    vehicle = RovdConfig.model_validate(
        deep_merge(base.model_dump(), {"control": {"dof": {dof: gains}}})
    )
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    d = run.daemon
    sat, mode, depth = [], [], []
    h = run.clock.period / run.substeps
    t_bench = 0.0
    for _ in range(round(40.0 / run.clock.period)):
        res = d.step(run.clock.advance())
        sat.append(bool(res.saturated[DOFS.index(dof)]))
        mode.append(res.mode.value)
        depth.append(float(run.plant.eta[2]))
        t_bench = run.advance_bench(np.asarray(run.backend.applied), t_bench, h)
    on = np.array(mode) == "active"
    return gains, np.array(sat)[on], on, np.array(depth)


@pytest.mark.parametrize("which", ["kp", "kd"])
@pytest.mark.parametrize("dof", DOFS)
def test_largest_allowed_gains_do_not_go_bang_bang(dof, which):
    gains, sat, on, depth = station_keeping(dof, which)
    assert on[-1] and on.mean() > 0.9  # never faulted
    assert sat.mean() < 0.03, (gains, sat.mean())
    assert abs(depth[-1] - depth[0]) < 0.05  # no sinking


def test_gains_accepted_by_warn_are_logged_at_start(caplog):
    """Table XI's set D, outside the region, runs in the gains experiment with a WARNING."""
    from rovd.hil.experiments import specs
    from rovd.hil.experiments.runner import vehicle_for

    bench, vehicle_path = load_hil_config("config/hil.toml")
    case = next(c for c in specs.cases("gains") if c.case == "D" and c.controller == "PD")
    vehicle = vehicle_for(case, load_config(vehicle_path))
    with caplog.at_level("WARNING", logger="rovd"):
        LockstepRun(vehicle, bench)
    lines = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("control.dof.x1" in ln and "estimator_loop" in ln for ln in lines), lines
