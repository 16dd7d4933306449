"""Simulation speed of ``rovd.analysis.sim`` against a scipy ``solve_ivp`` baseline.

Three figures, all measured in this one invocation:

1. one 4-DOF trial (the Table VI trajectories, εANL on every DOF, 100 Hz): simulated seconds
   per wall second, metrics only and with the full time series recorded;
2. the baseline: the same closed loop and the same zero-order-hold controller, with the plant
   integrated by ``scipy.integrate.solve_ivp`` (RK45) restarted every control period;
3. a batch of N trials vectorized over trials (a gain and parameter sweep): trial-DOF-steps/s.

Run: ``.venv/bin/python bench/sim_speed.py`` (``--quick`` for a short smoke run).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from rovd.analysis.sim import simulate
from rovd.config import load_config
from rovd.control.controllers import Law, TrackingController
from rovd.control.factory import controller_from_config, plant_from_models, reference_from_specs
from rovd.control.model import PlantParams

ROOT = Path(__file__).resolve().parents[1]
DOFS = ("x1", "x2", "x3", "x4")


def setup():
    cfg = load_config(ROOT / "config" / "jhurov.toml")
    models = [cfg.vehicle.model[d] for d in DOFS]
    controls = [cfg.control.dof[d] for d in DOFS]
    plant = plant_from_models(models)
    ref = reference_from_specs([cfg.trajectory[d] for d in DOFS], [0.0] * 4)

    def controller():
        # One vehicle: shape (4,), as the daemon runs it (a batch of one trial is (1, 4)).
        c = controller_from_config(controls, models, [Law.EANL])
        return TrackingController(
            c.law[0],
            c.kp,
            c.kd,
            np.array([d.gamma for d in controls]),
            np.array([d.eps for d in controls]),
            np.array([m.psi for m in models]),
            np.array([d.psi0 for d in controls]),
        )

    return cfg, plant, ref, controller


def best_of(n, fn):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def baseline_solve_ivp(plant: PlantParams, ctl: TrackingController, ref, duration, rate_hz):
    """The same closed loop, plant by solve_ivp (RK45, rtol 1e-9) restarted each period."""
    dt = 1.0 / rate_hz
    lp = plant.lumped()
    n = round(duration * rate_hz)
    x = np.zeros(ctl.shape)
    v = np.zeros(ctl.shape)
    sum_dx = np.zeros(ctl.shape)
    xs = np.empty((n, *ctl.shape))
    for k in range(n):
        r = ref.sample(k * dt)
        out = ctl.step(r.x - x, r.v, r.a, v, dt if k else 0.0)
        sum_dx += np.abs(out.dx)
        xs[k] = x
        tau = out.tau.ravel()

        def f(_t, y, tau=tau):
            _pos, vel = np.split(y, 2)
            acc = lp.alpha.ravel() * tau + lp.beta.ravel() * vel * np.abs(vel)
            return np.concatenate([vel, acc + lp.mu.ravel() * vel + lp.nu.ravel()])

        sol = solve_ivp(f, (0.0, dt), np.concatenate([x.ravel(), v.ravel()]), rtol=1e-9, atol=1e-12)
        x, v = (a.reshape(ctl.shape) for a in np.split(sol.y[:, -1], 2))
    return sum_dx / n, xs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    ap.add_argument("--trials", type=int, default=10_000, help="batch size N")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    duration = 20.0 if args.quick else 160.0
    base_duration = 5.0 if args.quick else 20.0
    batch_duration = 2.0 if args.quick else 20.0
    reps = 1 if args.quick else 3
    cfg, plant, ref, make_ctl = setup()
    rate = cfg.control.rate_hz

    t_metrics, _ = best_of(
        reps,
        lambda: simulate(plant, make_ctl(), ref, duration=duration, rate_hz=rate, record=False),
    )
    t_record, _ = best_of(
        reps, lambda: simulate(plant, make_ctl(), ref, duration=duration, rate_hz=rate, record=True)
    )
    one_trial = duration / t_metrics
    one_trial_rec = duration / t_record

    t_base, (_, base_x) = best_of(
        1, lambda: baseline_solve_ivp(plant, make_ctl(), ref, base_duration, rate)
    )
    baseline = base_duration / t_base
    ours = simulate(plant, make_ctl(), ref, duration=base_duration, rate_hz=rate)
    agreement = float(np.abs(ours.series["x_p"] - base_x).max())

    # Batch: N trials over 4 DOFs, kp/kd and the plant's parameters swept around Table VI/III.
    n = args.trials
    rng = np.random.default_rng(0)
    models = [cfg.vehicle.model[d] for d in DOFS]
    controls = [cfg.control.dof[d] for d in DOFS]
    model_psi = np.array([m.psi for m in models])
    kp = np.array([c.kp for c in controls]) * rng.uniform(0.5, 2.0, (n, 4))
    kd = np.array([c.kd for c in controls]) * rng.uniform(0.5, 2.0, (n, 4))
    gamma = np.array([c.gamma for c in controls])
    true_psi = model_psi * rng.uniform(0.8, 1.2, (n, 4, 4))
    true_psi[..., 0] = np.maximum(true_psi[..., 0], 1.0)

    def batch():
        ctl = TrackingController(np.full((n, 4), int(Law.EANL)), kp, kd, gamma, 1.0, model_psi)
        return simulate(
            PlantParams.from_psi(true_psi),
            ctl,
            ref,
            duration=batch_duration,
            rate_hz=rate,
            record=False,
        )

    t_batch, bres = best_of(1, batch)
    steps = n * 4 * round(batch_duration * rate)
    batch_rate = steps / t_batch

    out = {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
        "rate_hz": rate,
        "one_trial_sim_s_per_wall_s": one_trial,
        "one_trial_recorded_sim_s_per_wall_s": one_trial_rec,
        "baseline_solve_ivp_sim_s_per_wall_s": baseline,
        "speedup_vs_baseline": one_trial / baseline,
        "baseline_max_position_difference_m": agreement,
        "batch_trials": n,
        "batch_trial_dof_steps_per_s": batch_rate,
        "batch_all_finite": bool(np.isfinite(bres.x_err).all()),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(
        f"machine: {out['machine']['cpus']} CPUs, 1-min load {out['machine']['load_avg_1min']:.2f}"
    )
    print(f"one 4-DOF trial, εANL, {rate:g} Hz, {duration:g} s simulated (best of {reps}):")
    print(f"  metrics only   {one_trial:8.0f} x real time   (target >= 200)")
    print(f"  full series    {one_trial_rec:8.0f} x real time")
    print(f"baseline solve_ivp (RK45 restarted each tick), {base_duration:g} s simulated:")
    print(
        f"  {baseline:8.1f} x real time; rovd.analysis.sim is {one_trial / baseline:.1f}x faster"
        f" (target >= 20); max |x_p difference| {agreement:.2e} m"
    )
    print(f"batch of {n} trials x 4 DOFs, {batch_duration:g} s simulated:")
    print(f"  {batch_rate:.3e} trial-DOF-steps/s   (target >= 1e7)")


if __name__ == "__main__":
    main()
