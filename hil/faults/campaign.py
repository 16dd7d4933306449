"""``rov-hil faults``: run every case against the real daemon on the bench and print the table.

One bench and one daemon are reused from case to case; after each case the campaign brings the
daemon back the way an operator would (``rovctl reset`` + ``enable``) and says whether that
worked ("recovery"), restarting the daemon only when it cannot. Cases marked ``fresh`` get a
daemon of their own. Everything runs inside a private network and mount namespace (CAN as
udp_multicast on loopback only; the disk-full case mounts a small tmpfs that nobody else sees).
"""

from __future__ import annotations

import bisect
import contextlib
import itertools
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from rovd.cli.argtypes import non_negative
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.cli.progress import Progress, add_quiet
from rovd.config import ConfigError
from rovd.config.locate import BENCH

from .. import netns
from ..config import load_hil_config
from .cases import Case, FifoReader
from .cases_nav import cases_for
from .measure import Row, measure, table, verdict
from .session import Session

PY = sys.executable
TMPFS_SIZE = "6m"


def namespace_wrap(cmd: list[str]) -> list[str]:
    """``cmd`` in a new network namespace (loopback with multicast) and mount namespace."""
    return [
        "unshare",
        "-n",
        "-m",
        "--propagation",
        "private",
        "--",
        "sh",
        "-c",
        f'{netns.SETUP} && exec "$@"',
        "rov-hil-faults",
        *cmd,
    ]


_INSIDE = "ROV_HIL_FAULTS_NAMESPACE"


def reexec_inside(argv: list[str]) -> int | None:
    """Run the campaign again inside its namespaces unless this is that run already."""
    if os.environ.get(_INSIDE) and netns.in_private_namespace():
        return None
    ok, why = netns.available()
    if not ok:
        print(f"rov-hil faults: {why}", file=sys.stderr)
        return 2
    env = {**os.environ, _INSIDE: "1"}
    cmd = namespace_wrap([PY, "-m", "rovd.hil.faults.campaign", *argv])
    return subprocess.call(cmd, env=env)


# ---- keeping the daemon usable between cases ---------------------------------------------------


def thrust_check(s: Session, settle: float = 1.0) -> str:
    """Whether an "active" daemon really drives the thrusters: the bench's amplifiers."""
    time.sleep(settle)
    amps = s.amps()["amps"]
    s.poll()
    recent = [r for r in (s.truth.rows[-40:] if s.truth else [])]
    moving = any(any(a != 0.0 for a in r.applied) for r in recent)
    oe = sum(1 for a in amps.values() if a["state"] == "OPERATION ENABLED")
    if not moving:
        return f"ACTIVE AT 0 A (amps OE {oe}/{len(amps)})"
    return "" if oe == len(amps) else f"amps OE {oe}/{len(amps)}"


def recover(s: Session, case: Case | None = None) -> str:
    d = s.daemon
    if d is None or not d.alive():
        rc = None if d is None else d.rc
        s.start_daemon()
        return f"restart (exit {rc})"
    st = s.ctl.status()
    if st is None:
        s.restart_daemon()
        return "restart (no status reply)"
    if st.get("mode") == "active" and len(st.get("enabled", [])) == 4:
        bad = thrust_check(s, 0.5)
        if not bad:
            return "none needed"
        how = f"none: status active but {bad}"
    else:
        how = ""
    if st.get("mode") == "safe":
        # A safe state's holds are the operator's after the reset: back to the baseline's
        # trajectories from where the vehicle is, as an operator would start again.
        s.rovctl("reset")
        s.rovctl("disable", "all")
        how = (how + "; " if how else "") + "reset from safe"
    s.rovctl("reset")
    rc, _out = s.rovctl("enable", "all")
    if s.wait_active(6):
        bad = thrust_check(s)
        if not bad:
            return (how + "; " if how else "") + "reset+enable"
        how = (how + "; " if how else "") + f"reset+enable: {bad}"
    else:
        st = s.ctl.status() or {}
        how = (how + "; " if how else "") + f"reset+enable: {st.get('mode')} ({st.get('reason')})"
    s.restart_daemon()
    return how + "; restart"


# ---- fresh daemons for the storage cases -----------------------------------------------------


def start_for(s: Session, case: Case) -> None:
    s.stop_daemon()
    if case.name == "storage/disk-full":
        fs = s.out / "tmpfs"
        fs.mkdir(exist_ok=True)
        subprocess.run(["umount", str(fs)], capture_output=True, check=False)
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={TMPFS_SIZE}", "tmpfs", str(fs)],
            capture_output=True,
            text=True,
            check=False,
        )
        if r.returncode != 0:
            raise RuntimeError(f"cannot mount a tmpfs: {r.stderr.strip()}")
        s.start_daemon(log_path=fs / "run.csv", log={"rotate_mb": 2.0, "keep_parts": 2})
    elif case.name == "storage/slow-disk":
        d = s.out / "fifo"
        d.mkdir(exist_ok=True)
        fifo = d / "run.csv"
        fifo.unlink(missing_ok=True)
        os.mkfifo(fifo)
        copy = d / "run-copy.csv"
        s.fifo_reader = FifoReader(fifo, copy)
        # Read what the reader copied, never the pipe itself (that would take the data).
        s.start_daemon(log_path=fifo, log={"rotate_mb": 1e5}, read_path=copy)
    elif case.overlay is not None:
        path = s.out / f"case-overlay-{case.name.replace('/', '-')}.toml"
        path.write_text(case.overlay)
        s.start_daemon(extra=["--overlay", str(path)])
    else:
        s.start_daemon()


