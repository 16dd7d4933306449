"""One experiment case on the two-process bench in real time (``rovd.hil.experiments.trial``).

The case's gains, trajectory and (for Table X) controller model go to ``rovd run`` as one more
config overlay; the bench keeps its own truth (the vehicle file's Table III). Differences from
lock-step, all forced by ``rovd run``'s command line: ``--controller`` sets one law for every
DOF, so the held DOFs run the case's law too; the run includes the trial's fixed 15 s approach.
The caller must already be in a private network namespace (``netns.reexec_inside``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from rovd import DOFS

from ..config import config_paths
from ..metrics import read_csv, truth_at
from .runner import UNPROJECTED, Outcome, _row
from .stability import StabilityWatch
from .trial import Trial, run_trial


def _overlay(case, path: Path) -> None:
    lines = [
        f"[control.dof.{case.dof}]",
        f"kp = {case.kp!r}",
        f"kd = {case.kd!r}",
        f"gamma = {json.dumps(list(case.gamma))}",
        f"eps = {case.eps!r}",
        f"freeze_on_saturation = {json.dumps(case.freeze)}",
        f"bumpless_enable = {json.dumps(case.bumpless)}",
        *([] if case.adapt_hold_s is None else [f"adapt_hold_s = {case.adapt_hold_s!r}"]),
        "",
        f"[trajectory.{case.dof}]",
        'kind = "sinusoid"',
        f"amplitude = {case.amplitude!r}",
        f"omega = {case.omega!r}",
        "",
    ]
    if case.model is not None:
        lines += [f"[vehicle.model.{case.dof}]"]
        lines += [f"{k} = {v!r}" for k, v in zip(("m", "d_q", "d_l", "b"), case.model, strict=True)]
    if not case.project:
        lines += ["", f"[vehicle.bounds.{case.dof}]"]
        lines += [f"{k} = {json.dumps(list(r))}" for k, r in UNPROJECTED.items()]
    path.write_text("\n".join(lines) + "\n")


def _bench_config(config: str | None, seed: int | None, out: Path) -> str | None:
    """``config`` (None: the one lookup) with another seed: a copy whose vehicle_config is
    absolute."""
    if seed is None:
        return config
    src, vehicle = config_paths(config)
    text = src.read_text()
    line = f'vehicle_config = "{vehicle}"'
    text, found = re.subn(r"^vehicle_config\s*=.*$", line, text, flags=re.M)
    if not found:  # the default, relative to the bench's file: the copy names it absolutely
        text = f"{line}\n{text}"
    text = re.sub(r"^seed\s*=.*$", f"seed = {seed}", text, flags=re.M)
    dst = out / "hil.toml"
    dst.write_text(text)
    return str(dst)


def run_case_realtime(
    case, config: str | None, duration: float, seed: int | None, out: Path
) -> Outcome:
    """Run ``case`` as bench + daemon processes for ``duration`` s of trajectory; the norms
    from the daemon's run log (estimate) and the bench's truth log."""
    out.mkdir(parents=True, exist_ok=True)
    _overlay(case, out / "case-overlay.toml")
    trial = Trial(
        case.controller,
        [case.dof],
        duration,
        out,
        hil_config=_bench_config(config, seed, out),
        extra_rovd=["--overlay", str(out / "case-overlay.toml")],
    )
    res = run_trial(trial)
    run = read_csv(out / "run.csv")
    truth = read_csv(out / "truth.csv")
    i = DOFS.index(case.dof)
    d = case.dof
    eta, _ = truth_at(truth, run["t"])
    nu = np.array([np.interp(run["t"], truth["t_mono"], truth[f"nu{k}"]) for k in range(4)])
    psi_t = eta[3]
    vd = [run[f"{x}_v_d"] for x in DOFS]
    c, s = np.cos(psi_t), np.sin(psi_t)
    vb_true = [c * vd[0] + s * vd[1], -s * vd[0] + c * vd[1], vd[2], vd[3]][i]
    trk = ((run[f"{d}_trk"] > 0) & (run["mode"] == "active")).astype(float)
    series = np.column_stack(
        [
            run["t"] - run["t"][0],
            run[f"{d}_x_d"],
            run[f"{d}_v_d"],
            run[f"{d}_x"],
            run[f"{d}_v"],
            run[f"{d}_dv"] + run[f"{d}_v"],
            eta[i],
            nu[i],
            vb_true,
            run[f"{d}_tau"],
            run[f"{d}_sat"],
            trk,
            run[f"{d}_m_hat"],
            run[f"{d}_d_q_hat"],
            run[f"{d}_d_l_hat"],
            run[f"{d}_b_hat"],
        ]
    )
    reason = None
    if (run["mode"] == "fault").any():
        reason = "daemon fault (see rovd.log)"
    else:
        watch = StabilityWatch(1.0, 1.0, 2 * np.pi / case.omega)
        on = trk > 0
        ex = (
            np.remainder(series[on, 1] - series[on, 6] + np.pi, 2 * np.pi) - np.pi
            if i == 3
            else (series[on, 1] - series[on, 6])
        )
        for t, e, ev in zip(series[on, 0], ex, series[on, 8] - series[on, 7], strict=True):
            reason = watch.update(float(t), float(e), float(ev))
            if reason:
                break
    zero = None
    if reason is not None:
        zero = all(abs(v) < 1e-9 for v in res["final_truth_currents"])
    row = _row(case, series, 0.01, reason, zero, False, res["wall_s"], -1, i == 3)
    row["seconds"] = float(trk.sum() / max(trk.size, 1) * (run["t"][-1] - run["t"][0]))
    row["seed"] = seed
    row["realtime"] = True
    return Outcome(row, series)
