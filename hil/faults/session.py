"""One bench and one daemon as two processes, and what the campaign reads of them.

The truth comes from the bench: its truth log holds the current each emulated amplifier really
applies (``t_mono``, ``i0..i4``, every 20 ms) and its control socket answers what each one is
doing now. The daemon's side comes from its run log (one row per tick: mode, enables, the
currents it commanded), its status (``rovctl status`` over the command socket) and its log
lines, each stamped with the time it appeared.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zmq
import zmq.auth

from rovd import DOFS
from rovd.runtime.logfiles import part_path

from ..config import config_paths

PY = sys.executable


def wait_until(cond: Callable[[], bool], timeout: float, step: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while True:
        if cond():
            return True
        if time.monotonic() > end:
            return False
        time.sleep(step)


# ---- files that grow while we read them ------------------------------------------------------


class LineTail:
    """Follow a text file from a thread; every complete line with the time it was seen."""

    def __init__(self, path: Path, period: float = 0.02):
        self.path = path
        self.lines: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self._period = period
        self._th = threading.Thread(target=self._run, name=f"tail-{path.name}", daemon=True)
        self._th.start()

    def _run(self) -> None:
        buf = b""
        f = None
        while not self._stop.is_set():
            if f is None:
                try:
                    f = open(self.path, "rb")  # noqa: SIM115 - closed below
                except FileNotFoundError:
                    self._stop.wait(self._period)
                    continue
            chunk = f.read()
            if chunk:
                now = time.monotonic()
                buf += chunk
                *done, buf = buf.split(b"\n")
                self.lines += [(now, ln.decode(errors="replace")) for ln in done]
            else:
                self._stop.wait(self._period)
        if f is not None:
            f.close()

    def since(self, t: float) -> list[tuple[float, str]]:
        return [(ts, ln) for ts, ln in list(self.lines) if ts >= t]

    def close(self) -> None:
        self._stop.set()
        self._th.join(1.0)


class CsvTail:
    """Follow a CSV (and, for a run log, its rotated parts); keep the columns asked for."""

    def __init__(self, path: Path, keep: Callable[[list[str]], Callable[[list[str]], Any]]):
        self.path = path
        self.part = 0
        self._keep = keep
        self._row: Callable[[list[str]], Any] | None = None
        self._f: Any = None
        self._buf = b""
        self.rows: list[Any] = []
        self.lock = threading.Lock()

    def poll(self) -> None:
        with self.lock:
            while True:
                if self._f is None:
                    try:
                        self._f = open(part_path(self.path, self.part), "rb")  # noqa: SIM115
                    except FileNotFoundError:
                        return
                    self._buf, self._row = b"", None
                chunk = self._f.read()
                nxt = part_path(self.path, self.part + 1)
                if not chunk:
                    if not nxt.exists():
                        return
                    # The writer finishes a part before it starts the next: what it added
                    # between our last read and the next part's appearing is there now.
                    chunk = self._f.read()
                    if not chunk:  # this part is finished: on to the next
                        self._f.close()
                        self._f = None
                        self.part += 1
                        continue
                self._buf += chunk
                *done, self._buf = self._buf.split(b"\n")
                for ln in done:
                    cells = ln.decode(errors="replace").split(",")
                    if self._row is None:
                        self._row = self._keep(cells)
                        continue
                    with contextlib.suppress(ValueError, IndexError):
                        self.rows.append(self._row(cells))
                # and round again: read to the end of what is there before looking further

    def close(self) -> None:
        if self._f is not None:
            self._f.close()


@dataclass
class RunRow:
    """One row of the daemon's run log, as the campaign reads it while it is written."""

    t: float
    mode: str
    enabled: tuple[int, ...]  # per DOF, 1 = enabled
    saturated: tuple[int, ...]
    missed: int
    lateness_us: float
    currents: tuple[float, ...]
    x_d: tuple[float, ...] = ()  # the reference [m, m, m, rad], world frame


