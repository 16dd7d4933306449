"""The neutral guard: a tiny process that writes neutral pulses when rovd's process ends.

A PWM output keeps its last pulse for as long as the chip is powered: an ESC has no command
timeout of its own to fall back on (a CAN drive has one). rovd writes neutral on every way out
it sees (stop, an exception, ``atexit``), but not when it is killed (SIGKILL, the OOM killer, a
crash in C). This process is the way out for those: started by the backend with a pipe on its
standard input, it blocks reading it; the kernel closes the pipe whenever rovd's process ends,
however it ends, and the guard then writes the neutral pulse to every channel and exits.

Standard library only, run by path (``python -I -S guard.py NEUTRAL_NS DUTY_PATH...``) so that
it starts in a few tens of milliseconds and imports nothing of rovd. It ignores SIGINT, SIGTERM
and SIGHUP (its own session, too): a terminal's Ctrl-C or systemd's stop reach rovd, whose end
the guard follows.
"""

from __future__ import annotations

import os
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
    """Block until standard input ends, then neutral on every path; 0, or 1 if a write failed."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    neutral_ns, paths = int(argv[0]), argv[1:]
    while True:
        try:
            if not os.read(0, 4096):
                break
        except InterruptedError:
            continue
        except OSError:
            break
    return 1 if neutral_all(neutral_ns, paths) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
