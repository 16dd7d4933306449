"""Journald-friendly log lines."""

from __future__ import annotations

import io
import logging
import os

from rovd.runtime.logfmt import JournalFormatter, stderr_is_journal


def record(level: int, msg: str) -> logging.LogRecord:
    return logging.LogRecord("rovd", level, __file__, 1, msg, None, None)


def test_journal_lines_carry_the_syslog_priority():
    f = JournalFormatter(journal=True)
    assert (
        f.format(record(logging.WARNING, "fault: loop overrun")) == "<4>rovd: fault: loop overrun"
    )
    assert f.format(record(logging.ERROR, "a\nb")) == "<3>rovd: a | b"  # one entry, one line
    assert f.format(record(logging.INFO, "x")).startswith("<6>")


def test_terminal_lines_carry_the_level_name():
    assert JournalFormatter(journal=False).format(record(logging.INFO, "x")) == "INFO rovd: x"


def test_journal_stream_detection(tmp_path):
    with open(tmp_path / "f", "w") as stream:
        st = os.fstat(stream.fileno())
        assert stderr_is_journal(stream, {"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"})
        assert not stderr_is_journal(stream, {"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino + 1}"})
        assert not stderr_is_journal(stream, {})
    assert not stderr_is_journal(io.StringIO(), {"JOURNAL_STREAM": "1:2"})
