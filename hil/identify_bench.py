"""Bench check of ``rovd identify``: trials on the lock-step bench, identification, NL tracking.

    rov-hil experiment identify [--dofs x1,x2,x3,x4] [--trials daemon|pd] [--out DIR] [--json]

For each DOF in turn the daemon runs an identification trial (``--trials daemon``, the
default): every DOF holds station under PD, then ``identify-mode on`` and ``identify xN
--profile P`` go through the daemon's own command path and its tick applies the vehicle
config's open-loop profile (``PROFILES``: surge, sway, heave, yaw of ``config/jhurov.toml``)
while the other DOFs keep station. ``--trials pd`` instead has PD track a sequence of
sinusoids about the start (``SCHEDULE``, scaled from Table VI). The daemon writes its ordinary
run log (``OUT/trial_xN.csv``); ``rovd identify`` reads it with the thrust from the logged
currents, ``k_t`` and the thruster geometry, and the velocity from the logged positions
(``--velocity``); the bench has Table V's sensor noise (``config/hil.toml``). The identified
parameters are compared with the bench's truth (relative errors, the validation error ``e``)
and written as an overlay (``OUT/identified.toml``). Then NL tracks Table VI's trajectories on
x1-x4 at once, with the identified model and with the true one; the check passes when the
identified model's X_err and V_err are within ``--tolerance`` (25 %) of the truth's on every
DOF.

The two commands of a real vehicle are the trial (``rovctl identify-mode on``, ``rovctl
identify xN --profile P`` with ``daemon.log`` set) and ``rovd identify LOG --config VEHICLE
--out FRAGMENT.toml``; this runs both on the bench.
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.analysis.identify import fragment_toml, identify_logs
from rovd.analysis.segments import VELOCITY_SOURCES, IdentifyError
from rovd.cli.argtypes import dof_list, non_negative, positive
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.config import ConfigError, RovdConfig, load_config
from rovd.config.locate import BENCH
from rovd.config.trajectory import SinusoidSpec
from rovd.control.allocation import Allocator
from rovd.ops.operations import Operations
from rovd.ops.sdnotify import SdNotifier
from rovd.runtime.runlog import RunLog

from .config import HilConfig, load_hil_config
from .lockstep import LockstepRun, norms
from .plant import plant_from_config

SCHEDULE: tuple[tuple[float, float], ...] = (
    (1.0, 1.0),
    (0.5, 1.7),
    (0.3, 2.2),
    (0.6, 0.6),
    (0.25, 1.0),
)
"""(amplitude, frequency) as multiples of the DOF's Table VI sinusoid. Peak speeds 0.25-1x and
peak accelerations 0.2-1.5x Table VI's: different speed-to-acceleration ratios separate m from
the drags, different speeds d_q from d_l, and the peak thrust stays within the thrusters'."""


def _with(vehicle: RovdConfig, over: dict[str, Any]) -> RovdConfig:
    return vehicle.merged(over, "the identification bench's overlay")


def excitation_trial(
    vehicle: RovdConfig, bench: HilConfig, dof: str, log_path: Path, periods: float = 2.0
) -> float:
    """One identification trial of ``dof`` (PD on every DOF, the others holding); the daemon's
    run log goes to ``log_path``. Returns the simulated duration [s]."""
    base = vehicle.trajectory[dof]
    assert isinstance(base, SinusoidSpec)
    i = DOFS.index(dof)
    centre = float(bench.plant.x0[i])
    specs = [
        SinusoidSpec(
            kind="sinusoid", amplitude=base.amplitude * c, omega=base.omega * k, offset=centre
        )
        for c, k in SCHEDULE
    ]
    times = np.cumsum([0.0] + [periods * 2 * np.pi / s.omega for s in specs])
    over = {
        "control": {"dof": {d: {"controller": "PD"} for d in DOFS}},
        "trajectory": {d: {"kind": "hold"} for d in DOFS if d != dof}
        | {dof: specs[0].model_dump()},
    }
    run = LockstepRun(_with(vehicle, over), bench, enable=list(DOFS))
    d = run.daemon
    log_path.parent.mkdir(parents=True, exist_ok=True)
    d.runlog = RunLog(log_path, d.allocator.n)
    _drive(
        run,
        float(times[-1]),
        {float(t): s for t, s in zip(times[1:-1], specs[1:], strict=True)},
        dof,
    )
    d.runlog.close()
    return float(times[-1])


def _drive(
    run: LockstepRun, duration: float, switches: dict[float, SinusoidSpec], dof: str
) -> None:
    """``LockstepRun.run``'s loop, with the DOF's trajectory switched at the given times."""
    d = run.daemon
    h = run.clock.period / run.substeps
    pending = sorted(switches.items())
    t_bench = 0.0
    for _ in range(round(duration / run.clock.period)):
        tick = run.clock.advance()
        while pending and tick.now >= pending[0][0]:
            _, spec = pending.pop(0)
            d.core.set_trajectory(dof, spec, tick.now)
        d.step(tick)
        t_bench = run.advance_bench(np.asarray(run.backend.applied), t_bench, h)


