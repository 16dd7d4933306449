"""``rovd commission`` for real: the bench and the daemon as two processes in a private network
namespace (CAN on udp_multicast, sensors on ptys, CURVE on the command socket), the real CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rovd.hil.faults.campaign import namespace_wrap

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def reports(tmp_path_factory) -> dict:
    if os.geteuid() != 0:
        pytest.fail("the bench needs root for a private network namespace (unshare)")
    out = tmp_path_factory.mktemp("commission")
    child = [sys.executable, str(ROOT / "tests" / "e2e" / "commission_child.py"), str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run(
        namespace_wrap(child), cwd=ROOT, capture_output=True, text=True, timeout=400, env=env
    )
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def verdicts(rep: dict) -> dict[str, str]:
    return {r["thruster"]: r["verdict"] for r in rep["results"]}


def test_the_vehicle_as_built_passes(reports):
    rc, rep = reports["ok"]
    assert rc == 0 and rep["state"] == "done" and rep["passed"], rep
    v = verdicts(rep)
    assert v["aft_port"] == v["aft_starboard"] == v["lateral"] == "ok", v


def test_a_reversed_thruster_is_found_and_named(reports):
    rc, rep = reports["reversed"]
    assert rc == 1 and not rep["passed"], rep
    v = verdicts(rep)
    assert v["lateral"] == "reversed", v
    assert v["aft_port"] == v["aft_starboard"] == "ok", v
