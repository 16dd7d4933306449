"""``rov-hil experiment second-vehicle``: the BlueROV2 Heavy on its DVL/USBL/AHRS bench.

The same daemon, only the config differs (``config/bluerov2-heavy.toml`` on
``config/hil-bluerov2-heavy.toml``), in lock-step:

- ``tracking``: the six laws on each of x1-x4, on the vehicle config's Table VI-style
  sinusoids with its own gains (the JHUROV's closed loop scaled by the mass ratio, see the
  config), the other DOFs holding station: the paper's norms against the logged estimate and
  against the truth, as the ``comparative`` experiment does for the JHUROV (``runner.run_case``);
- ``station``: NL holding station on x1-x4: the true RMS error of the horizontal position, the
  depth and the heading about the hold point, against the targets (5 cm, 2 cm, 0.02 rad);
- ``usbl-outliers``: a burst of USBL fixes 5 m off (every fix for 5 s: five in a row) while
  holding station: how far the true vehicle moves (target < 5 cm);
- ``bottom-lock``: the DVL without bottom lock for 10 s while holding station: no fault, the
  DOFs the estimator reports degraded (and why), the estimate's true error against 2 σ of its
  own covariance, the return to the hold point, and the largest per-tick step of a thruster
  command after the lock returns against the *bumpless bound*: the largest step the same hold
  makes in its steady state before the fault (a bumpless reference, ``Join.STATE``, starts
  from the state, so what a bumpless hold commands from tick to tick is its bound; a jump of
  the estimate when lock returns would show as a step beyond it).

Station and fault runs settle for ``SETTLE_S`` (fresh sensors, the bumpless enable, the
filter's convergence) before their window.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.config import RovdConfig, load_config
from rovd.config.locate import example
from rovd.control.core import Mode

from ..config import load_hil_config
from ..lockstep import LockstepRun
from .case import ADAPTIVE, CONTROLLERS, Case

BENCH_FILE = "hil-bluerov2-heavy.toml"
SETTLE_S = 30.0  # [s] before a station or fault window: enable, filter convergence
FAULT_AT_S = 20.0  # [s] into the window: the steady hold before it is the baseline
TARGETS = {"horizontal": 0.05, "depth": 0.02, "heading": 0.02}  # RMS [m, m, rad] (the issue)
OUTLIER_MOVE_M = 0.05  # [m] the most a USBL outlier burst may move the true vehicle
SCENARIOS = ("station", "usbl-outliers", "bottom-lock")
COLUMNS = [
    "t",
    *(f"x_d{i}" for i in range(1, 5)),
    *(f"x_true{i}" for i in range(1, 5)),
    *(f"x_est{i}" for i in range(1, 5)),
    *(f"sigma{i}" for i in range(1, 5)),
    *(f"tau{i}" for i in range(1, 5)),
    "degraded_x1",
    "degraded_x2",
    "mode",
]


def bench_path() -> str:
    """The second vehicle's bench config (packaged with rovd as an example)."""
    return str(example(BENCH_FILE))


def tracking_cases() -> list[Case]:
    """The six laws on each DOF's sinusoid of the vehicle config, with its gains."""
    bench = bench_path()
    vehicle = load_config(load_hil_config(bench)[1])
    out = []
    for dof in DOFS:
        ctl, spec = vehicle.control.dof[dof], vehicle.trajectory[dof]  # type: ignore[index]
        for law in CONTROLLERS:
            out.append(
                Case(
                    "second-vehicle",
                    dof,
                    law,
                    dof,
                    spec.amplitude,  # type: ignore[union-attr]
                    spec.omega,  # type: ignore[union-attr]
                    ctl.kp,
                    ctl.kd,
                    gamma=ctl.gamma if law in ADAPTIVE else (0.0, 0.0, 0.0, 0.0),
                    eps=ctl.eps if law == "EANL" else 0.0,
                    model=vehicle.vehicle.model[dof].psi,  # type: ignore[index]
                    bench=bench,
                )
            )
    return out


def scenario_cases() -> list[Case]:
    """Station keeping and the two navigation faults, NL on x1-x4."""
    bench = bench_path()
    return [
        Case("second-vehicle", s, "NL", "x1-x4", 0.0, 0.0, 0.0, 0.0, bench=bench, scenario=s)
        for s in SCENARIOS
    ]


def cases() -> list[Case]:
    """Every run of the experiment: tracking, then the scenarios."""
    return tracking_cases() + scenario_cases()