PROFILES = {"x1": "surge", "x2": "sway", "x3": "heave", "x4": "yaw"}
"""The vehicle config's identification profile per DOF (``config/jhurov.toml``)."""


class _Events(logging.Handler):
    """The daemon's identification events, as logged."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[tuple[int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        if "identification" in msg or msg.startswith("fault"):
            self.lines.append((record.levelno, msg))


def daemon_trial(
    vehicle: RovdConfig,
    bench: HilConfig,
    dof: str,
    profile: str,
    log_path: Path,
    settle_s: float = 2.0,
    after_s: float = 2.0,
    commands: Sequence[tuple[float, dict[str, Any]]] = (),
) -> dict[str, Any]:
    """An identification trial run by the daemon itself: every DOF holds station under PD (no
    model), then ``identify-mode on`` and ``identify DOF --profile PROFILE`` go through the
    daemon's command path (``Operations``: queued, applied at a tick boundary) and the
    daemon's tick runs the trial until it ends, then ``after_s`` more. ``commands``: further
    requests at given times [s] (an e-stop, a stop). The daemon's run log goes to ``log_path``.
    Returns the replies, the identification events logged and the trial's span [s]."""
    over = {
        "control": {"dof": {d: {"controller": "PD"} for d in DOFS}},
        "trajectory": {d: {"kind": "hold"} for d in DOFS},
    }
    run = LockstepRun(_with(vehicle, over), bench, enable=list(DOFS))
    d = run.daemon
    log_path.parent.mkdir(parents=True, exist_ok=True)
    d.runlog = RunLog(log_path, d.allocator.n)
    ops = Operations(d, d.cfg, notifier=SdNotifier(None))
    d.ops = ops
    replies: list[dict[str, Any]] = []
    todo = sorted(
        [
            (settle_s, {"cmd": "identify_mode", "on": True}),
            (settle_s, {"cmd": "identify", "dof": dof, "profile": profile}),
            *commands,
        ],
        key=lambda c: c[0],
    )
    events = _Events()
    logger = logging.getLogger("rovd")
    logger.addHandler(events)
    old_level = logger.level
    logger.setLevel(logging.INFO)
    h = run.clock.period / run.substeps
    t_bench, started, ended = 0.0, None, None
    limit = settle_s + vehicle.identify.profiles[profile].duration_s + 10.0
    try:
        while True:
            tick = run.clock.advance()
            while todo and tick.now >= todo[0][0]:
                ops.submit(json.dumps(todo.pop(0)[1]).encode(), replies.append)
            d.step(tick)
            if started is None and d.core.trial is not None:
                started = tick.now
            if started is not None and ended is None and d.core.trial is None:
                ended = tick.now
            if (ended is not None and tick.now >= ended + after_s and not todo) or (
                tick.now > limit
            ):
                break
            t_bench = run.advance_bench(np.asarray(run.backend.applied), t_bench, h)
    finally:
        logger.removeHandler(events)
        logger.setLevel(old_level)
        d.runlog.close()
    return {"replies": replies, "events": events.lines, "started_t": started, "ended_t": ended}


def nl_norms(vehicle: RovdConfig, bench: HilConfig, duration: float) -> dict[str, dict[str, float]]:
    """NL on Table VI's trajectories, x1-x4 at once, against the bench's truth."""
    over = {"control": {"dof": {d: {"controller": "NL"} for d in DOFS}}}
    run = LockstepRun(_with(vehicle, over), bench, enable=list(DOFS))
    return norms(run.run(duration))


