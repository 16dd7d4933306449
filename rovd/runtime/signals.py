"""What the daemon does on each signal: the one table (docs/RELIABILITY.md prints it).

A signal whose default action ends or stops the process would leave the last setpoint on the
amplifiers until their own command timeout. So every such signal that can be caught is: the ones
meant to stop the daemon stop it the orderly way (zero current on every amplifier, amplifiers
out of operation, run log closed, summary line), after a line in the log naming the signal.

- ``CLEAN_STOP`` (SIGTERM, SIGINT): a requested stop; exit status 0.
- ``FAILURE_STOP``: a stop nobody should have asked for (SIGQUIT, SIGABRT from systemd's
  watchdog, SIGXCPU from RLIMIT_RTTIME/RLIMIT_CPU, SIGUSR1/2, SIGALRM, the profiling timers,
  SIGIO, SIGPWR, real-time signals): logged at WARNING; exit status 128 + the signal's number,
  as if the signal had killed the process, so ``Restart=on-failure`` still applies.
- ``RELOAD`` (SIGHUP): logged at WARNING and otherwise ignored. Nothing is reloaded while the
  vehicle may be under control: gains, laws and estimates change through the command interface
  (ramped, validated); a config change takes a restart. ``systemctl reload`` sends it
  (``ExecReload=`` in systemd/rovd.service) and so does harmlessly nothing.
- ``IGNORED`` (SIGPIPE, SIGXFSZ; SIGTSTP, SIGTTIN, SIGTTOU): the write that caused the first two
  fails with EPIPE/EFBIG instead and is handled where it happens (a closed socket, the run
  log's size limit); the terminal stop signals would freeze the loop with current flowing.
- ``UNCATCHABLE`` (SIGKILL, SIGSTOP) and ``SYNCHRONOUS`` (SIGSEGV, SIGBUS, SIGFPE, SIGILL,
  SIGSYS, SIGTRAP: the process itself is broken): nothing in the process can act; the
  amplifiers zero themselves when the daemon's setpoints stop (``thrusters.can.command_timeout``)
  and when its heartbeat stops (consumer heartbeat). ``faulthandler`` prints the Python stack of
  a synchronous fault to the journal.
"""

from __future__ import annotations

import asyncio
import contextlib
import faulthandler
import signal
import sys
from collections.abc import Callable

S = signal.Signals

CLEAN_STOP: tuple[S, ...] = (S.SIGTERM, S.SIGINT)
FAILURE_STOP: tuple[S, ...] = (
    S.SIGQUIT,
    S.SIGABRT,
    S.SIGUSR1,
    S.SIGUSR2,
    S.SIGALRM,
    S.SIGXCPU,
    S.SIGVTALRM,
    S.SIGPROF,
    *(getattr(S, n) for n in ("SIGIO", "SIGPWR", "SIGSTKFLT") if hasattr(S, n)),
)  # and every real-time signal, SIGRTMIN...SIGRTMAX (REALTIME_RANGE)
RELOAD: tuple[S, ...] = (S.SIGHUP,)
IGNORED: tuple[S, ...] = (S.SIGPIPE, S.SIGXFSZ, S.SIGTSTP, S.SIGTTIN, S.SIGTTOU)
UNCATCHABLE: tuple[S, ...] = (S.SIGKILL, S.SIGSTOP)
SYNCHRONOUS: tuple[S, ...] = (S.SIGSEGV, S.SIGBUS, S.SIGFPE, S.SIGILL, S.SIGSYS, S.SIGTRAP)

# Real-time signals have no name of their own in Python's enum beyond SIGRTMIN/SIGRTMAX.
REALTIME_RANGE = range(signal.SIGRTMIN, signal.SIGRTMAX + 1)


def _handled_numbers() -> list[int]:
    nums = {int(s) for s in (*CLEAN_STOP, *FAILURE_STOP)}
    nums.update(REALTIME_RANGE)
    return sorted(nums)


def signal_name(signum: int) -> str:
    """``SIGTERM``, ..., ``SIGRTMIN+3`` for the real-time ones."""
    try:
        return S(signum).name
    except ValueError:
        return f"SIGRTMIN+{signum - signal.SIGRTMIN}"


def exit_status(signum: int) -> int:
    """Exit status after a stop on ``signum``: 0 for a requested stop, 128 + n otherwise."""
    return 0 if signum in CLEAN_STOP else 128 + signum


def table() -> list[tuple[str, str]]:
    """(signals, what the daemon does) for the documentation."""
    names = ", ".join
    return [
        (
            names(s.name for s in CLEAN_STOP),
            "log (INFO), orderly stop at zero current, exit 0",
        ),
        (
            names(s.name for s in FAILURE_STOP) + ", SIGRTMIN…SIGRTMAX",
            "log (WARNING), orderly stop at zero current, exit 128 + signal number",
        ),
        (names(s.name for s in RELOAD), "log (WARNING), nothing reloaded, control goes on"),
        (
            names(s.name for s in IGNORED),
            "ignored: the write fails (EPIPE, EFBIG) and is handled there; a terminal stop "
            "would freeze the loop",
        ),
        (
            names(s.name for s in (*UNCATCHABLE, *SYNCHRONOUS)),
            "cannot be handled: the drives' command timeout and consumer heartbeat zero them",
        ),
    ]


class SignalPlan:
    """Install the table's handlers on the running loop; ``restore`` puts back what was there.

    ``on_stop(signum)`` runs on the loop for the stop signals, ``on_reload(signum)`` for SIGHUP.
    """

    def __init__(self, on_stop: Callable[[int], None], on_reload: Callable[[int], None]):
        self.on_stop = on_stop
        self.on_reload = on_reload
        self._loop: asyncio.AbstractEventLoop | None = None
        self._installed: list[int] = []
        self._ignored: dict[int, object] = {}
        self.refused: dict[str, str] = {}

    def install(self) -> None:
        loop = asyncio.get_running_loop()
        self._loop = loop
        with contextlib.suppress(Exception):  # a traceback on a fatal fault, to the journal
            faulthandler.enable(file=sys.stderr, all_threads=True)
        for signum in _handled_numbers():
            self._add(loop, signum, self.on_stop)
        for s in RELOAD:
            self._add(loop, int(s), self.on_reload)
        for s in IGNORED:
            try:
                self._ignored[int(s)] = signal.signal(s, signal.SIG_IGN)
            except (OSError, ValueError) as e:
                self.refused[s.name] = str(e)

    def _add(self, loop: asyncio.AbstractEventLoop, signum: int, cb: Callable[[int], None]) -> None:
        try:
            loop.add_signal_handler(signum, cb, signum)
            self._installed.append(signum)
        except (NotImplementedError, OSError, RuntimeError, ValueError) as e:
            self.refused[signal_name(signum)] = str(e)

    def restore(self) -> None:
        """Remove the handlers (back to the defaults) and the ignores (back to before)."""
        loop, self._loop = self._loop, None
        if loop is not None and not loop.is_closed():
            for signum in self._installed:
                with contextlib.suppress(Exception):
                    loop.remove_signal_handler(signum)
        self._installed = []
        for signum, old in self._ignored.items():
            with contextlib.suppress(Exception):
                signal.signal(signum, old)  # type: ignore[arg-type]
        self._ignored = {}