def _faults(scenario: str, t_fault: float) -> list[dict[str, Any]]:
    if scenario == "usbl-outliers":  # five 1 Hz fixes in a row, each 5 m off
        return [
            {
                "kind": "outlier",
                "sensor": "usbl",
                "start_s": t_fault,
                "duration_s": 5.0,
                "probability": 1.0,
                "magnitude": 5.0,
            }
        ]
    if scenario == "bottom-lock":
        return [{"kind": "bottom_lock", "sensor": "dvl", "start_s": t_fault, "duration_s": 10.0}]
    return []


def _hold_all(base: RovdConfig) -> RovdConfig:
    over = {
        "control": {"dof": {d: {"controller": "NL"} for d in DOFS}},
        "trajectory": {d: {"kind": "hold"} for d in DOFS},
        "daemon": {"log": {"path": None}},
    }
    return base.merged(over, "the station-keeping overlay")


def record(run: LockstepRun, seconds: float) -> np.ndarray:
    """Step ``run`` for ``seconds``; one row of ``COLUMNS`` per tick (the truth before the
    bench's step, as ``LockstepRun.run`` records it)."""
    d = run.daemon
    period = run.clock.period
    h = period / run.substeps
    rows = []
    t_bench = getattr(run, "_t_bench", 0.0)
    for _ in range(round(seconds / period)):
        tick = run.clock.advance()
        res = d.step(tick)
        st = d.estimator.state(tick.now)
        sigma = np.asarray(getattr(st, "sigma", np.full(4, math.nan)), dtype=float)
        degraded = getattr(st, "degraded", {}) or {}
        rows.append(
            [
                tick.now,
                *res.x_d,
                *run.plant.eta,
                *st.x,
                *sigma,
                *res.tau,
                float("x1" in degraded),
                float("x2" in degraded),
                float({Mode.ACTIVE: 0, Mode.SAFE: 1, Mode.FAULT: 2}.get(res.mode, 3)),
            ]
        )
        for dof, why in degraded.items():
            run.degraded_why.setdefault(dof, why)  # type: ignore[attr-defined]
        run.commands.append(list(run.backend.applied))  # type: ignore[attr-defined]
        t_bench = run.advance_bench(np.asarray(run.backend.applied), t_bench, h)
    run._t_bench = t_bench  # type: ignore[attr-defined]
    return np.array(rows, dtype=float)


def _col(s: np.ndarray, name: str) -> np.ndarray:
    return s[:, COLUMNS.index(name)]


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def hold_errors(s: np.ndarray, of: str = "x_true") -> dict[str, float]:
    """RMS of ``of`` (truth or estimate) about the hold point: horizontal, depth, heading."""
    e = [_col(s, f"x_d{i}") - _col(s, f"{of}{i}") for i in range(1, 5)]
    e[3] = np.remainder(e[3] + math.pi, 2 * math.pi) - math.pi
    return {
        "horizontal": _rms(np.hypot(e[0], e[1])),
        "depth": _rms(e[2]),
        "heading": _rms(e[3]),
    }


def run_scenario(
    case: Case, config: str | None, duration: float, seed: int | None = None
) -> tuple[dict[str, Any], np.ndarray]:
    """One station or fault scenario; returns its row and its per-tick ``COLUMNS``. The window
    after ``SETTLE_S`` is ``duration`` [s] long (a fault one at least its fault and 20 s)."""
    scenario = case.scenario or "station"
    window = duration if scenario == "station" else max(duration, FAULT_AT_S + 10.0 + 20.0)
    t_fault = SETTLE_S + FAULT_AT_S
    extra: dict[str, Any] = {"faults": _faults(scenario, t_fault)}
    if seed is not None:
        extra["seed"] = seed
    bench, vehicle_path = load_hil_config(config or case.bench or bench_path(), extra)
    vehicle = _hold_all(load_config(vehicle_path))
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    run.degraded_why = {}  # type: ignore[attr-defined]
    run.commands = []  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    settle = record(run, SETTLE_S)
    s = record(run, window)
    wall = time.perf_counter() - t0
    commands = np.array(run.commands[len(settle) :])  # type: ignore[attr-defined]
    row: dict[str, Any] = {
        "experiment": case.experiment,
        "case": scenario,
        "controller": "NL",
        "label": "NL",
        "dof": "x1-x4",
        "units": ["m", "m/s"],
        "x_err": None,
        "v_err": None,
        "x_err_truth": None,
        "v_err_truth": None,
        "seconds": float(len(s) * run.clock.period),
        "seed": bench.seed,
        "wall_s": wall,
        # safe state or fault (1, 2) at any tick; before the enable the mode is neither
        "faulted": bool(np.any(np.isin(_col(np.vstack([settle, s]), "mode"), (1.0, 2.0)))),
    }
    row["stable"] = not row["faulted"]
    row["reason"] = "the daemon left active" if row["faulted"] else None
    t = _col(s, "t")
    if scenario == "station":
        truth, est = hold_errors(s), hold_errors(s, "x_est")
        row |= {
            "rms_truth": truth,
            "rms_estimate": est,
            "targets": TARGETS,
            "met": {k: truth[k] < v for k, v in TARGETS.items()},
            "x_err_truth": truth["horizontal"],
            "x_err": est["horizontal"],
        }
        return row, s
    before, after = t < t_fault, t >= t_fault
    row["baseline_rms_truth"] = hold_errors(s[before])
    start = int(np.argmax(after))
    xy0 = np.array([_col(s, "x_true1")[start], _col(s, "x_true2")[start]])
    move = np.hypot(_col(s, "x_true1") - xy0[0], _col(s, "x_true2") - xy0[1])
    if scenario == "usbl-outliers":
        span = after & (t < t_fault + 20.0)
        row |= {
            "max_move_m": float(move[span].max()),
            "baseline_move_m": float(_baseline_move(s, t, t_fault)),
            "bound_m": OUTLIER_MOVE_M,
            "met": bool(move[span].max() < OUTLIER_MOVE_M) and not row["faulted"],
            "x_err_truth": float(move[span].max()),
        }
        return row, s
    row |= _bottom_lock(s, t, t_fault, commands, run.degraded_why)  # type: ignore[attr-defined]
    row["met"] = bool(
        not row["faulted"]
        and row["drift_within_2sigma_fraction"] == 1.0
        and row["tau_step_after"] <= row["bumpless_bound_tau"]
        and row["command_step_after"] <= row["bumpless_bound_command"]
    )
    return row, s