def build_parser() -> ArgumentParser:
    p = ArgumentParser(
        prog="rov-hil experiment identify",
        description=__doc__.splitlines()[0],
        epilog=exit_help(
            e0="every DOF passed",
            e1="a DOF failed, or a trial did not run",
            e2="bad command line or config",
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--config", help=f"the bench's config ({BENCH.help})")
    p.add_argument(
        "--dofs", type=dof_list, default="x1,x2,x3,x4", help="DOFs to identify, a comma list"
    )
    p.add_argument(
        "--method", choices=("lsq", "adaptive"), default="lsq", help="rovd identify's fit"
    )
    p.add_argument(
        "--trials",
        choices=("daemon", "pd"),
        default="daemon",
        help="daemon: the vehicle config's identification profiles run by the daemon "
        "(identify-mode on, identify DOF --profile, open-loop thrust); pd: PD tracking "
        "sinusoids about the start (SCHEDULE)",
    )
    p.add_argument(
        "--velocity",
        choices=VELOCITY_SOURCES,
        default="positions",
        help="the velocity the fit uses: differentiated positions or the daemon's estimate",
    )
    p.add_argument("--out", default="out/identify", help="trial logs and the overlay go here")
    p.add_argument(
        "--nl-duration", type=positive("seconds"), default=60.0, help="NL check [simulated s]"
    )
    p.add_argument(
        "--tolerance",
        type=non_negative(),
        default=0.25,
        help="allowed NL degradation (fraction of the norms with the true model)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    dofs = args.dofs
    try:
        bench, vehicle_path = load_hil_config(args.config)
        base = load_config(vehicle_path)
    except ConfigError as e:
        return config_error("rov-hil experiment identify", e)
    truth_lumped = plant_from_config(bench, base).lp
    true_rows = {
        d: dict(
            zip(
                ("m", "d_q", "d_l", "b"),
                (float(x) for x in _physical(truth_lumped, i)),
                strict=True,
            )
        )
        for i, d in enumerate(DOFS)
    }
    # The vehicle as it knows itself: the bench's truth (so "NL with the truth" is exactly that).
    vehicle = _with(base, {"vehicle": {"model": true_rows}})
    out = Path(args.out)
    logs = {}
    results: dict[str, Any] = {}
    trials: dict[str, Any] = {}
    for d in dofs:
        log = out / f"trial_{d}.csv"
        if args.trials == "daemon":
            r = daemon_trial(vehicle, bench, d, PROFILES[d], log)
            trials[d] = {"profile": PROFILES[d], "events": [m for _, m in r["events"]]}
            if not all(x["ok"] for x in r["replies"]) or r["ended_t"] is None:
                print(f"identify_bench: the {d} trial did not run: {r}", file=sys.stderr)
                return 1
        else:
            excitation_trial(vehicle, bench, d, log)
        logs[d] = log
        try:
            results |= identify_logs(
                [log],
                [d],
                args.method,
                allocator=Allocator(vehicle.thrusters),
                velocity=args.velocity,
            )
        except IdentifyError as e:
            print(f"identify_bench: {e}", file=sys.stderr)
            return 1
    fragment = out / "identified.toml"
    fragment.write_text(fragment_toml(results, f"identified on the bench ({args.method})"))
    report: dict[str, Any] = {
        "method": args.method,
        "trials": args.trials,
        "velocity": args.velocity,
        "fragment": str(fragment),
        "dofs": {},
    }
    ident_vehicle = _with(
        vehicle,
        {
            "vehicle": {
                "model": {
                    d: {k: r["params"][k]["value"] for k in true_rows[d]}
                    for d, r in results.items()
                }
            }
        },
    )
    nl_true = nl_norms(vehicle, bench, args.nl_duration)
    nl_ident = nl_norms(ident_vehicle, bench, args.nl_duration)
    ok = True
    for d in dofs:
        r = results[d]
        true = true_rows[d]
        rel = {
            k: (r["params"][k]["value"] - true[k]) / abs(true[k]) if true[k] != 0 else None
            for k in true
        }
        ratio = {
            n: nl_ident[d][n] / nl_true[d][n] if nl_true[d][n] > 0 else None
            for n in ("x_err", "v_err")
        }
        passed = all(v is not None and v <= 1.0 + args.tolerance for v in ratio.values())
        ok &= passed
        report["dofs"][d] = {
            "identified": {k: r["params"][k] for k in true},
            "true": true,
            "relative_error": rel,
            "e_fit": r["e_fit"],
            "e_holdout": r["e_holdout"],
            "nl_true": nl_true[d],
            "nl_identified": nl_ident[d],
            "nl_ratio": ratio,
            "pass": passed,
            "log": str(logs[d]),
            **({"trial": trials[d]} if d in trials else {}),
        }
    report["pass"] = ok
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_table(report))
    return 0 if ok else 1


def _physical(lumped: Any, i: int) -> tuple[float, float, float, float]:
    m = 1.0 / float(lumped.alpha[i])
    return m, -float(lumped.beta[i]) * m, -float(lumped.mu[i]) * m, -float(lumped.nu[i]) * m


def _table(report: dict[str, Any]) -> str:
    lines = [f"identified ({report['method']}) vs the bench's truth; overlay {report['fragment']}"]
    lines.append(
        f"{'DOF':<4} {'param':<4} {'identified':>12} {'±95%':>10} {'true':>12} {'rel err':>9}"
    )
    for d, r in report["dofs"].items():
        for k, t in r["true"].items():
            idv = r["identified"][k]
            rel = r["relative_error"][k]
            ci = 1.96 * idv["std"] if "std" in idv else float("nan")
            lines.append(
                f"{d:<4} {k:<4} {idv['value']:12.5g} {ci:10.2g} {t:12.5g} "
                f"{(f'{100 * rel:8.2f}%' if rel is not None else '       -')}"
            )
        eh = r["e_holdout"]
        lines.append(f"     e_fit {r['e_fit']:.4g}, e_held-out {eh if eh is None else f'{eh:.4g}'}")
    lines.append(
        f"{'DOF':<4} {'NL X_err true':>14} {'identified':>11} {'ratio':>6} "
        f"{'V_err true':>11} {'identified':>11} {'ratio':>6}  pass"
    )
    for d, r in report["dofs"].items():
        a, b, q = r["nl_true"], r["nl_identified"], r["nl_ratio"]
        lines.append(
            f"{d:<4} {a['x_err']:14.5f} {b['x_err']:11.5f} {q['x_err']:6.3f} "
            f"{a['v_err']:11.5f} {b['v_err']:11.5f} {q['v_err']:6.3f}  {r['pass']}"
        )
    lines.append("PASS" if report["pass"] else "FAIL")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
