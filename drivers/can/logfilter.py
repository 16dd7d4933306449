"""Rate-limit log lines from libraries (canopen) and from the backend's own bus watch.

Under a frame flood canopen logs an ERROR per bad frame (hundreds a second), which buries the
one line that matters and fills the journal. :class:`RateLimit` lets the first ``burst`` records
of each (logger, message template) through in every ``window`` seconds, drops the rest and, with
the first record of the next window, logs one summary of how many were dropped.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

_SUMMARY = "_rovd_rate_limit_summary"


class RateLimit(logging.Filter):
    """First ``burst`` records per (logger, template) in each ``window`` [s], then a summary."""

    def __init__(
        self, burst: int = 5, window: float = 10.0, clock: Callable[[], float] = time.monotonic
    ):
        super().__init__()
        self.burst = burst
        self.window = window
        self._clock = clock
        self._seen: dict[tuple[str, object], tuple[float, int, int]] = {}
        self.suppressed = 0  # total dropped, for status

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, _SUMMARY, False):
            return True
        now = self._clock()
        key = (record.name, record.msg)
        start, passed, dropped = self._seen.get(key, (now, 0, 0))
        if now - start >= self.window:
            if dropped:
                self._summarise(record, dropped, now - start)
            start, passed, dropped = now, 0, 0
        if passed < self.burst:
            self._seen[key] = (start, passed + 1, dropped)
            return True
        self._seen[key] = (start, passed, dropped + 1)
        self.suppressed += 1
        return False

    def _summarise(self, record: logging.LogRecord, dropped: int, span: float) -> None:
        summary = logging.LogRecord(
            record.name,
            logging.WARNING,
            record.pathname,
            record.lineno,
            "%d more lines like %r suppressed in the last %.0f s",
            (dropped, str(record.msg)[:80], span),
            None,
        )
        setattr(summary, _SUMMARY, True)
        logging.getLogger(record.name).handle(summary)


_installed: RateLimit | None = None


def install(prefixes: tuple[str, ...] = ("canopen", "rovd.drivers.can")) -> RateLimit:
    """Put one shared :class:`RateLimit` on every existing logger under ``prefixes`` (filters on
    a logger do not apply to its children's records, so each one gets it). Idempotent."""
    global _installed
    if _installed is None:
        _installed = RateLimit()
    names = [
        n
        for n in list(logging.Logger.manager.loggerDict)
        if any(n == p or n.startswith(p + ".") for p in prefixes)
    ]
    for name in {*names, *prefixes}:
        lg = logging.getLogger(name)
        if _installed not in lg.filters:
            lg.addFilter(_installed)
    return _installed