def run_row_reader(head: list[str]) -> Callable[[list[str]], RunRow]:
    ix = {c: i for i, c in enumerate(head)}
    enabled = [ix[f"{d}_en"] for d in DOFS]
    saturated = [ix[f"{d}_sat"] for d in DOFS]
    cur = [ix[c] for c in head if c.startswith("i") and c[1:].isdigit()]
    xd = [ix[f"{d}_x_d"] for d in DOFS]

    def row(c: list[str]) -> RunRow:
        return RunRow(
            float(c[ix["t"]]),
            c[ix["mode"]],
            tuple(int(c[i]) for i in enabled),
            tuple(int(c[i]) for i in saturated),
            int(c[ix["missed"]]),
            float(c[ix["lateness_us"]]),
            tuple(float(c[i]) for i in cur),
            tuple(float(c[i]) for i in xd),
        )

    return row


@dataclass
class TruthRow:
    t: float  # monotonic [s]
    eta: tuple[float, ...]
    applied: tuple[float, ...]


def truth_row_reader(head: list[str]) -> Callable[[list[str]], TruthRow]:
    ix = {c: i for i, c in enumerate(head)}
    eta = [ix[f"eta{i}"] for i in range(4)]
    cur = [ix[c] for c in head if c.startswith("i") and c[1:].isdigit()]

    def row(c: list[str]) -> TruthRow:
        return TruthRow(
            float(c[ix["t_mono"]]),
            tuple(float(c[i]) for i in eta),
            tuple(float(c[i]) for i in cur),
        )

    return row


# ---- the operator's side ---------------------------------------------------------------------


