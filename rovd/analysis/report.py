"""``rovd report LOG``: tracking norms and plots of a daemon run log.

Prints per DOF the paper's norms (§V-B) over the ticks where the DOF tracked its trajectory
proper (the ``trk`` column; ``en`` in older logs) in active mode:

    X_err = mean|x_d - x|   [m | rad]      (x4 wrapped to [-pi, pi))
    V_err = mean|Δv|        [m/s | rad/s]  (Δv as the controller saw it, body frame)

with x and v the daemon's estimate (a log has no truth; the bench's ``rovd.hil.metrics`` compares
with the plant), plus the largest |Δx|, the saturated fraction and mean |τ|. Writes figures
(300 dpi PNG and PDF) to ``--out``: tracking and estimates per DOF, errors, τ by term, thruster
currents, each over the time the DOFs were enabled (before that the reference is not yet the
vehicle's: x_d logs 0 while the vehicle sits elsewhere). Reads the CSV and the MCAP run log alike
(the same norms from either); several logs (rotated parts of one run) are read in order as one.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS, SENSORS
from rovd.cli.common import HelpFormatter, config_error, exit_help
from rovd.cli.progress import Progress, add_quiet
from rovd.frames import wrap_angle

UNITS = {"x1": ("m", "m/s"), "x2": ("m", "m/s"), "x3": ("m", "m/s"), "x4": ("rad", "rad/s")}
MCAP_MAGIC = b"\x89MCAP0\r\n"
PARQUET_MAGIC = b"PAR1"
PARQUET_HINT = "Parquet needs pyarrow: pip install 'rovd[parquet]'"


def is_mcap(path: str | Path) -> bool:
    """By content, not name: the MCAP magic."""
    with open(path, "rb") as f:
        return f.read(8) == MCAP_MAGIC


def read_log(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """Columns of one or more run logs (CSV with the same header, or MCAP) as arrays, named as
    the CSV's (``rovd.records.csvrow.columns``); ``mode`` as strings.

    Raises:
        ValueError: a file is empty, not a run log, or its columns differ from the first's.
    """
    return read_run(paths)[0]


def is_parquet(path: str | Path) -> bool:
    """By content, not name: Parquet's magic."""
    with open(path, "rb") as f:
        return f.read(4) == PARQUET_MAGIC


def read_run(paths: Sequence[str | Path]) -> tuple[dict[str, np.ndarray], RunInfo]:
    """:func:`read_log` and what the files say of the run (thruster names, MCAP metadata)."""
    kinds = {("mcap" if is_mcap(p) else "parquet" if is_parquet(p) else "csv") for p in paths}
    if len(kinds) > 1:
        raise ValueError("give run logs of one format (CSV, MCAP or Parquet), not a mix")
    if kinds == {"mcap"}:
        return _read_mcap(paths)
    if kinds == {"parquet"}:
        return _read_parquet(paths)
    return _read_csv(paths), RunInfo()


def _read_parquet(paths: Sequence[str | Path]) -> tuple[dict[str, np.ndarray], RunInfo]:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError(PARQUET_HINT) from None
    parts: list[dict[str, np.ndarray]] = []
    info = RunInfo()
    for p in paths:
        table = pq.read_table(p)
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        if not info.metadata:
            info.metadata = meta
        if info.thrusters is None and "thrusters" in meta:
            info.thrusters = list(json.loads(meta["thrusters"]))
        cols = {name: table.column(name).to_numpy() for name in table.column_names}
        if parts and list(cols) != list(parts[0]):
            raise ValueError(f"{p}: columns differ from {paths[0]}")
        parts.append(cols)
    out = {k: np.concatenate([c[k] for c in parts]) for k in parts[0]}
    if "mode" in out:
        out["mode"] = out["mode"].astype(str)
    return out, info