def after_fresh(s: Session, case: Case) -> None:
    s.stop_daemon()
    if case.name == "storage/disk-full":
        keep = s.out / "run-tmpfs"
        keep.mkdir(exist_ok=True)
        for f in (s.out / "tmpfs").glob("run*.csv"):
            shutil.copy(f, keep / f.name)
        subprocess.run(["umount", str(s.out / "tmpfs")], capture_output=True, check=False)
    s.start_daemon()


# ---- the campaign ----------------------------------------------------------------------------


def select(cases: list[Case], quick: bool, names: list[str]) -> list[Case]:
    if names:
        chosen = [c for c in cases if any(n == c.name or n in c.name for n in names)]
        if not chosen:
            raise SystemExit(f"rov-hil faults: no case matches {names}")
        return chosen
    return [c for c in cases if c.quick] if quick else cases


def run_case(s: Session, case: Case, period: float) -> Row:
    if case.fresh:
        start_for(s, case)
        baseline = ""
        if not s.wait_active(1) or thrust_check(s, 0.3):
            s.restart_bench()
            start_for(s, case)
            baseline = "before the case: bench restarted"
    else:
        baseline = ensure_baseline(s)
    time.sleep(0.5)  # a baseline before the fault
    runs_before = len(s.runs)
    inj = case.run(s)
    time.sleep(0.7)  # the truth log and the run log flush every 0.5 s / 0.2 s
    s.poll()
    if s.daemon is not None:
        s.daemon.alive()
    runs = s.runs[max(0, runs_before - 1) :]
    for r in runs:
        r.runlog.poll()
    row = measure(s, case, inj, runs, period)
    if case.fresh:
        after_fresh(s, case)
        row.recovery = "fresh daemon for the case; restarted after"
    else:
        row.recovery = recover(s, case)
    if baseline:
        row.notes["baseline"] = baseline
    row.verdict = verdict(row)
    return row


def ensure_baseline(s: Session) -> str:
    """Every case starts from the same state: active, every DOF enabled, and the bench's drives
    applying current. What it took to get there, if anything (it goes into the case's notes:
    the previous case may have left the emulated hardware in a state a daemon restart does not
    clear, which is itself a finding)."""
    if s.daemon is not None and s.daemon.alive() and s.wait_active(1) and not thrust_check(s, 0.3):
        return ""
    rec = recover(s)
    if s.wait_active(1) and not thrust_check(s, 0.5):
        return f"before the case: {rec}"
    s.restart_bench()
    if s.wait_active(5) and not thrust_check(s, 0.5):
        return f"before the case: {rec}; bench restarted"
    raise RuntimeError(f"no working baseline even after a bench restart ({rec})")


def soak(s: Session, minutes: float, period: float) -> list[dict[str, Any]]:
    """Minute by minute: RSS, descriptors, lateness, warnings and faults (with their reasons),
    and the seconds in which the daemon was active and sending current while the bench's
    amplifiers applied none (status claiming more than the drives do). A fault is recovered the
    way an operator would (reset + enable) and counted, so the soak goes on controlling."""
    out = []
    t_start = time.monotonic()
    for k in range(int(minutes)):
        t0 = t_start + 60 * k
        time.sleep(max(0.0, t0 + 60 - time.monotonic()))
        s.poll()
        d = s.daemon
        assert d is not None
        rows = [r for r in d.runlog.rows if t0 <= r.t < t0 + 60]
        truth = [r for r in s.truth.rows if t0 <= r.t < t0 + 60] if s.truth else []
        late = sorted(r.lateness_us for r in rows)
        try:
            status = Path(f"/proc/{d.proc.pid}/status").read_text().splitlines()
            rss = int(next(ln.split()[1] for ln in status if ln.startswith("VmRSS")))
            fds = len(os.listdir(f"/proc/{d.proc.pid}/fd"))
        except (OSError, StopIteration):
            rss, fds = -1, -1
        lines = [ln for ts, ln in d.log.lines if t0 <= ts < t0 + 60]
        faults = [ln.split("fault: ", 1)[1][:160] for ln in lines if "fault: " in ln]
        row: dict[str, Any] = {
            "minute": k + 1,
            "rss_kb": rss,
            "fds": fds,
            "ticks": len(rows),
            "lateness_p99_ms": round(late[int(0.99 * (len(late) - 1))] / 1e3, 2) if late else None,
            "lateness_max_ms": round(late[-1] / 1e3, 2) if late else None,
            "faults": sum(1 for a, b in itertools.pairwise(rows) if b.mode == "fault" != a.mode),
            "fault_reasons": faults,
            "warnings": sum(1 for ln in lines if ln[:1] in "<WE"),
            "active_at_zero_s": round(active_at_zero(rows, truth), 2),
            "recovered": "",
        }
        if rows and rows[-1].mode != "active":
            row["recovered"] = recover(s)
        out.append(row)
        print(json.dumps(out[-1]), flush=True)
    return out


