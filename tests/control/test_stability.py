"""The gains' stability region (rovd.control.stability): refused where it should be, and right.

The region's estimator-loop bound is a spectral radius computed from a matrix; the checks here
hold it against a time simulation that uses the daemon's own Kalman filter (``KalmanVelocity``)
and the model plant of eq. (3), so the bound is not an arbitrary number.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rovd.config import ConfigError, load_config
from rovd.control import gain_region, stability
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore, GainsOutsideRegion
from rovd.estimation.butterworth import DepthFilter
from rovd.estimation.velocity import KalmanVelocity

from ..ops.conftest import FakeDaemon, FakeState, make_cfg
from ..ops.test_command import req


@pytest.fixture(scope="module")
def jhurov():
    from pathlib import Path

    return load_config(Path(__file__).parents[2] / "config" / "jhurov.toml")


def simulate(
    loop, kf_settings, kp, kd, x0=0.05, seconds=60.0, drag=True, clip=True, noise=None, forces=None
):
    """The DOF holding station at 0 from ``x0``: the model plant (Table III, quadratic drag
    unless ``drag`` is False) under τ = −kp x̂ − kd v̂ clipped to the thrust (``clip``), held
    a tick and applied one tick late, x̂, v̂ from the daemon's own filter fed noise-free fixes
    at the DOF's fix rate (``kf_settings`` from ``dof``) and extrapolated to each tick (x3:
    the daemon's depth filter, advanced by the velocity); ``noise`` (a numpy Generator) adds
    the fixes' σ (``loop.meas_sigma``); ``forces``, a list, gets the force of every tick.
    Returns |x| per tick."""
    t_tick = loop.period
    n_fix = loop.ticks_per_fix
    q, sigma, depth = kf_settings
    kf = KalmanVelocity(q, sigma, gate_sigma=1e6)  # the gate is not in the linear loop
    bw = None if depth is None else DepthFilter(*depth, max_gap_s=1e9)
    t_fix = 0.0
    x, v, u_now, u_next = x0, 0.0, 0.0, 0.0
    sub = 2
    h = t_tick / sub
    out = []
    for k in range(round(seconds / t_tick)):
        t = k * t_tick
        if k % n_fix == 0:
            z = x + (0.0 if noise is None else noise.normal(0.0, loop.meas_sigma))
            kf.update(t, z)
            if bw is not None:
                bw.update(t, z)
                t_fix = t
        xh, vh = kf.predict(t)
        if bw is not None:  # the estimator's x3: filtered depth, advanced by the velocity
            xh = bw.value + vh * (bw.lag_s + t - t_fix)
        u_next = -kp * xh - kd * vh
        if clip:
            u_next = max(-loop.tau_lim, min(loop.tau_lim, u_next))
        for _ in range(sub):  # the plant over the tick, under the force sent a tick ago
            dq = loop.d_q if drag else 0.0
            acc = (u_now - dq * v * abs(v) - loop.d_l * v) / loop.m
            x += h * v + 0.5 * h * h * acc  # exact for the linear plant (no drag)
            v += h * acc
        u_now = u_next
        out.append(abs(x))
        if forces is not None:
            forces.append(u_next)
        if not math.isfinite(x) or abs(x) > 1e3:
            break
    return np.array(out)


def dof(cfg, name):
    """The DOF's ``DofLoop`` and its estimator's settings: the Kalman filter's (jerk_psd,
    meas_sigma) and, for x3 on the filtered depth, the depth filter's (cutoff, rate)."""
    k, df = cfg.estimation.kalman[name], cfg.estimation.depth_filter
    loop = stability.dof_loop(cfg, name)
    depth = (df.cutoff_hz, df.sample_rate_hz) if loop.butterworth is not None else None
    return loop, (k.jerk_psd, k.meas_sigma, depth)