def _baseline_move(s: np.ndarray, t: np.ndarray, t_fault: float) -> float:
    """How far the truth wanders from where it was, over 20 s of steady hold (no fault)."""
    on = t < t_fault
    x, y = _col(s, "x_true1")[on], _col(s, "x_true2")[on]
    return float(np.hypot(x - x[0], y - y[0]).max()) if x.size else math.nan


def _bottom_lock(
    s: np.ndarray, t: np.ndarray, t_fault: float, commands: np.ndarray, why: dict[str, str]
) -> dict[str, Any]:
    """The bottom-lock loss's measures: the truth's drift from the hold point against 2 σ of the
    estimator's own horizontal covariance tick by tick (what the covariance predicted), the
    estimate's error against 2 σ per axis (the filter's consistency), the return, and the
    largest per-tick steps of the commanded force per DOF and of the thruster commands (the
    curve's throttle) in the lock's first 5 s back against the steady hold's before the fault
    (the bumpless bound)."""
    dt = float(t[1] - t[0])
    lost = (t >= t_fault) & (t < t_fault + 10.0)
    steady = t < t_fault
    err = [np.abs(_col(s, f"x_est{i}") - _col(s, f"x_true{i}")) for i in (1, 2)]
    sig = [_col(s, f"sigma{i}") for i in (1, 2)]
    sig_h = np.hypot(sig[0], sig[1])
    drift = np.hypot(*(_col(s, f"x_d{i}") - _col(s, f"x_true{i}") for i in (1, 2)))
    consistent = np.logical_and(err[0] <= 2 * sig[0], err[1] <= 2 * sig[1])[lost]
    tau = np.stack([_col(s, f"tau{i}") for i in range(1, 5)], axis=1)
    tau_steps = np.abs(np.diff(tau, axis=0)).max(axis=1)
    cmd_steps = np.abs(np.diff(commands, axis=0)).max(axis=1)
    ts = t[1:]
    back = (ts >= t_fault + 10.0) & (ts < t_fault + 15.0)
    end = t >= t_fault + 25.0
    return {
        "degraded": {d: why[d] for d in sorted(why)},
        "degraded_s": float(np.sum(_col(s, "degraded_x1")) * dt),
        "drift_within_2sigma_fraction": float(np.mean(drift[lost] <= 2 * sig_h[lost])),
        "max_drift_m": float(drift[lost].max()),
        "max_drift_over_sigma": float(np.max(drift[lost] / sig_h[lost])),
        "sigma_end_m": float(sig_h[lost][-1]),
        "estimate_within_2sigma_fraction": float(consistent.mean()),
        "max_estimate_error_over_sigma": float(
            np.max(np.maximum(err[0] / sig[0], err[1] / sig[1])[lost])
        ),
        "baseline_drift_m": float(drift[steady].max()),
        "drift_after_return_m": float(drift[end].max()) if end.any() else math.nan,
        "bumpless_bound_tau": float(tau_steps[ts < t_fault].max()),
        "tau_step_after": float(tau_steps[back].max()),
        "bumpless_bound_command": float(cmd_steps[ts < t_fault].max()),
        "command_step_after": float(cmd_steps[back].max()),
        "x_err_truth": float(drift[lost].max()),
    }
