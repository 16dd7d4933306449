"""``rovd sim``: the controllers against the model plant, offline (paper §III-G)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.analysis.sim import SimResult, simulate
from rovd.cli.common import HelpFormatter, config_error, exit_help
from rovd.cli.progress import Progress, add_quiet
from rovd.config import ConfigError, RovdConfig, load_config
from rovd.config.locate import VEHICLE
from rovd.control.controllers import LAW_NAMES, Law
from rovd.control.factory import controller_from_config, plant_from_models, reference_from_specs


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="simulate the controllers against the model plant (paper §III-G)",
        description="Closed loop of the controllers and the decoupled plant model. The defaults "
        "reproduce §III-G: x1, Table IV, 160 s, from rest at the origin, all six controllers.",
        epilog=exit_help(e0="done", e2="bad config or option"),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--config", help=f"vehicle config (TOML; {VEHICLE.help})")
    p.add_argument(
        "--overlay", action="append", default=[], help="TOML merged over the config (repeatable)"
    )
    p.add_argument("--dof", help="x1..x4, a comma list, or 'all' (default: sim.dofs)")
    p.add_argument(
        "--controller", default="all", help=f"one of {','.join(LAW_NAMES)}, a comma list or all"
    )
    p.add_argument("--duration", type=float, help="simulated seconds (default: sim.duration_s)")
    p.add_argument("--rate", type=float, help="control rate [Hz] (default: control.rate_hz)")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.add_argument(
        "--out",
        type=Path,
        help="write CSV time series, PNG (300 dpi) and PDF figures here (default: none)",
    )
    add_quiet(p)
    p.set_defaults(func=run)


def _split(value: str | None, allowed: tuple[str, ...], what: str) -> list[str] | None:
    if value is None:
        return None
    if value.strip().lower() == "all":
        return list(allowed)
    items = [v.strip() for v in value.split(",") if v.strip()]
    bad = [v for v in items if v not in allowed]
    if bad or not items:
        raise ValueError(f"unknown {what} {', '.join(bad) or value!r}; use {', '.join(allowed)}")
    return items


def run_sim(
    cfg: RovdConfig,
    dofs: list[str],
    laws: list[Law],
    duration: float,
    rate_hz: float,
    record: bool,
    progress: Progress | None = None,
) -> SimResult:
    """All ``laws`` x ``dofs`` as one vectorized batch (trial axis = law); ``progress`` is told
    the simulated time as it goes."""
    controls = [cfg.sim_control(d) for d in dofs]
    controller = controller_from_config(controls, [cfg.vehicle.model[d] for d in dofs], laws)
    plant = plant_from_models([cfg.sim_plant(d) for d in dofs])
    init = [cfg.sim.initial.get(d) for d in dofs]  # type: ignore[call-overload]
    x0 = np.array([0.0 if s is None else s.x for s in init])
    v0 = np.array([0.0 if s is None else s.v for s in init])
    missing = [d for d in dofs if d not in cfg.trajectory]
    if missing:
        raise ValueError(f"no trajectory configured for {', '.join(missing)}")
    reference = reference_from_specs([cfg.trajectory[d] for d in dofs], list(x0))  # type: ignore[index]
    limits = [c.tau_limit for c in controls]
    tau_limit = (
        None
        if all(lim is None for lim in limits)
        else np.array([np.inf if lim is None else lim for lim in limits])
    )
    return simulate(
        plant,
        controller,
        reference,
        duration=duration,
        rate_hz=rate_hz,
        x0=x0,
        v0=v0,
        substeps=cfg.sim.substeps,
        tau_limit=tau_limit,
        freeze_on_saturation=cfg.sim.freeze_adaptation_on_saturation,
        record=record,
        progress=None if progress is None else progress.update,
    )


def summary(res: SimResult, dofs: list[str], laws: list[Law]) -> list[dict[str, Any]]:
    rows = []
    for i, law in enumerate(laws):
        for j, dof in enumerate(dofs):
            rows.append(
                {
                    "controller": law.label,
                    "dof": dof,
                    "x_err": float(res.x_err[i, j]),
                    "v_err": float(res.v_err[i, j]),
                    "psi_final": [float(p) for p in res.psi_final[i, j]],
                    "saturated_fraction": float(res.saturated_fraction[i, j]),
                    "units": {
                        "x_err": "rad" if dof == "x4" else "m",
                        "v_err": "rad/s" if dof == "x4" else "m/s",
                        "psi_final": ["m", "d_q", "d_l", "b"],
                    },
                }
            )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    psi_head = " ".join(f"{h:>9}" for h in ("m̂", "d̂_q", "d̂_l", "b̂"))
    head = f"{'DOF':<4} {'controller':<10} {'X_err':>10} {'V_err':>10}   {psi_head}"
    lines = [head, "-" * len(head)]
    for r in rows:
        ux, uv = r["units"]["x_err"], r["units"]["v_err"]
        psi = " ".join(f"{p:9.4g}" for p in r["psi_final"])
        lines.append(
            f"{r['dof']:<4} {r['controller']:<10} {r['x_err']:10.5f} {r['v_err']:10.5f}   {psi}"
            f"   [{ux}, {uv}]"
        )
    return "\n".join(lines)


def write_outputs(
    out: Path, cfg: RovdConfig, res: SimResult, dofs: list[str], laws: list[Law]
) -> None:
    from rovd.analysis import plots  # matplotlib only when figures are asked for

    out.mkdir(parents=True, exist_ok=True)
    names = [law.label for law in laws]
    cols = ("x_d", "v_d", "a_d", "x_p", "v_p", "tau", "tau_ff", "tau_p", "tau_d")
    for i, law in enumerate(laws):
        for j, dof in enumerate(dofs):
            s = {k: res.series[k][:, i, j] for k in cols}
            s["psi"] = res.series["psi"][:, i, j, :]
            tag = f"{dof}_{law.name}"
            table = np.column_stack([res.t, *(s[k] for k in cols), s["psi"]])
            header = ",".join(("t", *cols, "m_hat", "d_q_hat", "d_l_hat", "b_hat"))
            np.savetxt(out / f"sim_{tag}.csv", table, delimiter=",", header=header, comments="")
            title = f"{law.label} controller, DOF {dof}"
            plots.tracking_figure(out / f"tracking_{tag}.png", title, dof, res.t, s)
            if law in (Law.AEL, Law.ANL, Law.EANL):
                truth = cfg.sim_plant(dof).psi
                plots.estimates_figure(out / f"estimates_{tag}.png", title, dof, res.t, s, truth)
    for j, dof in enumerate(dofs):
        plots.bar_figure(
            out / f"errors_{dof}.png",
            f"Tracking error norms, DOF {dof}",
            dof,
            names,
            res.x_err[:, j],
            res.v_err[:, j],
        )


def run(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.config, args.overlay)
        dofs = _split(args.dof, DOFS, "DOF") or list(cfg.sim.dofs)
        laws = [Law.parse(n) for n in _split(args.controller, LAW_NAMES, "controller") or []]
        duration = cfg.sim.duration_s if args.duration is None else args.duration
        rate = cfg.control.rate_hz if args.rate is None else args.rate
        if not (duration > 0 and rate > 0):
            raise ValueError("--duration and --rate must be > 0")
        with Progress("rovd sim", duration, "s simulated", quiet=args.quiet) as prog:
            res = run_sim(cfg, dofs, laws, duration, rate, args.out is not None, prog)
    except (ConfigError, ValueError) as e:
        return config_error("rovd sim", e)
    rows = summary(res, dofs, laws)
    if args.out is not None:
        write_outputs(args.out, cfg, res, dofs, laws)
        (args.out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(format_table(rows))
        if args.out is not None:
            print(f"\nwrote CSV and PNG files to {args.out}/")
    return 0
