"""End to end, two processes and a rogue node in a private network namespace: after an e-stop
the drives are out of operation, so a flood of RPDOs from another node moves no thruster, and
the daemon says what it saw."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rovd.hil import netns

ROOT = Path(__file__).resolve().parents[2]


def test_rogue_rpdo_flood_during_estop_moves_nothing(tmp_path):
    if os.geteuid() != 0:
        pytest.fail("the end-to-end tests need root for a private network namespace (unshare -n)")
    cmd = netns.wrap([sys.executable, str(ROOT / "tests/e2e/rogue_child.py"), str(tmp_path)])
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    r = json.loads((tmp_path / "result.json").read_text())
    log = (tmp_path / "rovd.log").read_text()
    assert r["before"]["state"]["mode"] == "active", r["before"]
    assert r["estop"]["state"]["mode"] == "fault"
    for flood in r["during_flood"]:  # plain 0x0F floods, then one walking the state machine
        assert flood["rows"] > 50  # the bench logged the whole flood
        assert flood["max_abs_current"] == 0.0, r["during_flood"]
    after = r["after"]["state"]
    assert after["mode"] == "fault" and after["reason"] == "e-stop: e2e"  # latched, first cause
    assert after["daemon"]["backend"]["errors"]["foreign_rpdo"] > 1000
    assert after["daemon"]["backend"]["drives"] == "disabled"
    assert "bus watch: foreign RPDO on 0x20" in log
    assert r["rovd_rc"] == 0
