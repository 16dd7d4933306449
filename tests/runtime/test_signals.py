"""Signals: every signal whose default would end or stop the daemon is handled
(rovd.runtime.signals); the stopping ones end in zero current and a logged reason, SIGHUP and
the ignored ones leave control running. The daemon runs in a child (signal_daemon_child.py)."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rovd.runtime import signals as sigtable

CHILD = Path(__file__).with_name("signal_daemon_child.py")
S = signal.Signals

# signal(7): the only signals whose default action is to ignore or continue.
DEFAULT_HARMLESS = {S.SIGCHLD, S.SIGURG, S.SIGWINCH, S.SIGCONT}


def test_every_signal_that_would_end_or_stop_the_daemon_has_one_entry():
    groups = [
        sigtable.CLEAN_STOP,
        sigtable.FAILURE_STOP,
        sigtable.RELOAD,
        sigtable.IGNORED,
        sigtable.UNCATCHABLE,
        sigtable.SYNCHRONOUS,
    ]
    named = [int(s) for g in groups for s in g]
    assert len(named) == len(set(named)), "a signal in two groups"
    covered = set(named) | set(sigtable.REALTIME_RANGE)
    for n in range(1, signal.SIGRTMAX + 1):
        if n not in signal.valid_signals() or n in {int(s) for s in DEFAULT_HARMLESS}:
            continue
        assert n in covered, sigtable.signal_name(n)
    assert sigtable.exit_status(signal.SIGTERM) == 0
    assert sigtable.exit_status(signal.SIGUSR1) == 128 + signal.SIGUSR1


def _start(tag: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, str(CHILD), tag],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _expect(proc, "READY")
    return proc


def _expect(proc: subprocess.Popen, word: str, timeout: float = 30.0) -> None:
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    if not ready:
        proc.kill()
        pytest.fail(f"child never printed {word}: {proc.communicate()[1][-3000:]}")
    line = proc.stdout.readline()
    if line.strip() != word:
        proc.kill()
        pytest.fail(f"expected {word}, got {line!r}: {proc.stderr.read()[-3000:]}")


def _finish(proc: subprocess.Popen) -> tuple[dict, str]:
    try:
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = out.strip().splitlines()
    assert lines, f"no result: killed by the signal? rc {proc.returncode}\n{err[-3000:]}"
    return json.loads(lines[-1]), err


STOPPING = [
    S.SIGTERM,
    S.SIGINT,
    S.SIGQUIT,
    S.SIGUSR1,
    S.SIGUSR2,
    S.SIGALRM,
    S.SIGXCPU,
    S.SIGVTALRM,
    S.SIGPROF,
    signal.SIGRTMIN + 2,
]


@pytest.mark.parametrize("sig", STOPPING, ids=[sigtable.signal_name(int(s)) for s in STOPPING])
def test_stopping_signal_zeroes_every_amplifier_and_says_so(sig):
    proc = _start(f"stop-{int(sig)}")
    proc.send_signal(sig)
    result, err = _finish(proc)
    name = sigtable.signal_name(int(sig))
    assert result["last"] == {str(n): 0 for n in range(1, 6)}, err[-2000:]
    assert all(a == 0.0 for a in result["applied"].values())
    assert result["reason"] == f"signal {name}"
    assert f"signal {name}: stopping" in err
    assert proc.returncode == sigtable.exit_status(int(sig)), err[-2000:]


def test_sighup_and_the_ignored_signals_leave_control_running():
    proc = _start("hup")
    for sig in (S.SIGPIPE, S.SIGXFSZ, S.SIGTSTP, S.SIGTTOU, S.SIGHUP):
        proc.send_signal(sig)
    _expect(proc, "CONTINUED")  # 20 ticks after SIGHUP, current still applied
    proc.send_signal(S.SIGTERM)
    result, err = _finish(proc)
    assert "signal SIGHUP: nothing reloaded" in err
    assert result["reason"] == "signal SIGTERM" and proc.returncode == 0, err[-2000:]
    assert all(a == 0.0 for a in result["applied"].values())


def test_the_documented_signal_table_is_the_daemons(root):
    doc = (root / "docs" / "RELIABILITY.md").read_text()
    for signals, action in sigtable.table():
        assert f"| {signals} | {action} |" in doc, signals