def _read_csv(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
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


class RunInfo:
    """What a log says of its run besides the ticks: thruster names and metadata, events."""

    def __init__(
        self,
        thrusters: list[str] | None = None,
        metadata: dict[str, str] | None = None,
        events: list[dict[str, Any]] | None = None,
    ):
        self.thrusters = thrusters
        self.metadata = metadata or {}
        self.events = events or []


_TICK_TOPICS = (
    "/rovd/health",
    "/rovd/state",
    "/rovd/reference",
    "/rovd/error",
    "/rovd/tau",
    "/rovd/estimates",
    "/rovd/currents",
)


_BELIEFS = "/rovd/beliefs"  # the estimator's beliefs, absent from older logs


def _f(v: Any) -> float:
    return math.nan if v is None else float(v)


def _read_mcap(paths: Sequence[str | Path]) -> tuple[dict[str, np.ndarray], RunInfo]:
    from rovd.records.topics import PSI_KEYS
    from rovd.runtime.mcaplog import read_mcap  # mcap only when one is read

    rows: list[dict[str, Any]] = []
    info = RunInfo()
    for p in paths:
        meta, messages = read_mcap(p)
        rovd_meta = meta.get("rovd", {})
        if not info.metadata:
            info.metadata = rovd_meta
        if info.thrusters is None and "thrusters" in rovd_meta:
            info.thrusters = list(json.loads(rovd_meta["thrusters"]))
        # A tick's messages go into one chunk, so a whole chunk holds whole ticks; a tick is
        # kept when every topic has it (a file cut short drops its last, incomplete chunk).
        pending: dict[float, dict[str, Any]] = {}
        order: list[float] = []
        for topic, _, body in messages:
            if topic == "/rovd/events":
                info.events.append(body)
                continue
            if topic not in _TICK_TOPICS and topic != _BELIEFS:
                continue
            t = body["t"]
            if t not in pending:
                pending[t] = {}
                order.append(t)
            pending[t][topic] = body
        rows += [pending[t] for t in order if all(k in pending[t] for k in _TICK_TOPICS)]
    if info.thrusters is None and rows:
        info.thrusters = list(rows[0]["/rovd/currents"]["current_A"])
    names = info.thrusters or []
    out: dict[str, list[Any]] = {}

    def put(name: str, value: Any) -> None:
        out.setdefault(name, []).append(value)

    for r in rows:
        h = r["/rovd/health"]
        put("t", h["t"])
        put("t_utc", h["t_utc"])
        put("mode", h["mode"])
        for k in ("lateness_us", "compute_us", "send_us", "sample_age_ms"):
            put(k, _f(h[k]))
        put("missed", float(h["missed"]))
        for d in DOFS:
            st, ref, err = r["/rovd/state"][d], r["/rovd/reference"][d], r["/rovd/error"][d]
            tau, est = r["/rovd/tau"][d], r["/rovd/estimates"][d]
            put(f"{d}_en", float(st["enabled"]))
            put(f"{d}_trk", float(st["tracking"]))
            put(f"{d}_x_d", _f(ref["x_d"]))
            put(f"{d}_v_d", _f(ref["v_d"]))
            put(f"{d}_x", _f(st["x"]))
            put(f"{d}_v", _f(st["v"]))
            put(f"{d}_dx", _f(err["dx"]))
            put(f"{d}_dv", _f(err["dv"]))
            for k in ("tau", "tau_ff", "tau_p", "tau_d"):
                put(f"{d}_{k}", _f(tau[k]))
            put(f"{d}_sat", float(tau["saturated"]))
            for k in PSI_KEYS:
                put(f"{d}_{k}", _f(est[k]))
        cur = r["/rovd/currents"]["current_A"]
        for j, n in enumerate(names):
            put(f"i{j}", _f(cur.get(n)))
        b = r.get(_BELIEFS)
        if b is not None:  # logs written before the topic existed have none
            put("heading_offset", _f(b["heading_offset"]))
            put("heading_correction", _f(b["heading_correction"]))
            for d in DOFS:
                put(f"{d}_refused", float(b[d]["refused"]))
            for d in DOFS:
                put(f"{d}_restarts", float(b[d]["restarts"]))
            for n in SENSORS:
                put(f"suspect_{n}", float(b["suspect"][n]))
    if not rows:
        raise ValueError(f"{paths[0]}: no whole tick in this MCAP file")
    cols = {k: (np.array(v) if k == "mode" else np.array(v, dtype=float)) for k, v in out.items()}
    return cols, info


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


def thruster_names(config: str | None, n: int) -> list[str] | None:
    """Thruster names of ``config`` (else the config ``rovd run`` would find), when it has ``n``
    thrusters; none otherwise (a CSV names currents only i0, i1, ...).

    Raises:
        ConfigError: ``config`` was given and cannot be read or is not valid (one found by
            the lookup that cannot be read only means no names).
    """
    from rovd.config import ConfigError, load_config
    from rovd.config.locate import find_config

    try:
        cfg = load_config(str(find_config(config)))
    except (ConfigError, OSError, ValueError):
        if config is not None:
            raise
        return None
    names = [u.name for u in cfg.thrusters.unit]
    return names if len(names) == n else None


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="tracking norms and figures of a run log (CSV, MCAP or Parquet)",
        description="The paper's norms (§V-B) per DOF over the ticks it tracked its trajectory, "
        "loop timing, and figures (300 dpi PNG + PDF).",
        epilog=exit_help(e0="done", e2="unreadable, or not a run log"),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "log", nargs="+", help="run log: CSV, MCAP or Parquet (several: rotated parts, in order)"
    )
    p.add_argument("--out", help="directory for the figures (default: LOG without its suffix)")
    p.add_argument(
        "--config",
        help="vehicle config naming the thrusters of a CSV log (default: the one `rovd run` "
        "finds; an MCAP log names them itself)",
    )
    p.add_argument("--no-plots", action="store_true", help="norms only")
    p.add_argument("--json", action="store_true", help="print the norms as JSON")
    add_quiet(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        log, info = read_run(args.log)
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
        if info.events:
            warn = sum(1 for e in info.events if e.get("level", 0) >= 3)
            print(f"events: {len(info.events)} ({warn} warnings or errors)")
    if not args.no_plots:
        out = Path(args.out) if args.out else Path(args.log[0]).with_suffix("")
        n = sum(1 for c in log if c[:1] == "i" and c[1:].isdigit())
        try:
            names = info.thrusters or thruster_names(args.config, n)
        except (OSError, ValueError) as e:  # ConfigError: one line per problem
            return config_error("rovd report", e)
        total = figure_count(log)
        with Progress("rovd report", total, "figures", quiet=args.quiet) as prog:
            written = write_plots(log, out, Path(args.log[0]).stem, names, prog.update)
        print(f"{len(written) // 2} figures (PNG and PDF) in {out}", file=sys.stderr)
    return 0
