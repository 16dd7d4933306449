"""Bench experiments: ``rov-hil run`` and ``rovd run`` as two processes, then the norms.

Inside a private network namespace (``rovd.hil.netns``) the bench and the daemon talk CAN over
``udp_multicast`` on loopback and sensor bytes over pseudo-terminals. One *trial* is one
controller law on the selected DOFs: the DOFs in ``traj`` follow their Table VI sinusoid, the
others hold station, all enabled together (bumpless) once the sensors are fresh.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from rovd import DOFS
from rovd.cli.argtypes import controller, dof_list, positive
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.config import ConfigError
from rovd.config.locate import BENCH

from .. import netns
from ..config import config_paths, load_hil_config, parse_fault
from ..metrics import horizontal_move, norms_table, read_csv, station_rms, tracking_norms

PY = sys.executable


@dataclass
class Trial:
    controller: str
    traj: list[str]
    duration: float
    out: Path
    faults: list[str] = field(default_factory=list)
    # None: the one lookup (rovd.config.locate) for the bench's config, and the vehicle config
    # that the bench's names.
    hil_config: str | None = None
    vehicle_config: str | None = None
    rate_hz: float | None = None
    extra_rovd: list[str] = field(default_factory=list)
    bench_quiet: bool = True  # no progress lines from the bench (a bench older than the flag: off)
    # The bench outlives the daemon's run by this much [s]: room for the daemon's start-up.
    bench_margin_s: float = 30.0
    bench_start_s: float = 20.0  # [s] bound on the bench writing its overlay
    daemon_margin_s: float = 60.0  # [s] the daemon is killed this long after its run should end


REALTIME = """[daemon.realtime]
sched_fifo_priority = 40   # the bench's normal-priority work cannot preempt the loop
mlockall = true
"""


def _hold_overlay(trial: Trial) -> str:
    # Each trial's daemon gets its own command/telemetry sockets, so trials, the demo and a
    # daemon already running on this machine never meet on one ipc path.
    sock = trial.out.resolve()
    lines = [
        REALTIME,
        "[ops]",
        f'command_endpoint = "ipc://{sock}/command.sock"',
        f'telemetry_endpoint = "ipc://{sock}/telemetry.sock"',
        "",
    ]
    for d in DOFS:
        if d not in trial.traj:
            lines += [f"[trajectory.{d}]", 'kind = "hold"', ""]
    if trial.rate_hz:
        lines += ["[control]", f"rate_hz = {trial.rate_hz}", ""]
    return "\n".join(lines)


def proc_alive(proc: subprocess.Popen) -> bool:
    """True while ``proc`` runs; unlike ``poll`` it does not reap, so its CPU use stays readable."""
    if proc.returncode is not None:
        return False
    try:
        os.kill(proc.pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{proc.pid}/stat") as f:
        return f.read().split(") ", 1)[1][0] != "Z"


def _wait_cpu(proc: subprocess.Popen, timeout: float) -> tuple[int, float]:
    """Wait for ``proc`` (killing it after ``timeout`` s); exit code and CPU seconds used."""
    deadline = time.monotonic() + timeout
    while True:
        if proc.returncode is not None:  # already reaped by poll(): its usage is gone
            return proc.returncode, float("nan")
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, usage.ru_utime + usage.ru_stime
        if time.monotonic() > deadline:
            proc.kill()
        time.sleep(0.05)


def cpu_seconds(pid: int) -> float:
    """User + system CPU [s] that process ``pid`` (all its threads) has used so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().split(") ", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class SteadyCpu(threading.Thread):
    """CPU use of processes in the loop's steady state, not their start-up: from ``settle_s``
    after the daemon's "control loop at" line in ``log_path`` for ``length_s`` seconds.

    A whole-process figure (rusage at exit) also counts the imports and the start-up, a few
    seconds of CPU that would dominate a short trial's percentage."""

    def __init__(self, pids: dict[str, int], log_path: Path, settle_s: float, length_s: float):
        super().__init__(daemon=True, name="steady-cpu")
        self.pids, self.log_path = pids, log_path
        self.settle_s, self.length_s = settle_s, length_s
        self.percent: dict[str, float] = {}

    def run(self) -> None:
        deadline = time.monotonic() + 60.0
        while "control loop at" not in self.log_path.read_text(errors="replace"):
            if time.monotonic() > deadline:
                return
            time.sleep(0.05)
        time.sleep(self.settle_s)
        try:
            t0, c0 = time.monotonic(), {k: cpu_seconds(p) for k, p in self.pids.items()}
            time.sleep(self.length_s)
            t1, c1 = time.monotonic(), {k: cpu_seconds(p) for k, p in self.pids.items()}
        except (OSError, IndexError, ValueError):
            return  # a process ended first: no figure rather than a wrong one
        self.percent = {k: 100.0 * (c1[k] - c0[k]) / (t1 - t0) for k in self.pids}


def run_trial(trial: Trial, approach_s: float = 15.0) -> dict:
    """Run bench + daemon for one trial; returns norms, exit codes and file paths.

    The daemon runs for ``approach_s + duration`` seconds so that ``duration`` seconds of
    trajectory follow the bumpless approach.
    """
    out = trial.out
    out.mkdir(parents=True, exist_ok=True)
    overlay = out / "hil-overlay.toml"
    overlay.unlink(missing_ok=True)
    (out / "trial-overlay.toml").write_text(_hold_overlay(trial))
    run_for = approach_s + trial.duration
    # Absolute: the two processes must not depend on the working directory.
    hil_config, vehicle_config = config_paths(trial.hil_config, trial.vehicle_config)
    hil_cmd = [
        PY,
        "-m",
        "rovd.hil.cli",
        "run",
        "--config",
        str(hil_config),
        "--overlay-out",
        str(overlay),
        "--truth-log",
        str(out / "truth.csv"),
        "--duration",
        str(run_for + trial.bench_margin_s),
        "--sched-fifo",
        "30",  # below the daemon's 40: the emulated hardware is not slowed by CPU load
        *(["--quiet"] if trial.bench_quiet else []),
    ]
    for f in trial.faults:
        hil_cmd += ["--fault", f]
    with open(out / "hil.log", "w") as hil_log:
        bench = subprocess.Popen(hil_cmd, stdout=hil_log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + trial.bench_start_s
            while not overlay.exists():
                if not proc_alive(bench) or time.monotonic() > deadline:
                    raise RuntimeError(f"bench did not start: see {out / 'hil.log'}")
                time.sleep(0.05)
            rovd_cmd = [
                PY,
                "-m",
                "rovd.cli",
                "run",
                "--config",
                str(vehicle_config),
                "--overlay",
                str(overlay),
                "--overlay",
                str(out / "trial-overlay.toml"),
                "--log",
                str(out / "run.csv"),
                "--run-for",
                str(run_for),
                "--enable",
                ",".join(DOFS),
                "--controller",
                trial.controller,
                *trial.extra_rovd,
            ]
            t_start = time.monotonic()
            with open(out / "rovd.log", "w") as rlog:
                daemon = subprocess.Popen(rovd_cmd, stdout=rlog, stderr=subprocess.STDOUT)
                steady = SteadyCpu(
                    {"rovd": daemon.pid, "bench": bench.pid},
                    out / "rovd.log",
                    settle_s=approach_s,
                    length_s=max(trial.duration - 1.0, 0.5),
                )
                steady.start()
                rc, rovd_cpu = _wait_cpu(daemon, run_for + trial.daemon_margin_s)
                steady.join(timeout=1.0)
            wall = time.monotonic() - t_start
            time.sleep(0.3)  # let the bench log the amplifiers' state after the daemon left
        finally:
            if proc_alive(bench):
                bench.send_signal(signal.SIGTERM)
            bench_rc, bench_cpu = _wait_cpu(bench, 10)
    if not (out / "run.csv").exists():
        tail = (out / "rovd.log").read_text().splitlines()[-5:]
        raise RuntimeError(f"rovd exited {rc} without a run log:\n" + "\n".join(tail))
    run = read_csv(out / "run.csv")
    truth = read_csv(out / "truth.csv")
    return {
        "cpu_s": {"rovd": rovd_cpu, "bench": bench_cpu},
        "wall_s": wall,
        "cpu_steady_percent": dict(steady.percent),
        "controller": trial.controller,
        "rovd_rc": rc,
        "bench_rc": bench_rc,
        "norms": tracking_norms(run, truth),
        # every DOF holding (``--traj none``): the hold's RMS after 10 s of settling
        "station_rms": station_rms(run, truth, after_s=10.0) if not trial.traj else {},
        "fault_moves": [_fault_move(f, truth) for f in trial.faults],
        "out": str(out),
        "final_truth_currents": [float(truth[k][-1]) for k in truth if k.startswith("i")],
        "bench": bench_summary(out / "hil.log"),
    }


def _fault_move(spec: str, truth: dict) -> dict:
    """How far the true vehicle moved horizontally over a fault and the 15 s after it, from
    where it was when the fault began, beside the same span just before it (the hold's own
    wander): what a sensor fault cost the vehicle."""
    f = parse_fault(spec)
    span = (f.get("duration_s") or 0.0) + 15.0
    t0 = f["start_s"]
    return {
        "fault": spec,
        "span_s": span,
        "move_m": horizontal_move(truth, t0, span),
        "before_m": horizontal_move(truth, t0 - span, span),
    }


def bench_summary(hil_log: Path) -> dict:
    """The bench's own stop line (ticks, missed, frames, ``amplifier_stalls_s``: gaps in the
    emulated drives' thread, during which they sent nothing); empty if it never got there."""
    for line in reversed(hil_log.read_text(errors="replace").splitlines()):
        if line.startswith('{"stopped"'):
            try:
                return json.loads(line)
            except ValueError:
                break
    return {}


def fault_spec(text: str) -> str:
    """A ``type=`` for ``--fault``: ``text`` if ``rov-hil run --fault`` takes it (the bench
    parses it again), else the one-line reason."""

    try:
        parse_fault(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def result_table(res: dict) -> str:
    """A trial's result for people: exit codes, wall and CPU time, the norms with units."""
    cpu, steady = res["cpu_s"], res["cpu_steady_percent"]
    lines = [
        f"{res['controller']}: rovd exit {res['rovd_rc']}, bench exit {res['bench_rc']}, "
        f"{res['wall_s']:.1f} s wall",
        f"CPU: rovd {cpu['rovd']:.1f} s, bench {cpu['bench']:.1f} s"
        + "".join(f"; steady {k} {v:.0f} %" for k, v in steady.items()),
        *norms_table(res["norms"]),
        *(
            [
                "station keeping, RMS against the truth: "
                + ", ".join(f"{k} {v:.4f}" for k, v in res["station_rms"].items())
            ]
            if res.get("station_rms")
            else []
        ),
        *(
            f"{m['fault']}: the truth moved {m['move_m']:.4f} m in {m['span_s']:g} s "
            f"({m['before_m']:.4f} m in the {m['span_s']:g} s before)"
            for m in res.get("fault_moves", [])
        ),
        f"logs and result.json in {res['out']}",
    ]
    return "\n".join(lines)


PROG = "python -m rovd.hil.experiments.trial"


def _traj(text: str) -> list[str]:
    """``--traj``: a DOF list as ``dof_list``, or ``none`` (station keeping on every DOF)."""
    return [] if text.strip().lower() == "none" else dof_list(text)


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog=PROG,
        description="One bench trial: rov-hil run and rovd run as two processes, the norms "
        "against the bench's truth.",
        epilog=exit_help(
            e0="done (OUT/result.json has the daemon's exit code)",
            e1="the trial could not run (see OUT/hil.log, OUT/rovd.log)",
            e2="bad command line or config, or no private network namespace here",
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--controller", type=controller, default="NL", help="the law of every DOF (PD ... EANL)"
    )
    p.add_argument(
        "--traj",
        type=_traj,
        default="x1",
        help="DOFs on their Table VI sinusoid, a comma list or all; the others hold; none: "
        "every DOF holds station (the result adds the hold's RMS against the truth)",
    )
    p.add_argument(
        "--duration",
        type=positive("seconds"),
        default=30.0,
        help="seconds of trajectory after the bumpless approach",
    )
    p.add_argument("--out", type=Path, default=Path("out/experiment"), help="logs and results")
    p.add_argument("--hil-config", help=f"the bench's config ({BENCH.help})")
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        type=fault_spec,
        help="KIND:TARGET@START[+DURATION], as rov-hil run --fault (repeatable)",
    )
    p.add_argument(
        "--json", action="store_true", help="print the result as JSON (as OUT/result.json)"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m rovd.hil.experiments.trial --controller NL --traj x1 --duration 30``."""
    args = build_parser().parse_args(argv)
    try:
        bench, _ = load_hil_config(args.hil_config)
    except ConfigError as e:
        return config_error(PROG, e)
    code = netns.reexec_inside(
        "rovd.hil.experiments.trial",
        sys.argv[1:] if argv is None else argv,
        bench.can.interface,
    )
    if code is not None:
        return code
    trial = Trial(
        args.controller, args.traj, args.duration, args.out, args.fault, hil_config=args.hil_config
    )
    try:
        res = run_trial(trial)
    except RuntimeError as e:  # the bench did not start, the daemon left no run log
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    (args.out / "result.json").write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps(res, indent=2) if args.json else result_table(res))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
