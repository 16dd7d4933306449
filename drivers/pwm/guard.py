"""The neutral guard: a tiny process that writes neutral pulses when rovd's process ends or its
setpoints stop coming.

A PWM output keeps its last pulse for as long as the chip is powered: an ESC has no command
timeout of its own to fall back on (a CAN drive has one, ``thrusters.can.command_timeout``).
rovd writes neutral on every way out it sees (stop, an exception, ``atexit``), but not when it
is killed (SIGKILL, the OOM killer, a crash in C) or hangs. This process is the way out for
those: started by the backend with a pipe on its standard input, it reads it. The backend
writes a byte to the pipe with every setpoint vector; when none came for ``TIMEOUT`` seconds
(a stalled or hung loop) the guard writes neutral once, as a drive's command timeout zeroes
its current, and the next setpoint takes over again. The kernel closes the pipe whenever
rovd's process ends, however it ends, and the guard then writes neutral and exits.

Standard library only, run by path (``python -I -S guard.py TIMEOUT NEUTRAL_NS DUTY_PATH...``,
``TIMEOUT`` ≤ 0: only at the end) so that it starts in a few tens of milliseconds and imports
nothing of rovd. It ignores SIGINT, SIGTERM and SIGHUP (its own session, too): a terminal's
Ctrl-C or systemd's stop reach rovd, whose end the guard follows.
"""

from __future__ import annotations

import os
import select
import signal
import sys


def neutral_all(neutral_ns: int, paths: list[str]) -> int:
    """Write ``neutral_ns`` to every ``duty_cycle`` file; how many writes failed."""
    failed = 0
    data = str(neutral_ns).encode("ascii")
    for path in paths:
        try:
            fd = os.open(path, os.O_WRONLY | os.O_TRUNC)
            try:
                os.write(fd, data)
            finally:
                os.close(fd)
        except OSError:
            failed += 1  # a chip gone with its process: nothing left to stop here
    return failed


def main(argv: list[str]) -> int:
    """Neutral on every path after a silence of ``TIMEOUT`` once setpoints came, and when
    standard input ends (then exit); 0, or 1 if the last writes failed."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    timeout, neutral_ns, paths = float(argv[0]), int(argv[1]), argv[2:]
    wait = timeout if timeout > 0 else None
    commanding = False  # a setpoint came since the last neutral written here
    while True:
        try:
            ready, _, _ = select.select([0], [], [], wait if commanding else None)
            if not ready:
                neutral_all(neutral_ns, paths)  # the setpoints stopped: the loop stalled
                commanding = False
                continue
            if not os.read(0, 4096):
                break
            commanding = wait is not None
        except InterruptedError:
            continue
        except OSError:
            break
    return 1 if neutral_all(neutral_ns, paths) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
