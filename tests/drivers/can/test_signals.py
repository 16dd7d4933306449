"""SIGTERM and SIGINT end in zero current on every amplifier (run in a child process)."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest

CHILD = Path(__file__).with_name("signal_child.py")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_leaves_zero_current(sig):
    proc = subprocess.Popen(
        [sys.executable, str(CHILD)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready, "child never started streaming"
        line = proc.stdout.readline()  # READY once current flows (or '' if the child died)
        assert line.strip() == "READY", proc.stderr.read()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    result = json.loads(out.strip().splitlines()[-1])
    assert result["last"] == {str(n): 0 for n in range(1, 6)}, err
    assert all(a == 0.0 for a in result["applied"].values())
    assert proc.returncode == 0, err
