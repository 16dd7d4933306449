"""Markdown tables of ``rov-hil experiment`` results, for docs/RESULTS.md.

``python -m rovd.hil.experiments.report out/experiments/results.json`` prints one table per
experiment: the paper's norms against the daemon's logged estimate and against the truth, per
case, controller and DOF; an unstable run shows its reason instead of numbers.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path


def _f(v: float | None) -> str:
    return "—" if v is None else f"{v:.4f}"


def markdown(rows: list[dict]) -> str:
    by: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by[r["experiment"]].append(r)
    out = []
    for exp, rs in by.items():
        if exp == "safeguards":
            out += _safeguards(rs)
            continue
        scenarios = [r for r in rs if r.get("dof") == "x1-x4"]
        rs = [r for r in rs if r.get("dof") != "x1-x4"]
        if scenarios:
            out += _scenarios(exp, scenarios)
        if not rs:
            continue
        out += [
            f"#### {exp}",
            "",
            "| case | controller | DOF | X_err | V_err | X_err truth | V_err truth | sat. "
            "| notes |",
            "|---|---|---|---:|---:|---:|---:|---:|---|",
        ]
        for r in rs:
            sat = "—" if r.get("saturated_fraction") is None else f"{r['saturated_fraction']:.0%}"
            note = "" if r["stable"] else f"**unstable**: {r['reason']}"
            if r["stable"] and r.get("psi_final"):
                note = "Ψ̂ end " + ", ".join(f"{v:.4g}" for v in r["psi_final"])
            out.append(
                f"| {r['case']} | {r['label']} | {r['dof']} | {_f(r['x_err'])} | "
                f"{_f(r['v_err'])} | {_f(r['x_err_truth'])} | {_f(r['v_err_truth'])} | {sat} | "
                f"{note} |"
            )
        out += ["", "Units: m, m/s (x1-x3); rad, rad/s (x4). sat.: tracked ticks saturated.", ""]
    return "\n".join(out)


def _scenarios(exp: str, rs: list[dict]) -> list[str]:
    """The second vehicle's station-keeping runs: what each measured against its target."""
    out = [f"#### {exp}: station keeping and navigation faults (NL, x1-x4)", ""]
    out += ["| run | measured | target | met |", "|---|---|---|---|"]
    for r in rs:
        met = (
            "yes"
            if r.get("met") is True or (isinstance(r.get("met"), dict) and all(r["met"].values()))
            else "**no**"
        )
        if r["case"] == "station":
            t, e = r["rms_truth"], r["rms_estimate"]
            got = (
                f"RMS truth: horizontal {t['horizontal']:.4f} m, depth {t['depth']:.4f} m, "
                f"heading {t['heading']:.4f} rad (estimate: {e['horizontal']:.4f}, "
                f"{e['depth']:.4f}, {e['heading']:.4f})"
            )
            want = "< 0.05 m, 0.02 m, 0.02 rad"
        elif r["case"] == "usbl-outliers":
            got = (
                f"truth moved {r['max_move_m']:.4f} m in 20 s from the burst's start "
                f"({r['baseline_move_m']:.4f} m in the 20 s of steady hold before)"
            )
            want = f"< {r['bound_m']:g} m"
        else:
            got = (
                f"{'faulted' if r['faulted'] else 'no fault'}; degraded "
                f"{', '.join(r['degraded']) or 'none'} for {r['degraded_s']:.1f} s "
                f"({next(iter(r['degraded'].values()), '')}); drift ≤ 2σ on "
                f"{r['drift_within_2sigma_fraction']:.0%} of ticks (max {r['max_drift_m']:.3f} m"
                f" = {r['max_drift_over_sigma']:.2f} σ); estimate within 2σ "
                f"{r['estimate_within_2sigma_fraction']:.0%} (max "
                f"{r['max_estimate_error_over_sigma']:.2f} σ); back within "
                f"{r['drift_after_return_m']:.3f} m; largest step after the return: τ "
                f"{r['tau_step_after']:.2f} N, throttle {r['command_step_after']:.3f}"
            )
            want = (
                f"no fault, drift ≤ 2σ, steps ≤ the bumpless bound (τ "
                f"{r['bumpless_bound_tau']:.2f} N, throttle {r['bumpless_bound_command']:.3f})"
            )
        out.append(f"| {r['case']} | {got} | {want} | {met} |")
    return [*out, ""]


def _on(v: bool) -> str:
    return "on" if v else "**off**"


def _freeze(g: dict) -> str:
    if g["freeze_on_saturation"] and g.get("adapt_hold_s") == 0.0:
        return "on, **no hold**"
    return _on(g["freeze_on_saturation"])


def _safeguards(rs: list[dict]) -> list[str]:
    """One line per run with the safeguards it ran with and the thrusters' load from the enable
    on (peak |τ|, largest one-tick change of τ, seconds saturated, approach included)."""
    out = [
        "#### safeguards",
        "",
        "| case | run | freeze | projection | bumpless | X_err | X_err truth | V_err truth "
        "| peak \\|τ\\| | max τ step | sat. [s] | notes |",
        "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rs:
        g = r["safeguards"]
        note = "" if r["stable"] else f"**unstable**: {r['reason']}"
        if r["stable"] and r.get("psi_final"):
            note = "Ψ̂ end " + ", ".join(f"{v:.4g}" for v in r["psi_final"])
        out.append(
            f"| {r['case']} | {r['label']} | {_freeze(g)} | "
            f"{_on(g['projection'])} | {_on(g['bumpless_enable'])} | {_f(r['x_err'])} | "
            f"{_f(r['x_err_truth'])} | {_f(r['v_err_truth'])} | {r['peak_tau']:.4g} | "
            f"{r['max_tau_step']:.4g} | {r['saturated_s']:.2f} | {note} |"
        )
    out += ["", "Units: m, m/s (x1-x3); rad, rad/s (x4); τ in N (N m for x4).", ""]
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0] if argv else "out/experiments/results.json")
    print(markdown(json.loads(path.read_text())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
