"""The progress line of a long command: at most one line a second on stderr, none with --quiet.

The one owner of how every command that runs longer than a few seconds (``rovd sim``, ``rovd
report``, ``rovd identify``, ``rov-hil run``, ``rov-hil experiment``, ``rov-hil faults``) says
how far it is: stdout stays the command's result (a table, JSON), so scripts are unaffected, and
the rate is bounded so a fast loop can report every step without flooding a terminal or a
journal. On a terminal the line is rewritten in place; anywhere else each update is a line.

    prog = Progress("rovd sim", total=160.0, unit="s simulated", quiet=args.quiet)
    for k in ...:
        prog.update(t)           # cheap when not due: one clock read
    prog.close()                 # ends an in-place line; prints nothing else

Work that does not come back to a loop of its own every second (cases in worker processes, a
bench on its event loop) is followed by a background thread instead:

    with prog.follow(lambda: done_so_far, lambda: f"case {name}"):
        ...                      # one line a second while this runs
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import TextIO

MIN_INTERVAL_S = 1.0  # at most 1 Hz


def add_quiet(p: argparse.ArgumentParser) -> None:
    """The ``--quiet`` option of a command that shows progress."""
    p.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="no progress line on stderr (default: one at most every second)",
    )


def _duration(s: float) -> str:
    s = max(0.0, s)
    if s < 60:
        return f"{s:.0f} s"
    m, s = divmod(round(s), 60)
    return f"{m} min {s:02d} s" if m < 60 else f"{m // 60} h {m % 60:02d} min"


class Progress:
    """How far a command is, on ``stream``, at most every ``min_interval_s`` of ``clock``.

    ``total``: the amount of work (none: unknown, then only the count and the elapsed time are
    shown); ``unit``: what ``done`` counts, e.g. ``"s simulated"``, ``"cases"``. ``clock`` is
    injectable so the rate limit is tested without waiting.
    """

    def __init__(
        self,
        label: str,
        total: float | None = None,
        unit: str = "",
        *,
        quiet: bool = False,
        stream: TextIO | None = None,
        clock: Callable[[], float] | None = None,
        min_interval_s: float = MIN_INTERVAL_S,
    ):
        self.label = label
        self.total = total
        self.unit = unit
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock or time.monotonic  # looked up now: a test may stand in for it
        self._lock = threading.Lock()  # the caller's thread and a follow() thread
        self.min_interval_s = min_interval_s
        self.t0 = self.clock()
        self._last = self.t0  # nothing in the first interval: a short command stays silent
        self._inplace = not quiet and _isatty(self.stream)
        self._open = False  # an in-place line is on the terminal
        self.lines = 0  # updates written

    def update(self, done: float, note: str = "") -> bool:
        """Report ``done`` (same unit as ``total``) if a line is due; True if one was written."""
        if self.quiet:
            return False
        with self._lock:
            now = self.clock()
            if now - self._last < self.min_interval_s:
                return False
            self._last = now
            self._write(self.line(done, now - self.t0, note))
        return True

    def line(self, done: float, elapsed: float, note: str = "") -> str:
        """The text of one update (without the line end)."""
        unit = f" {self.unit}" if self.unit else ""
        if self.total:
            frac = min(max(done / self.total, 0.0), 1.0)
            text = f"{self.label}: {_num(done)}/{_num(self.total)}{unit} ({100 * frac:.0f}%)"
            text += f", {_duration(elapsed)} elapsed"
            if 0 < frac < 1:
                text += f", ~{_duration(elapsed * (1 - frac) / frac)} left"
        else:
            text = f"{self.label}: {_num(done)}{unit}, {_duration(elapsed)} elapsed"
        return f"{text}; {note}" if note else text

    def _write(self, text: str) -> None:
        try:
            if self._inplace:
                self.stream.write("\r" + text + "\033[K")
                self._open = True
            else:
                self.stream.write(text + "\n")
            self.stream.flush()
            self.lines += 1
        except (OSError, ValueError):  # a closed or broken stderr must not stop the work
            self.quiet = True

    def close(self) -> None:
        """End an in-place line (the next output starts on a line of its own)."""
        if self._open:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self._open = False

    @contextlib.contextmanager
    def follow(
        self, done: Callable[[], float], note: Callable[[], str] | None = None
    ) -> Iterator[Progress]:
        """While the ``with`` body runs, a daemon thread calls :meth:`update` with ``done()``
        (and ``note()``) every ``min_interval_s``; the line is closed at the end. Quiet: no
        thread at all."""
        if self.quiet:
            yield self
            return
        stop = threading.Event()

        def run() -> None:
            while not stop.wait(self.min_interval_s):
                try:
                    self.update(done(), note() if note else "")
                except Exception:  # a progress line must never break the work it follows
                    return

        th = threading.Thread(target=run, name="progress", daemon=True)
        th.start()
        try:
            yield self
        finally:
            stop.set()
            th.join(2 * self.min_interval_s)
            self.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else f"{v:.1f}"


def _isatty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
