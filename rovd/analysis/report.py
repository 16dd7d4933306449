"""What ``rovd report LOG`` says of a daemon run log: tracking norms and figures.

Per DOF the paper's norms (§V-B) over the ticks where the DOF tracked its trajectory
proper (the ``trk`` column; ``en`` in older logs) in active mode:

    X_err = mean|x_d - x|   [m | rad]      (x4 wrapped to [-pi, pi))
    V_err = mean|Δv|        [m/s | rad/s]  (Δv as the controller saw it, body frame)

with x and v the daemon's estimate (a log has no truth; the bench's ``rovd.hil.metrics`` compares
with the plant), plus the largest |Δx|, the saturated fraction and mean |τ|. Writes figures
(300 dpi PNG and PDF) to ``--out``: tracking and estimates per DOF, errors, τ by term, thruster
currents, each over the time the DOFs were enabled (before that the reference is not yet the
vehicle's: x_d logs 0 while the vehicle sits elsewhere). Reads the CSV and the MCAP run log alike
(the same norms from either, ``rovd.analysis.logread``); several logs (rotated parts of one
run) are read in order as one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.frames import wrap_angle

UNITS = {"x1": ("m", "m/s"), "x2": ("m", "m/s"), "x3": ("m", "m/s"), "x4": ("rad", "rad/s")}


def norms(log: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Per DOF that tracked: X_err, V_err, max |Δx|, saturated fraction, mean |τ|, samples."""
    active = log["mode"] == "active" if "mode" in log else np.ones(len(log["t"]), dtype=bool)
    out: dict[str, dict[str, Any]] = {}
    for d in DOFS:
        flag = f"{d}_trk" if f"{d}_trk" in log else f"{d}_en"
        on = (log[flag] > 0) & active
        if not on.any():
            continue
        dx = log[f"{d}_x_d"][on] - log[f"{d}_x"][on]
        if d == "x4":
            dx = wrap_angle(dx)
        t = log["t"][on]
        out[d] = {
            "x_err": float(np.mean(np.abs(dx))),
            "v_err": float(np.mean(np.abs(log[f"{d}_dv"][on]))),
            "dx_max": float(np.max(np.abs(dx))),
            "saturated": float(np.mean(log[f"{d}_sat"][on] > 0)),
            "tau_mean_abs": float(np.mean(np.abs(log[f"{d}_tau"][on]))),
            "samples": int(on.sum()),
            "seconds": float(t[-1] - t[0]),
            "units": list(UNITS[d]),
        }
    return out


def loop_stats(log: dict[str, np.ndarray]) -> dict[str, float]:
    late = log.get("lateness_us", np.zeros(1))
    comp = log.get("compute_us", np.zeros(1))
    return {
        "ticks": len(log["t"]),
        "lateness_p99_us": float(np.percentile(late, 99)) if late.size else math.nan,
        "lateness_max_us": float(np.max(late)) if late.size else math.nan,
        "compute_p99_us": float(np.percentile(comp, 99)) if comp.size else math.nan,
        "missed": int(np.sum(log.get("missed", np.zeros(1)))),
    }


def enabled_window(log: dict[str, np.ndarray], dof: str | None = None) -> np.ndarray:
    """Indices from the first to the last tick where ``dof`` (any DOF when none) was enabled;
    every tick when none was."""
    dofs = [dof] if dof else list(DOFS)
    on = np.zeros(len(log["t"]), dtype=bool)
    for d in dofs:
        on |= log[f"{d}_en"] > 0
    idx = np.flatnonzero(on)
    return np.arange(len(on)) if idx.size == 0 else np.arange(idx[0], idx[-1] + 1)


def write_plots(
    log: dict[str, np.ndarray],
    out: Path,
    title: str,
    thrusters: Sequence[str] | None = None,
    progress: Callable[[float, str], object] | None = None,
) -> list[Path]:
    """The report's figures in ``out`` (PNG at 300 dpi and PDF); the paths written.
    ``progress`` is told the number of figures written so far and the last one's name.

    Time runs from the first tick any DOF was enabled; each DOF's curves cover its own enabled
    ticks only (gaps where it was disabled), so the approach from a reference logged as 0 before
    enabling never sets the scale. The state is the daemon's estimate, labelled so.
    """
    from rovd.analysis import plots  # matplotlib only when plotting

    with plots.plt.rc_context(plots.STYLE):
        return _write_plots(plots, log, out, title, thrusters, progress)


def figure_count(log: dict[str, np.ndarray]) -> int:
    """How many figures :func:`write_plots` writes for ``log``."""
    used = [d for d in DOFS if np.any(log[f"{d}_en"] > 0)] or list(DOFS)
    has_currents = any(c[:1] == "i" and c[1:].isdigit() for c in log)
    return 2 * len(used) + 2 + int(has_currents)