def critical_scale(loop, kp, kd):
    """A factor c on (kp, kd) where the loop's radius (no margin) crosses 1 (the crossing
    nearest to 1 on [0.05, 20]), by bisection; None without one."""
    grid = np.geomspace(0.05, 20.0, 200)
    r = stability.loop_radius(loop, grid * kp, grid * kd) - 1.0
    cross = np.flatnonzero(np.sign(r[:-1]) != np.sign(r[1:]))
    if cross.size == 0:
        return None
    k = cross[np.argmin(np.abs(np.log(grid[cross])))]
    lo, hi = grid[k], grid[k + 1]
    below = r[k] < 0
    for _ in range(50):
        mid = math.sqrt(lo * hi)
        rm = float(np.ravel(stability.loop_radius(loop, mid * kp, mid * kd))[0]) - 1.0
        lo, hi = (mid, hi) if (rm < 0) == below else (lo, mid)
    return lo


# ---- the finding: 1e5 / 1e5 on x1 --------------------------------------------------------


def test_finding_gains_1e5_refused_by_command_naming_the_bound(jhurov_path):
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None)
    daemon = FakeDaemon(cfg)
    from rovd.ops.handler import CommandHandler

    handler = CommandHandler(daemon, cfg.ops)
    r = handler.handle(req(cmd="gains", dof="x1", kp=1e5, kd=1e5), FakeState(), 0.0)
    assert not r["ok"]
    err = r["error"]
    assert err["code"] == "refused" and err["field"] in ("kp", "kd")
    assert err["detail"]["bound"] in ("loop_rate", "estimator_loop", "thrust_noise")
    assert (
        err["detail"]["value"] > err["detail"]["limit"] or err["detail"]["bound"] != "thrust_noise"
    )
    assert "stability region" in err["message"]
    # The limits the operator may ask instead, at the gains in use (Table VI's): kp, kd above
    # what runs now, far below 1e5.
    assert 500.0 < err["detail"]["kp_max"] < 1e4 and 200.0 < err["detail"]["kd_max"] < 1e4
    # Nothing changed.
    assert daemon.core.settings("x1").kp == 500.0 and daemon.core.settings("x1").kd == 200.0
    assert daemon.core.cfg.control.dof["x1"].kp == 500.0


def test_status_shows_the_limits_before_they_are_hit(jhurov_path):
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None)
    daemon = FakeDaemon(cfg)
    from rovd.ops.handler import CommandHandler

    handler = CommandHandler(daemon, cfg.ops)
    lim = handler.handle(req(cmd="status"), None, 0.0)["state"]["gain_limits"]
    assert set(lim) == {"x1", "x2", "x3", "x4"}
    kp_max = lim["x1"]["kp_max"]
    # Just under the limit shown is accepted, just over it refused.
    st0 = FakeState()
    assert handler.handle(req(cmd="gains", dof="x1", kp=0.98 * kp_max), st0, 0.0)["ok"]
    handler.handle(req(cmd="gains", dof="x1", kp=500.0), st0, 0.0)
    r = handler.handle(req(cmd="gains", dof="x1", kp=1.03 * kp_max), st0, 0.0)
    assert r["error"]["code"] == "refused"


def test_set_gains_refuses_with_the_bound(jhurov):
    from rovd.control.allocation import Allocator
    from rovd.control.core import ControlCore

    core = ControlCore(jhurov, Allocator(jhurov.thrusters))
    with pytest.raises(GainsOutsideRegion) as e:
        core.set_gains("x1", kp=1e5, kd=1e5)
    assert e.value.bound.name in ("loop_rate", "estimator_loop")
    assert core.settings("x1").kp == 500.0


def test_config_with_unstable_gains_refused_naming_field_and_file(tmp_path, jhurov_path):
    text = jhurov_path.read_text()
    assert "kp = 500.0\nkd = 200.0" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("kp = 500.0\nkd = 200.0", "kp = 500.0\nkd = 5000.0", 1))
    cfg = load_config(bad)  # the file describes; what it means for the loop is control's
    with pytest.raises(ConfigError) as e:
        ControlCore(cfg, Allocator(cfg.thrusters))
    msg = str(e.value)
    assert str(bad) in msg and "control.dof.x1" in msg and "stability region" in msg
    assert "kd = 5000" in msg