def active_at_zero(rows: list, truth: list, lag: float = 0.1, grid: float = 0.02) -> float:
    """Seconds of bench truth (on its ``grid``) at which every amplifier applied 0 A although
    the daemon, ``lag`` seconds before, was active and sending current to at least one."""
    times = [r.t for r in rows]
    n = 0
    for tr in truth:
        if any(a != 0.0 for a in tr.applied):
            continue
        i = bisect.bisect_right(times, tr.t - lag) - 1
        if i < 0 or tr.t - lag - rows[i].t > lag:
            continue  # no run-log row that recent (a gap in what was read): nothing to compare
        if rows[i].mode == "active" and any(abs(c) > 0.05 for c in rows[i].currents):
            n += 1
    return n * grid


def run_campaign(
    out: Path,
    quick: bool = False,
    names: list[str] | None = None,
    soak_minutes: float = 0.0,
    quiet: bool = False,
    config: str | None = None,
) -> dict[str, Any]:
    """Every case selected (``quick``, ``names``) and then ``soak_minutes`` of soak, on the
    bench of ``config`` (None: the one lookup, ``rovd.config.locate``)."""
    hil_cfg, vehicle_path = load_hil_config(config)
    cases = select(cases_for(hil_cfg.emulate), quick, names or [])
    from rovd.config import load_config

    period = 1.0 / load_config(vehicle_path).control.rate_hz
    s = Session(out, hil_config=config, can_channel=hil_cfg.can.channel)
    rows: list[Row] = []
    t_start = time.monotonic()
    current = ""
    prog = Progress("rov-hil faults", len(cases), "cases", quiet=quiet)
    following = contextlib.ExitStack()  # the progress line, while the cases run
    try:
        s.start_bench()
        s.start_daemon()
        following.enter_context(prog.follow(lambda: len(rows), lambda: f"running {current}"))
        for case in cases:
            current = case.name
            t = time.monotonic()
            try:
                row = run_case(s, case, period)
            except Exception as e:  # the instrument failing is a row too, never a silent gap
                row = Row(case.name, case.group, case.expect, verdict=f"ERROR: {e!r}"[:200])
                with contextlib.suppress(Exception):
                    s.restart_daemon()
            row.notes["case_s"] = round(time.monotonic() - t, 1)
            rows.append(row)
            print(
                f"{row.case:34s} {row.verdict[:60]:60s} detect={row.detect_ms} "
                f"zero={row.zero_ms} act={row.action} rec={row.recovery}",
                file=sys.stderr,
                flush=True,
            )
        following.close()
        soak_rows = soak(s, soak_minutes, period) if soak_minutes else []
    finally:
        following.close()
        s.close()
    return {
        "cases": [r.as_dict() for r in rows],
        "soak": soak_rows,
        "wall_s": round(time.monotonic() - t_start, 1),
        "quick": quick,
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = ArgumentParser(
        prog="rov-hil faults",
        description=__doc__.splitlines()[0],
        epilog=exit_help(
            e0="done (the verdicts are in the table)",
            e2="bad command line or config, or cannot run here (needs root, unshare, ip)",
        ),
        formatter_class=HelpFormatter,
    )
    add_arguments(p)
    args = p.parse_args(argv)
    try:  # a bad config is one line, here, before the namespace and the processes
        from rovd.config import load_config

        load_config(load_hil_config(args.config)[1])
    except ConfigError as e:
        return config_error("rov-hil faults", e)
    code = reexec_inside(argv)
    if code is not None:
        return code
    if shutil.which("ip") is None:
        print("rov-hil faults: needs `ip` (iproute2)", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    res = run_campaign(args.out, args.quick, args.case, args.soak_minutes, args.quiet, args.config)
    (args.out / "faults.json").write_text(json.dumps(res, indent=2, default=str) + "\n")
    rows = [Row(**{k: v for k, v in r.items()}) for r in res["cases"]]
    (args.out / "faults.md").write_text(table(rows) + "\n")
    if args.json:
        print(json.dumps(res, indent=2, default=str))
    else:
        print(table(rows))
        details = args.out / "faults.json"
        print(f"\n{len(rows)} cases in {res['wall_s']:.0f} s; details in {details}")
    return 0


def add_arguments(p: Any) -> None:
    p.add_argument("--config", help=f"the bench's config ({BENCH.help})")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--out", type=Path, default=Path("out/faults"), help="logs and results")
    p.add_argument("--quick", action="store_true", help="the short list (a few minutes)")
    p.add_argument(
        "--case", action="append", default=[], help="only these (name or part; repeatable)"
    )
    p.add_argument(
        "--soak-minutes", type=non_negative("minutes"), default=0.0, help="then soak this long"
    )
    add_quiet(p)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
