"""Log lines on stderr that read well in a terminal and in the journal.

Under systemd (``$JOURNAL_STREAM`` names our stderr) each line starts with the syslog priority
``<N>`` that journald turns into the entry's PRIORITY (``SyslogLevelPrefix=``, on by default),
so ``journalctl -p warning -u rovd`` shows failsafes; elsewhere lines start with the level
name. One line per record: a traceback's newlines are folded so an entry stays one entry.
"""

from __future__ import annotations

import logging
import os
import sys
from typing import TextIO

# logging level -> syslog priority (RFC 5424): 3 err, 4 warning, 6 info, 7 debug.
PRIORITY = {logging.CRITICAL: 2, logging.ERROR: 3, logging.WARNING: 4, logging.INFO: 6}


def stderr_is_journal(stream: TextIO = sys.stderr, env: dict[str, str] | None = None) -> bool:
    """True if ``stream`` is the journal stream systemd connected (``$JOURNAL_STREAM=dev:ino``)."""
    value = (os.environ if env is None else env).get("JOURNAL_STREAM", "")
    try:
        dev, ino = (int(v) for v in value.split(":"))
        st = os.fstat(stream.fileno())
    except (ValueError, OSError, AttributeError):
        return False
    return (st.st_dev, st.st_ino) == (dev, ino)


class JournalFormatter(logging.Formatter):
    def __init__(self, journal: bool):
        super().__init__(
            "%(name)s: %(message)s" if journal else "%(levelname)s %(name)s: %(message)s"
        )
        self.journal = journal

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record).replace("\n", " | ")
        if self.journal:
            return f"<{PRIORITY.get(record.levelno, 7)}>{text}"
        return text


def configure_logging(level: int = logging.INFO, stream: TextIO | None = None) -> None:
    """Root logger to ``stream`` (stderr) in the form above."""
    stream = sys.stderr if stream is None else stream
    handler = logging.StreamHandler(stream)
    handler.setFormatter(JournalFormatter(stderr_is_journal(stream)))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