def test_every_shipped_config_is_inside(jhurov_path, root):
    cfg = load_config(jhurov_path)
    for d in ("x1", "x2", "x3", "x4"):
        assert gain_region.dof_gains_problem(cfg, d) is None
    # The VM overlay slows the loop to 10 Hz and says so (gain_region = "warn" on x1).
    vm = load_config(jhurov_path, [root / ".ci" / "vcan-vm.toml"])
    assert vm.control.dof["x1"].gain_region == "warn"
    assert gain_region.dof_gains_problem(vm, "x1") is not None


def test_table_xi_sets_c_d_are_outside_and_the_experiment_says_so(jhurov):
    from rovd.hil.experiments import specs
    from rovd.hil.experiments.runner import vehicle_for

    loop = stability.dof_loop(jhurov, "x1")
    for s, (kp, kd) in specs.TABLE_XI.items():
        inside = stability.gains_problem(loop, kp, kd) is None
        assert inside == (s in ("A", "B")), s
    for case in specs.cases("gains"):
        assert vehicle_for(case, jhurov).control.dof["x1"].gain_region == "warn"


# ---- the bound is right: a time simulation with the daemon's own filter -------------------


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    name=st.sampled_from(["x1", "x2", "x3", "x4"]),
    log_kp=st.floats(math.log(100.0), math.log(5e3)),
    log_kd=st.floats(math.log(50.0), math.log(3e3)),
)
def test_inside_is_stable_just_outside_is_not(jhurov, name, log_kp, log_kd):
    loop, kf = dof(jhurov, name)
    kp, kd = math.exp(log_kp), math.exp(log_kd)
    # Inside the region: station keeping on the model plant, thrust limited, comes back: the
    # error's envelope shrinks and it never runs away.
    if stability.gains_problem(loop, kp, kd) is None:
        err = simulate(loop, kf, kp, kd, seconds=120.0)
        q = len(err) // 4
        assert err[-q:].max() < 0.5 * err[q : 2 * q].max() and err.max() < 2 * 0.05
    # Across the region's edge along the ray through (kp, kd): the linear sampled loop (no
    # drag, no thrust limit) decays on the side the radius calls stable, 10 % from the edge,
    # and grows on the other.
    c = critical_scale(loop, kp, kd)
    if c is None:
        return
    q = None
    for f in (0.9, 1.1):
        rho = float(np.ravel(stability.loop_radius(loop, f * c * kp, f * c * kd))[0])
        if abs(rho - 1.0) < 2e-3:  # too slow to tell apart in 200 s
            continue
        err = simulate(loop, kf, f * c * kp, f * c * kd, seconds=200.0, drag=False, clip=False)
        q = len(err) // 4
        if rho < 1.0:
            assert err[-q:].max() < err[q : 2 * q].max(), (f, rho)
        else:
            assert err[-q:].max() > err[q : 2 * q].max(), (f, rho)


@pytest.mark.parametrize("name", ["x1", "x2", "x3", "x4"])
def test_noise_force_is_what_the_filter_makes_of_noisy_fixes(jhurov, name):
    """Bound 3's closed-loop noise force (a Lyapunov equation) against the force of a long
    run with noisy fixes through the daemon's own filter: the same σ to sampling error."""
    loop, kf = dof(jhurov, name)
    c = jhurov.control.dof[name]
    forces: list[float] = []
    rng = np.random.default_rng(1)
    simulate(
        loop,
        kf,
        c.kp,
        c.kd,
        x0=0.0,
        seconds=600.0,
        drag=False,
        clip=False,
        noise=rng,
        forces=forces,
    )
    n = loop.ticks_per_fix
    f = np.array(forces[n * 200 :][: (len(forces) // n - 200) * n]).reshape(-1, n)  # by tick
    measured = stability.NOISE_SIGMAS * f.std(axis=0).max()
    predicted = float(stability.noise_force(loop, c.kp, c.kd))
    assert measured == pytest.approx(predicted, rel=0.1)


def test_rovd_run_refuses_unstable_gains_in_one_line_naming_the_file(tmp_path, jhurov_path, capsys):
    from rovd.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text(
        jhurov_path.read_text().replace("kp = 500.0\nkd = 200.0", "kd = 5000.0\nkp = 500.0", 1)
    )
    assert main(["run", "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "control.dof.x1" in err[0], err
    assert "stability region" in err[0]
