"""One experiment case in lock-step: the daemon's own tick against the bench's plant.

``LockstepRun`` builds the pair (daemon on a ``LockstepClock``, plant, thrust lag, sensor
emulators); this runner steps it the same way ``LockstepRun.run`` does, but records what the
paper's norms need (the daemon's estimate *and* the truth, per tick), ends when the DOF has
tracked its reference for the asked time, and stops an unstable run at zero current.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.config import RovdConfig, load_config
from rovd.control.core import Mode

from ..config import HilConfig, load_hil_config
from ..lockstep import LockstepRun
from ..metrics import paper_norms
from .specs import ADAPTIVE, TABLE_III, Case
from .stability import StabilityWatch

# Seconds allowed, beyond the tracked time, for start-up (fresh sensors, gyro alignment) and the
# bumpless approach to the sinusoid's start.
SETTLE_CAP_S = 60.0
SERIES = [
    "t",
    "x_d",
    "v_d",
    "x_est",
    "v_est",
    "vb_d_est",
    "x_true",
    "v_true",
    "vb_d_true",
    "tau",
    "saturated",
    "tracking",
    "psi_m",
    "psi_dq",
    "psi_dl",
    "psi_b",
]


# The projection switched off: ranges no estimate reaches (the config wants finite bounds).
UNPROJECTED = {k: (-1.0e12, 1.0e12) for k in ("m", "d_q", "d_l", "b")}


@dataclass
class Outcome:
    """One case's result: the JSON row and its time series (``columns``, none = ``SERIES``)."""

    row: dict[str, Any]
    series: np.ndarray
    columns: list[str] | None = None


def vehicle_for(case: Case, base: RovdConfig) -> RovdConfig:
    """The vehicle config of ``case``: its controller, gains and sinusoid on ``case.dof``, every
    other DOF holding station under ``base``'s own controller."""
    ctl = {"controller": case.controller, "kp": case.kp, "kd": case.kd}
    ctl |= {"gamma": list(case.gamma), "eps": case.eps}
    ctl |= {"freeze_on_saturation": case.freeze, "bumpless_enable": case.bumpless}
    if case.adapt_hold_s is not None:
        ctl["adapt_hold_s"] = case.adapt_hold_s
    if case.probe_region:
        ctl["gain_region"] = "warn"
    over: dict[str, Any] = {
        "control": {"dof": {case.dof: ctl}},
        "trajectory": {d: {"kind": "hold"} for d in DOFS if d != case.dof}
        | {case.dof: {"kind": "sinusoid", "amplitude": case.amplitude, "omega": case.omega}},
        "daemon": {"log": {"path": None}},
    }
    if case.experiment == "saturation":  # §V-F asks for more thrust than there is, on purpose
        over["daemon"]["envelope"] = {"thrust_margin": None}
    if case.model is not None:
        m = dict(zip(("m", "d_q", "d_l", "b"), case.model, strict=True))
        over["vehicle"] = {"model": {case.dof: m}}
    if not case.project:
        over.setdefault("vehicle", {})["bounds"] = {case.dof: UNPROJECTED}
    return base.merged(over, "the case's overlay")


def bench_for(base: HilConfig, vehicle: RovdConfig, seed: int | None) -> HilConfig:
    """The bench of a case: the truth pinned to the vehicle config's model where the bench file
    does not set it (a case that gives the controller another model must not move the truth)."""
    model = {d: base.plant.model.get(d, vehicle.vehicle.model[d]) for d in DOFS}
    upd: dict[str, Any] = {"plant": base.plant.model_copy(update={"model": model})}
    if seed is not None:
        upd["seed"] = seed
    return base.model_copy(update=upd)


def load(config: str | None, bench_extra: dict | None = None) -> tuple[HilConfig, RovdConfig]:
    """The bench config ``config`` (None: the one lookup, ``rovd.config.locate``) with
    ``bench_extra`` merged on top, and its vehicle config."""
    bench, vehicle_path = load_hil_config(config, bench_extra)
    return bench, load_config(vehicle_path)


