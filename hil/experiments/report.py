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