def _write_plots(
    plots: Any,
    log: dict[str, np.ndarray],
    out: Path,
    title: str,
    thrusters: Sequence[str] | None,
    progress: Callable[[float, str], object] | None,
) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    figures = 0

    def done(paths: list[Path]) -> list[Path]:
        nonlocal figures
        figures += 1
        if progress is not None:
            progress(figures, paths[0].stem)
        return paths

    win = enabled_window(log)
    t0 = log["t"][win[0]]
    xlabel = (
        "time since enabling [s]"
        if np.any(np.column_stack([log[f"{d}_en"] for d in DOFS]) > 0)
        else plots.TIME_LABEL
    )
    written: list[Path] = []
    used = [d for d in DOFS if np.any(log[f"{d}_en"] > 0)] or list(DOFS)

    def col(name: str, d: str, idx: np.ndarray) -> np.ndarray:
        """Column ``name`` over ``idx``, NaN where ``d`` was not enabled."""
        on = log[f"{d}_en"][idx] > 0 if np.any(log[f"{d}_en"] > 0) else np.ones(idx.size, bool)
        return np.where(on, log[name][idx], np.nan)

    for d in used:
        idx = enabled_window(log, d)
        t = log["t"][idx] - t0
        # tracking_figure plots v_d - v_p; pass v_p = v_d - Δv so that is the controller's Δv.
        series = {
            "x_d": col(f"{d}_x_d", d, idx),
            "x_p": col(f"{d}_x", d, idx),
            "v_d": col(f"{d}_v_d", d, idx),
            "v_p": col(f"{d}_v_d", d, idx) - col(f"{d}_dv", d, idx),
            "psi": np.column_stack(
                [col(f"{d}_{k}", d, idx) for k in ("m_hat", "d_q_hat", "d_l_hat", "b_hat")]
            ),
        }
        written += done(
            plots.tracking_figure(
                out / f"tracking_{d}.png",
                f"{title}: {d}, estimate vs reference",
                d,
                t,
                series,
                actual="estimate",
                xlabel=xlabel,
            )
        )
        written += done(
            plots.estimates_figure(
                out / f"estimates_{d}.png",
                f"{title}: {d}, controller's parameters",
                d,
                t,
                series,
                actual="estimate",
                xlabel=xlabel,
            )
        )

    t = log["t"][win] - t0
    n = len(used)
    fig, ax = plots.figure(n, 2, (7.0, 1.7 * n + 0.8), sharex=True, squeeze=False)
    for k, d in enumerate(used):
        ux, uv = UNITS[d]
        ax[k, 0].plot(t, col(f"{d}_dx", d, win), "tab:red")
        ax[k, 0].set_ylabel(rf"{d}: $\Delta x$ [{ux}]")
        ax[k, 1].plot(t, col(f"{d}_dv", d, win), "tab:blue")
        ax[k, 1].set_ylabel(rf"{d}: $\Delta v$ [{uv}]")
    for a in ax[-1]:
        a.set_xlabel(xlabel)
    fig.suptitle(f"{title}: tracking errors (controller's, body frame)")
    written += done(plots.save(fig, out / "errors.png"))

    fig, ax = plots.figure(n, 1, (7.0, 1.7 * n + 1.0), sharex=True, squeeze=False)
    terms = (
        ("tau", "k", r"$\tau$"),
        ("tau_ff", "tab:green", r"$\tau_{ff}$ (feedforward)"),
        ("tau_p", "tab:red", r"$\tau_p$ (position)"),
        ("tau_d", "tab:blue", r"$\tau_d$ (velocity)"),
    )
    handles = []
    for k, d in enumerate(used):
        for name, color, _ in terms:
            h = ax[k, 0].plot(t, col(f"{d}_{name}", d, win), color=color)[0]
            if k == 0:
                handles.append(h)
        ax[k, 0].set_ylabel(rf"{d}: $\tau$ [{plots.FORCE_UNIT[d]}]")
    ax[-1, 0].set_xlabel(xlabel)
    fig.suptitle(f"{title}: control force by term")
    plots.legend_below(fig, handles, [lbl for _, _, lbl in terms])
    written += done(plots.save(fig, out / "tau.png"))

    currents = sorted(
        (c for c in log if c[:1] == "i" and c[1:].isdigit()), key=lambda c: int(c[1:])
    )
    if currents:
        names = list(thrusters) if thrusters and len(thrusters) == len(currents) else currents
        fig, a = plots.figure(1, 1, (7.0, 3.0))
        hs = [a.plot(t, log[c][win])[0] for c in currents]
        a.set_ylabel("commanded current [A]")
        a.set_xlabel(xlabel)
        fig.suptitle(f"{title}: thruster currents")
        plots.legend_below(fig, hs, names)
        written += done(plots.save(fig, out / "currents.png"))
    return written


def format_table(result: dict[str, dict[str, Any]]) -> str:
    lines = [
        f"{'DOF':<4} {'X_err':>10} {'V_err':>10} {'max|Δx|':>10} {'sat':>6} "
        f"{'mean|τ|':>9} {'seconds':>8}"
    ]
    for d, r in result.items():
        ux, uv = r["units"]
        lines.append(
            f"{d:<4} {r['x_err']:10.5f} {r['v_err']:10.5f} {r['dx_max']:10.5f} "
            f"{100 * r['saturated']:5.1f}% {r['tau_mean_abs']:9.2f} {r['seconds']:8.1f}"
            f"   [{ux}, {uv}]"
        )
    return "\n".join(lines)