def run_case(
    case: Case,
    config: str | None = None,
    duration: float = 48.0,
    seed: int | None = None,
    bench_extra: dict | None = None,
) -> Outcome:
    """Run ``case`` for ``duration`` tracked seconds (lock-step, deterministic for a seed);
    ``bench_extra``: bench config keys set apart from ``config`` (a sensitivity run)."""
    bench0, base = load(config, bench_extra)
    bench = bench_for(bench0, base, seed)
    vehicle = vehicle_for(case, base)
    i = DOFS.index(case.dof)
    angular = case.dof == "x4"
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    d, plant = run.daemon, run.plant
    period = run.clock.period
    h = period / run.substeps
    env = vehicle.daemon.envelope
    watch = StabilityWatch(
        max_x=env.max_position_error[i],
        max_v=env.max_velocity_error[i],
        window_s=2 * math.pi / case.omega,
    )
    rows: list[list[float]] = []
    tracked = 0
    need = round(duration / period)
    reason: str | None = None
    stopped_by_watch = False
    t_bench = 0.0
    t0 = time.perf_counter()
    for _ in range(round((duration + SETTLE_CAP_S) / period)):
        tick = run.clock.advance()
        res = d.step(tick)
        state = d.estimator.state(tick.now)
        psi_t = plant.eta[3]
        vd = res.v_d
        c, s = math.cos(psi_t), math.sin(psi_t)
        vb_true = [c * vd[0] + s * vd[1], -s * vd[0] + c * vd[1], vd[2], vd[3]][i]
        trk = bool(res.tracking[i]) and res.mode is Mode.ACTIVE
        rows.append(
            [
                tick.now,
                res.x_d[i],
                vd[i],
                state.x[i],
                state.v[i],
                res.control.dv[i] + state.v[i],
                plant.eta[i],
                plant.nu[i],
                vb_true,
                res.tau[i],
                float(res.saturated[i]),
                float(trk),
                *res.psi[i],
            ]
        )
        if res.mode is Mode.FAULT:
            reason = f"daemon fault: {res.reason}"
            break
        if res.mode is Mode.SAFE:  # a trial ends at its failsafe, not in the safe state's hold
            reason = f"daemon safe state: {res.reason}"
            d.core.fault(f"experiment stopped the run: {reason}")
            d.step(run.clock.advance())  # the core is in fault: this tick sends zeros
            break
        if trk:
            tracked += 1
            ex = float(res.x_d[i] - plant.eta[i])
            if angular:
                ex = math.remainder(ex, 2 * math.pi)
            why = watch.update(tick.now, ex, vb_true - float(plant.nu[i]))
            if why is not None:
                reason, stopped_by_watch = why, True
                d.core.fault(f"experiment stopped the run: {why}")
                d.step(run.clock.advance())  # the core is in fault: this tick sends zeros
                break
            if tracked >= need:
                break
        t_bench = run.advance_bench(np.asarray(run.backend.applied), t_bench, h)
    wall = time.perf_counter() - t0
    if reason is None and tracked < need:
        reason = f"tracked only {tracked * period:.1f} s of {duration:g} s"
    series = np.array(rows, dtype=float)
    zero = bool(np.all(np.asarray(run.backend.applied) == 0.0)) if reason else None
    return Outcome(
        _row(case, series, period, reason, zero, stopped_by_watch, wall, bench.seed, angular),
        series,
    )


def _row(
    case: Case,
    s: np.ndarray,
    period: float,
    reason: str | None,
    zero_current: bool | None,
    by_watch: bool,
    wall: float,
    seed: int,
    angular: bool,
) -> dict[str, Any]:
    col = {n: s[:, k] for k, n in enumerate(SERIES)}
    on = col["tracking"] > 0
    row: dict[str, Any] = {
        "experiment": case.experiment,
        "case": case.case,
        "controller": case.controller,
        "label": case.label or case.controller,
        "dof": case.dof,
        "units": ["rad", "rad/s"] if angular else ["m", "m/s"],
        "x_err": None,
        "v_err": None,
        "x_err_truth": None,
        "v_err_truth": None,
        "stable": reason is None,
        "reason": reason,
        "seconds": float(on.sum() * period),
        "saturated_fraction": float(col["saturated"][on].mean()) if on.any() else None,
        "amplitude": case.amplitude,
        "omega": case.omega,
        "kp": case.kp,
        "kd": case.kd,
        "gamma": list(case.gamma),
        "eps": case.eps,
        "controller_model": list(case.model or TABLE_III[case.dof]),
        "safeguards": {
            "freeze_on_saturation": case.freeze,
            "adapt_hold_s": case.adapt_hold_s,
            "projection": case.project,
            "bumpless_enable": case.bumpless,
        },
        # The enable's bump and the thrusters' load over the whole run, approach included.
        "peak_tau": float(np.max(np.abs(col["tau"]))) if len(s) else None,
        "max_tau_step": float(np.max(np.abs(np.diff(col["tau"])))) if len(s) > 1 else None,
        "saturated_s": float(col["saturated"].sum() * period),
        "seed": seed,
        "wall_s": wall,
    }
    if reason is not None:  # an unstable run is reported, never averaged in
        row["stopped_at_zero_current"] = zero_current
        row["stopped_by"] = "bench watch" if by_watch else "daemon"
        return row
    x_err, v_err = paper_norms(
        col["x_d"][on], col["x_est"][on], col["vb_d_est"][on], col["v_est"][on], angular
    )
    xt, vt = paper_norms(
        col["x_d"][on], col["x_true"][on], col["vb_d_true"][on], col["v_true"][on], angular
    )
    row |= {"x_err": x_err, "v_err": v_err, "x_err_truth": xt, "v_err_truth": vt}
    if case.controller in ADAPTIVE:
        psi = s[:, SERIES.index("psi_m") :]
        row["psi_final"] = [float(v) for v in psi[-1]]
        row["settle_s"] = settle_times(col["t"], psi, on)
    return row


def settle_times(t: np.ndarray, psi: np.ndarray, on: np.ndarray) -> list[float | None]:
    """Per estimate, the tracked time after which it stays within 10 % of its final value (the
    mean of the last tenth of the run); None for an estimate that does not adapt (constant)."""
    tt, p = t[on], psi[on]
    out: list[float | None] = []
    for k in range(p.shape[1]):
        col = p[:, k]
        if np.ptp(col) == 0.0:
            out.append(None)
            continue
        final = float(np.mean(col[-max(1, len(col) // 10) :]))
        band = 0.1 * max(abs(final), 1e-9)
        outside = np.flatnonzero(np.abs(col - final) > band)
        out.append(
            0.0 if outside.size == 0 else float(tt[min(outside[-1] + 1, len(tt) - 1)] - tt[0])
        )
    return out
