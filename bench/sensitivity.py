"""Which bench parameters each result depends on: one parameter at a time, re-run, compare.

Each perturbation sets ONE bench parameter of ``config/hil.toml`` apart (a stated factor of its
default, or a stated value where the default is 0) and re-runs the cases of an experiment in
lock-step (default: the comparative one, shortened to 24 tracked seconds); the output is the
change of each run's X_err against the baseline, against the logged estimate (the paper's norm)
and against the truth. A last row re-runs the baseline with another noise seed: a change no
larger than that one is noise, not sensitivity. Nothing here is used to choose a default.

Run: ``.venv/bin/python bench/sensitivity.py [--experiment comparative] [--duration 24]
[--jobs 2] [--json] [--out out/sensitivity]``; ``--only NAME,...`` runs some perturbations.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rovd.hil.config import load_hil_config
from rovd.hil.experiments.runner import run_case
from rovd.hil.experiments.specs import EXPERIMENTS, Case, cases

from rovd.config.locate import BENCH


@dataclass(frozen=True)
class Perturbation:
    """``path`` (dotted, in the bench config) set to ``factor`` x its default, or to ``value``."""

    name: str
    path: str
    factor: float | None = None
    value: float | None = None

    def setting(self, base: Any) -> float:
        return base * self.factor if self.factor is not None else self.value  # type: ignore[return-value]

    def change(self, base: Any) -> str:
        how = f"x{self.factor:g}" if self.factor is not None else "set"
        return f"{base:g} → {self.setting(base):g} ({how})"


PERTURBATIONS = (
    Perturbation("SHARPS noise", "sensors.sharps.sigma_m", factor=2.0),
    Perturbation("SHARPS rate", "sensors.sharps.rate_hz", factor=0.5),
    Perturbation("SHARPS latency", "sensors.sharps.latency_s", value=0.1),
    Perturbation("depth noise", "sensors.paro.sigma_ppm_fs", factor=2.0),
    Perturbation("gyro drift", "sensors.ln200.drift_deg_per_min", factor=3.0),
    Perturbation("KVH heading noise", "sensors.kvh.heading_sigma_deg", factor=2.0),
    Perturbation("thrust lag 0.1 s", "actuators.lag_s", value=0.1),
    Perturbation("thrust lag 0.3 s", "actuators.lag_s", value=0.3),
    Perturbation("dead band", "actuators.dead_band_a", value=0.5),
    Perturbation("reverse thrust", "actuators.reverse_ratio", factor=0.8),
    Perturbation("noise seed", "seed", value=2),
)


def _get(cfg: Any, path: str) -> Any:
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def _nest(path: str, value: Any) -> dict:
    out: dict = {}
    d = out
    *parents, leaf = path.split(".")
    for p in parents:
        d = d.setdefault(p, {})
    d[leaf] = value
    return out


def _one(job: tuple[Case, str, float, dict | None]) -> dict[str, Any]:
    case, config, duration, extra = job
    return run_case(case, config, duration, bench_extra=extra).row


def _change(new: float | None, old: float | None) -> float | None:
    if new is None or old is None or old == 0:
        return None
    return (new - old) / old


def run(
    experiment: str,
    config: str | None,
    duration: float,
    jobs: int,
    only: list[str] | None = None,
) -> dict[str, Any]:
    """The baseline and every perturbation on ``experiment``'s cases; returns the rows and the
    relative change of X_err per perturbation, case and controller."""
    bench, _ = load_hil_config(config)
    todo = [p for p in PERTURBATIONS if only is None or p.name in only]
    todo_cases = cases(experiment)
    settings: list[tuple[str, str, dict | None]] = [("baseline", config or "hil.toml", None)]
    for p in todo:
        base = _get(bench, p.path)
        settings.append((p.name, f"{p.path}: {p.change(base)}", _nest(p.path, p.setting(base))))
    work = [(c, config, duration, extra) for _, _, extra in settings for c in todo_cases]
    if jobs <= 1:
        rows = [_one(w) for w in work]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            rows = list(pool.map(_one, work))
    n = len(todo_cases)
    by = {name: rows[k * n : (k + 1) * n] for k, (name, _, _) in enumerate(settings)}
    base_rows = by["baseline"]
    changes = []
    for name, what, _ in settings[1:]:
        for b, r in zip(base_rows, by[name], strict=True):
            changes.append(
                {
                    "perturbation": name,
                    "setting": what,
                    "case": r["case"],
                    "controller": r["label"],
                    "dof": r["dof"],
                    "stable": r["stable"],
                    "x_err": r["x_err"],
                    "x_err_truth": r["x_err_truth"],
                    "x_err_change": _change(r["x_err"], b["x_err"]),
                    "x_err_truth_change": _change(r["x_err_truth"], b["x_err_truth"]),
                }
            )
    return {
        "experiment": experiment,
        "duration_s": duration,
        "settings": [{"perturbation": n, "setting": w} for n, w, _ in settings],
        "baseline": base_rows,
        "changes": changes,
    }


def _f(v: float | None) -> str:
    return "—" if v is None else f"{v:.4f}"


def _pct(v: float | None) -> str:
    """A relative change: a percentage, or the factor where it more than doubled."""
    if v is None:
        return "—"
    return f"×{1 + v:.3g}" if v > 1.0 else f"{v:+.0%}"


def markdown(result: dict[str, Any]) -> str:
    """One table per case (the comparative experiment: per DOF): rows the perturbations,
    columns the runs, each cell the change of X_err against the logged estimate / against the
    truth. Bold: beyond both 10 % and three times the noise seed's change of the same cell."""
    cells = {(c["case"], c["perturbation"], c["controller"]): c for c in result["changes"]}
    names = list(dict.fromkeys(c["perturbation"] for c in result["changes"]))
    what = {s["perturbation"]: s["setting"] for s in result["settings"]}
    out: list[str] = []
    for case in dict.fromkeys(r["case"] for r in result["baseline"]):
        runs = [r for r in result["baseline"] if r["case"] == case]
        labels = [r["label"] for r in runs]
        out += [f"**{case}** ({runs[0]['dof']}; X_err change, estimate / truth)", ""]
        out += ["| perturbation | setting | " + " | ".join(labels) + " |"]
        out += ["|---|---|" + "---:|" * len(labels)]
        row = [f"{_f(r['x_err'])} / {_f(r['x_err_truth'])}" for r in runs]
        out += ["| baseline X_err | " + what["baseline"] + " | " + " | ".join(row) + " |"]
        for n in names:
            vals = []
            for lab in labels:
                cell = cells[case, n, lab]
                if not cell["stable"]:
                    vals.append("**unstable**")
                    continue
                noise = cells.get((case, "noise seed", lab))
                txt = []
                for k in ("x_err_change", "x_err_truth_change"):
                    v = cell[k]
                    ref = abs(noise[k]) if noise and noise[k] is not None else 0.0
                    big = v is not None and n != "noise seed" and abs(v) > max(0.1, 3 * ref)
                    txt.append(f"**{_pct(v)}**" if big else _pct(v))
                vals.append(" / ".join(txt))
            out.append(f"| {n} | {what[n]} | " + " | ".join(vals) + " |")
        out.append("")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench/sensitivity.py", description=__doc__.splitlines()[0])
    p.add_argument("--experiment", default="comparative", choices=list(EXPERIMENTS))
    p.add_argument("--config", help=f"the bench's config ({BENCH.help})")
    p.add_argument("--duration", type=float, default=24.0, help="tracked seconds per case")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--only", help="comma-separated perturbation names (default: all)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", type=Path, default=Path("out/sensitivity"))
    args = p.parse_args(argv)
    if not args.duration > 0 or args.jobs < 1:
        p.error("--duration must be > 0 and --jobs >= 1")
    only = args.only.split(",") if args.only else None
    known = {q.name for q in PERTURBATIONS}
    if only and not set(only) <= known:
        p.error(f"unknown perturbation {sorted(set(only) - known)}; known: {sorted(known)}")
    result = run(args.experiment, args.config, args.duration, args.jobs, only)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sensitivity.json").write_text(json.dumps(result, indent=1) + "\n")
    text = markdown(result)
    (args.out / "sensitivity.md").write_text(text + "\n")
    print(json.dumps(result, indent=1) if args.json else text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
