"""Neutral when rovd's process ends without a stop: ``atexit`` on the interpreter's exits, the
neutral guard process on the ends no Python code survives (``os._exit``, SIGKILL)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from rovd.drivers.pwm.emulator import EmulatedPwmChip

from .can.harness import wait_until
from .pwm_rig import CHANNELS, pulses

CHILD = Path(__file__).with_name("pwm_child.py")


def _neutral(chip: EmulatedPwmChip) -> bool:
    """Every pulse neutral; False on a torn read (a plain file between its truncation and the
    guard's write; sysfs values change at once)."""
    try:
        return pulses(chip) == [1500.0] * 5
    except ValueError:
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize(
    ("mode", "code"),
    [("return", 0), ("atexit", 0), ("raise", 1), ("os_exit", 3), ("sigkill", -9)],
)
def test_every_end_of_the_process_leaves_neutral(tmp_path, mode, code):
    chip = EmulatedPwmChip(tmp_path, exported=tuple(CHANNELS))  # the child sees plain files
    child = subprocess.Popen(
        [sys.executable, "-P", str(CHILD), str(chip.path), mode],  # -P: not its folder
        # on sys.path (its sibling tests/drivers/can would hide python-can),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        word, guard_pid = child.stdout.readline().split()
        assert word == "commanding"
        assert pulses(chip) == [1700.0] * 5  # it was pushing when it ended
        child.stdin.write("end\n")
        child.stdin.flush()
        assert child.wait(timeout=20) == code
        assert wait_until(lambda: _neutral(chip), timeout=10)
        assert [chip.value(c, "enable") for c in CHANNELS] == ["1"] * 5  # armed and still
        if mode != "atexit":
            assert wait_until(lambda: not _alive(int(guard_pid)), timeout=10)  # it ended too
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
