"""``rovd report LOG``: tracking norms and plots of a daemon run log.

Prints per DOF the paper's norms (§V-B) over the ticks where the DOF tracked its trajectory
proper (the ``trk`` column; ``en`` in older logs) in active mode:

    X_err = mean|x_d - x|   [m | rad]      (x4 wrapped to [-pi, pi))
    V_err = mean|Δv|        [m/s | rad/s]  (Δv as the controller saw it, body frame)

with x and v the daemon's estimate (a log has no truth; the bench's ``rovd.hil.metrics`` compares
with the plant), plus the largest |Δx|, the saturated fraction and mean |τ|. Writes PNGs to
``--out``: tracking and estimates per DOF, errors, τ by term, thruster currents. Several logs
(rotated parts of one run) are read in order as one.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.frames import wrap_angle

UNITS = {"x1": ("m", "m/s"), "x2": ("m", "m/s"), "x3": ("m", "m/s"), "x4": ("rad", "rad/s")}


def read_log(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """Columns of one or more run-log CSV files (same header) as arrays; ``mode`` as strings.

    Raises:
        ValueError: a file is empty or its header differs from the first file's.
    """
    head: list[str] | None = None
    rows: list[list[str]] = []
    for p in paths:
        with open(p, newline="") as f:
            reader = csv.reader(f)
            h = next(reader, None)
            if h is None:
                raise ValueError(f"{p}: empty file")
            if head is None:
                head = h
            elif h != head:
                raise ValueError(f"{p}: header differs from {paths[0]}")
            # A crash can leave a last line cut short: keep only complete rows.
            rows += [r for r in reader if len(r) == len(h)]
    assert head is not None
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(head):
        col = [r[j] for r in rows]
        try:
            out[name] = np.array(col, dtype=float)
        except ValueError:
            out[name] = np.array(col)
    return out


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


def write_plots(log: dict[str, np.ndarray], out: Path, title: str) -> list[Path]:
    """The report's PNGs in ``out``; the paths written."""
    from rovd.analysis import plots  # matplotlib only when plotting
    from rovd.analysis.plots import plt

    out.mkdir(parents=True, exist_ok=True)
    t = log["t"] - log["t"][0]
    written: list[Path] = []
    used = [d for d in DOFS if np.any(log[f"{d}_en"] > 0)] or list(DOFS)
    for d in used:
        # tracking_figure plots v_d - v_p; pass v_p = v_d - Δv so that is the controller's Δv.
        series = {
            "x_d": log[f"{d}_x_d"],
            "x_p": log[f"{d}_x"],
            "v_d": log[f"{d}_v_d"],
            "v_p": log[f"{d}_v_d"] - log[f"{d}_dv"],
            "psi": np.column_stack(
                [log[f"{d}_{k}"] for k in ("m_hat", "d_q_hat", "d_l_hat", "b_hat")]
            ),
        }
        p = out / f"tracking_{d}.png"
        plots.tracking_figure(p, f"{title}: {d}", d, t, series)
        written.append(p)
        p = out / f"estimates_{d}.png"
        plots.estimates_figure(p, f"{title}: {d} estimates", d, t, series)
        written.append(p)

    def grid(name: str, draw) -> None:
        fig, ax = plt.subplots(len(used), 1, figsize=(9, 2.2 * len(used) + 1), sharex=True)
        ax = np.atleast_1d(ax)
        for a, d in zip(ax, used, strict=True):
            draw(a, d)
            a.grid(alpha=0.3)
            a.legend(loc="upper right", fontsize=7)
        ax[-1].set_xlabel("time [s]")
        fig.suptitle(f"{title}: {name}")
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)

    def errors(a, d):
        ux, uv = UNITS[d]
        a.plot(t, log[f"{d}_dx"], "r", lw=1, label=f"Δx [{ux}]")
        a.plot(t, log[f"{d}_dv"], "b", lw=1, label=f"Δv [{uv}]")
        a.set_ylabel(d)

    def tau(a, d):
        for k, style in (("tau", "k"), ("tau_ff", "g"), ("tau_p", "r"), ("tau_d", "b")):
            a.plot(t, log[f"{d}_{k}"], style, lw=1, label=k)
        a.set_ylabel(f"{d} [{'N m' if d == 'x4' else 'N'}]")

    grid("errors", errors)
    grid("tau", tau)
    currents = sorted(
        (c for c in log if c[:1] == "i" and c[1:].isdigit()), key=lambda c: int(c[1:])
    )
    if currents:
        fig, a = plt.subplots(figsize=(9, 3.5))
        for c in currents:
            a.plot(t, log[c], lw=1, label=c)
        a.set_ylabel("current [A]")
        a.set_xlabel("time [s]")
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=7)
        fig.suptitle(f"{title}: thruster currents")
        fig.tight_layout()
        path = out / "currents.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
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


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="tracking norms and plots of a run log")
    p.add_argument("log", nargs="+", help="run-log CSV (several: rotated parts, in order)")
    p.add_argument("--out", help="directory for the PNGs (default: LOG without .csv)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--json", action="store_true", help="print the norms as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        log = read_log(args.log)
    except (OSError, ValueError, StopIteration) as e:
        print(f"rovd report: {e}", file=sys.stderr)
        return 2
    missing = [c for c in ("t", "x1_x_d", "x1_x", "x1_dv", "x1_en") if c not in log]
    if missing:
        print(
            f"rovd report: {args.log[0]}: not a run log (no {', '.join(missing)})", file=sys.stderr
        )
        return 2
    if len(log["t"]) == 0:
        print(f"rovd report: {args.log[0]}: no rows", file=sys.stderr)
        return 2
    result = norms(log)
    stats = loop_stats(log)
    if args.json:
        print(json.dumps({"dofs": result, "loop": stats}, indent=2))
    else:
        print(format_table(result) if result else "no DOF tracked a trajectory in this log")
        print(
            f"loop: {stats['ticks']} rows, lateness p99 {stats['lateness_p99_us']:.0f} µs "
            f"(max {stats['lateness_max_us']:.0f}), compute p99 {stats['compute_p99_us']:.0f} µs, "
            f"{stats['missed']} missed"
        )
    if not args.no_plots:
        out = Path(args.out) if args.out else Path(args.log[0]).with_suffix("")
        written = write_plots(log, out, Path(args.log[0]).stem)
        print(f"{len(written)} plots in {out}", file=sys.stderr)
    return 0