@dataclass
class Keys:
    """CURVE certificates: the daemon's, the operator's (admitted) and a stranger's."""

    dir: Path

    def __post_init__(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        for name in ("server", "operator", "stranger"):
            if not (self.dir / f"{name}.key_secret").exists():
                zmq.auth.create_certificates(str(self.dir), name)

    def pair(self, name: str) -> tuple[bytes, bytes]:
        public, secret = zmq.auth.load_certificate(str(self.dir / f"{name}.key_secret"))
        assert secret is not None
        return public, secret

    @property
    def server_public(self) -> bytes:
        return self.pair("server")[0]


class Ctl:
    """Raw requests to the command socket (REQ, CURVE as the operator unless told otherwise)."""

    def __init__(self, endpoint: str, keys: Keys):
        self.endpoint = endpoint
        self.keys = keys
        self.ctx = zmq.Context()

    def socket(self, kind: int = zmq.REQ, who: str = "operator") -> zmq.Socket:
        s = self.ctx.socket(kind)
        s.setsockopt(zmq.LINGER, 0)
        s.curve_serverkey = self.keys.server_public
        s.curve_publickey, s.curve_secretkey = self.keys.pair(who)
        s.connect(self.endpoint)
        return s

    def raw(self, payload: bytes, timeout: float = 2.0, who: str = "operator") -> Any:
        """Send ``payload``; the decoded reply, ``"no reply"``, or the undecodable bytes."""
        s = self.socket(who=who)
        try:
            s.send(payload)
            if not s.poll(int(timeout * 1000)):
                return "no reply"
            data = s.recv()
            try:
                return json.loads(data)
            except ValueError:
                return data[:200]
        finally:
            s.close(linger=0)

    def request(self, body: dict[str, Any], timeout: float = 2.0) -> dict[str, Any] | None:
        r = self.raw(json.dumps(body).encode(), timeout)
        return r if isinstance(r, dict) else None

    def status(self) -> dict[str, Any] | None:
        r = self.request({"cmd": "status"})
        if r is None:
            return None
        return r.get("state", r)

    def close(self) -> None:
        self.ctx.destroy(linger=0)


# ---- the two processes -----------------------------------------------------------------------


REALTIME = """[daemon.realtime]
sched_fifo_priority = 40
mlockall = true
"""


@dataclass
class DaemonRun:
    """One start of ``rovd run``: its process, log tail and run log."""

    proc: subprocess.Popen
    log: LineTail
    runlog: CsvTail
    started: float
    log_path: Path
    ended: float | None = None
    rc: int | None = None

    def alive(self) -> bool:
        if self.proc.poll() is None:
            return True
        if self.ended is None:
            self.ended, self.rc = time.monotonic(), self.proc.returncode
        return False


@dataclass
class Session:
    """A bench process and the daemon started against it (restartable)."""

    out: Path
    # None: the one lookup (rovd.config.locate) for the bench's config, the vehicle config the
    # bench's names; made absolute, so that no process depends on the working directory.
    hil_config: str | None = None
    vehicle_config: str | None = None
    controller: str = "NL"
    bench: subprocess.Popen | None = None
    daemon: DaemonRun | None = None
    runs: list[DaemonRun] = field(default_factory=list)
    truth: CsvTail | None = None
    can_channel: str = "239.74.163.2"
    python: str = PY
    fifo_reader: Any = None

    def __post_init__(self) -> None:
        bench, vehicle = config_paths(self.hil_config, self.vehicle_config)
        self.hil_config, self.vehicle_config = str(bench), str(vehicle)
        self.out.mkdir(parents=True, exist_ok=True)
        self.keys = Keys(self.out / "keys")
        self.endpoint = f"ipc://{self.out.resolve()}/command.sock"
        self.ctl = Ctl(self.endpoint, self.keys)
        self.control = self.out / "bench.sock"
        self._bench_sock: socket.socket | None = None
        self._bench_file: Any = None

    # -- bench ---------------------------------------------------------------------------

    def start_bench(self) -> None:
        overlay = self.out / "hil-overlay.toml"
        overlay.unlink(missing_ok=True)
        truth = self.out / "truth.csv"
        cmd = [
            PY,
            "-m",
            "rovd.hil.faults.benchproc",
            "--config",
            self.hil_config,
            "--control",
            str(self.control),
            "--links",
            str(self.out / "tty"),
            "--overlay-out",
            str(overlay),
            "--truth-log",
            str(truth),
            "--sched-fifo",
            "30",
        ]
        self._hil_log = open(self.out / "hil.log", "ab")  # noqa: SIM115 - closed in close()
        self.bench = subprocess.Popen(cmd, stdout=self._hil_log, stderr=subprocess.STDOUT)
        if not wait_until(lambda: overlay.exists() or self.bench.poll() is not None, 30):
            raise RuntimeError(f"bench did not start: see {self.out / 'hil.log'}")
        if self.bench.poll() is not None:
            raise RuntimeError(f"bench exited {self.bench.returncode}: {self.out / 'hil.log'}")
        wait_until(self.control.exists, 5)
        self.truth = CsvTail(truth, truth_row_reader)

    def restart_bench(self) -> None:
        """Power-cycle the emulated hardware: daemon and bench stopped, both started again."""
        self.restart_bench_only()
        self.start_daemon()

    def restart_bench_only(self) -> None:
        """The bench power-cycled with no daemon started after it."""
        self.stop_daemon()
        self._stop_bench()
        if self.truth is not None:
            self.truth.close()
        self.start_bench()

    def bench_request(self, req: dict[str, Any], timeout: float = 2.0) -> dict[str, Any]:
        if self._bench_sock is None:
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.settimeout(timeout)
            s.connect(str(self.control))
            self._bench_sock, self._bench_file = s, s.makefile("rb")
        assert self._bench_sock is not None
        self._bench_sock.sendall((json.dumps(req) + "\n").encode())
        return json.loads(self._bench_file.readline())

    def amps(self) -> dict[str, Any]:
        return self.bench_request({"op": "amps"})

    # -- daemon --------------------------------------------------------------------------

    def overlay(self, log: dict[str, Any] | None = None) -> Path:
        srv = self.keys.dir / "server.key_secret"
        op_public = self.keys.pair("operator")[0].decode()
        lines = [
            REALTIME,
            "[ops]",
            f'command_endpoint = "{self.endpoint}"',
            f'telemetry_endpoint = "ipc://{self.out.resolve()}/telemetry.sock"',
            "",
            "[ops.curve]",
            "enabled = true",
            f'server_secret_file = "{srv}"',
            f'client_public_keys = ["{op_public}"]',
            "",
            # Yaw within +-0.3 rad: wide enough to keep the yaw thrusters working, below the
            # heading gate's false trips on larger turns (a defect with tests of its own), so
            # that what a case sees is the case's doing.
            "[trajectory.x4]",
            'kind = "sinusoid"',
            "amplitude = 0.3",
            "omega = 0.3925",
            "",
            "[daemon.log]",
        ]
        for k, v in {
            "flush_interval_s": 0.2,
            "rotate_mb": 8.0,
            "keep_parts": 4,
            **(log or {}),
        }.items():
            lines.append(f"{k} = {json.dumps(v)}")
        path = self.out / f"campaign-overlay-{len(self.runs)}.toml"
        path.write_text("\n".join(lines) + "\n")
        return path

    def start_daemon(
        self,
        log_path: Path | None = None,
        log: dict[str, Any] | None = None,
        enable: bool = True,
        wait_active: bool = True,
        extra: list[str] | None = None,
        read_path: Path | None = None,
        _retried: bool = False,
    ) -> DaemonRun:
        k = len(self.runs)
        log_path = log_path or (self.out / f"run-{k}" / "run.csv")
        log_path.parent.mkdir(parents=True, exist_ok=True)
        cmd = [
            PY,
            "-m",
            "rovd.cli",
            "run",
            "--config",
            self.vehicle_config,
            "--overlay",
            str(self.out / "hil-overlay.toml"),
            "--overlay",
            str(self.overlay(log)),
            "--log",
            str(log_path),
            "--controller",
            self.controller,
            *(["--enable", ",".join(DOFS)] if enable else []),
            *(extra or []),
        ]
        logfile = self.out / f"rovd-{k}.log"
        fh = open(logfile, "wb")  # noqa: SIM115 - the child holds it; closed with the process
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
        fh.close()
        run = DaemonRun(
            proc,
            LineTail(logfile),
            CsvTail(read_path or log_path, run_row_reader),
            time.monotonic(),
            log_path,
        )
        self.runs.append(run)
        self.daemon = run
        if wait_active and not self.wait_active(45):
            tail = " | ".join(ln for _, ln in run.log.lines[-4:])
            if not _retried:
                # The emulated vehicle may have drifted out of the envelope while nothing held
                # it (sunk below the depth band, say): power-cycle the bench once, as a crew
                # would recover the vehicle, and say so.
                print(f"bench power-cycled: daemon not active ({tail[:200]})", flush=True)
                self.restart_bench_only()
                return self.start_daemon(
                    log_path, log, enable, wait_active, extra, read_path, _retried=True
                )
            raise RuntimeError(f"daemon not active after 45 s (alive: {run.alive()}): {tail}")
        return run

    def wait_active(self, timeout: float) -> bool:
        """Until status says active with every DOF enabled (and truth shows current)."""

        def ok() -> bool:
            if self.daemon is None or not self.daemon.alive():
                return False
            st = self.ctl.status()
            return bool(st) and st.get("mode") == "active" and len(st.get("enabled", [])) == 4

        return wait_until(ok, timeout, 0.2)

    def signal_daemon(self, sig: int) -> float:
        assert self.daemon is not None
        t = time.monotonic()
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.daemon.proc.pid, sig)
        return t

    def stop_daemon(self, timeout: float = 15.0) -> int | None:
        d = self.daemon
        if d is None:
            return None
        if d.alive():
            self.signal_daemon(signal.SIGTERM)
            try:
                d.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                d.proc.kill()
                d.proc.wait(5)
        d.alive()
        d.log.close()
        self.poll()
        return d.rc

    def restart_daemon(self, **kw: Any) -> DaemonRun:
        self.stop_daemon()
        return self.start_daemon(**kw)

    def rovctl(self, *args: str, timeout: float = 2.0) -> tuple[int, str]:
        """The real client, as an operator would run it."""
        cmd = [
            PY,
            "-m",
            "rovd.cli.rovctl",
            "--endpoint",
            self.endpoint,
            "--timeout",
            str(timeout),
            "--server-key",
            str(self.keys.dir / "server.key"),
            "--client-cert",
            str(self.keys.dir / "operator.key_secret"),
            "--json",
            *args,
        ]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout + 20)
        return p.returncode, (p.stdout + p.stderr).strip()

    def poll(self) -> None:
        if self.truth is not None:
            self.truth.poll()
        if self.daemon is not None:
            self.daemon.runlog.poll()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.stop_daemon()
        self._stop_bench()
        self.ctl.close()

    def _stop_bench(self) -> None:
        if self._bench_sock is not None:
            with contextlib.suppress(OSError):
                self._bench_sock.close()
            self._bench_sock = None
        if self.bench is not None and self.bench.poll() is None:
            self.bench.send_signal(signal.SIGTERM)
            try:
                self.bench.wait(10)
            except subprocess.TimeoutExpired:
                self.bench.kill()
                self.bench.wait(5)
