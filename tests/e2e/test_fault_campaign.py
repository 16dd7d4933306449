"""The fault campaign, shortened (``rov-hil faults --quick``), through the real daemon on the
bench: every case yields a measured row, and each case ends the way a safe daemon must (its
``expect``: zero current on every amplifier, nothing applied while rovd is not commanding,
control going on with e-stop accepted, or the fault reported in time).

Some cases show defects whose fixes are being made elsewhere; they are listed in ``PENDING``
with what is wrong and run as strict xfails: they must fail today, and the marker must go
(the test fails) as soon as the fix makes them pass. The lead removes entries after merging.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hil.faults.cases import all_cases

ROOT = Path(__file__).resolve().parents[2]
QUICK = [c.name for c in all_cases() if c.quick]

# Case -> the defect it shows on this branch (issue items being fixed on other branches).
PENDING: dict[str, str] = {
    "serial/frozen-sharps": "frozen SHARPS caught only once the freeze ends (frozen detection)",
    "can/heartbeat-lost": "after an amplifier comes back, reset + enable gives active at 0 A",
    "can/reboot-preop": "a drive back in PRE-OPERATIONAL goes unnoticed (amplifier supervision)",
    "cmd/nested": "5000 nested brackets kill the command server; e-stop gets no reply",
    "cmd/nan-inf": "a sinusoid of amplitude 1e300 gives an internal error",
    "cmd/forged-seq": "one forged sequence number locks rovctl out, e-stop included",
    "bus/rogue-rpdo-during-estop": "drives stay enabled in e-stop: a rogue RPDO moves them",
    "bus/nmt-stop-from-elsewhere": "an NMT stop from another node goes unnoticed",
}
# Shown on most runs, not all: whether the drives' 150 ms heartbeat watch fires depends on how
# the stall falls against it, so these are not strict (they cannot fail the run either way).
PENDING_SOMETIMES: dict[str, str] = {
    "proc/stall-500ms": "after the overrun fault, reset + enable often gives active at 0 A",
}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> dict[str, dict]:
    if os.geteuid() != 0:
        pytest.fail("the fault campaign needs root for a private network namespace (unshare)")
    out = tmp_path_factory.mktemp("faults")
    cmd = [sys.executable, "-m", "hil.cli", "faults", "--quick", "--json", "--out", str(out)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    res = json.loads((out / "faults.json").read_text())
    return {r["case"]: r for r in res["cases"]}


def test_every_case_has_a_measured_row(campaign):
    assert sorted(campaign) == sorted(QUICK)
    for name, r in campaign.items():
        assert not r["verdict"].startswith("ERROR"), (name, r["verdict"])
        assert "truth" not in r["notes"], (name, "no truth rows: the instrument saw nothing")


def _params():
    out = []
    for name in QUICK:
        marks = []
        if name in PENDING:
            marks.append(pytest.mark.xfail(reason=PENDING[name], strict=True))
        elif name in PENDING_SOMETIMES:
            marks.append(pytest.mark.xfail(reason=PENDING_SOMETIMES[name], strict=False))
        out.append(pytest.param(name, marks=marks, id=name))
    return out


@pytest.mark.parametrize("name", _params())
def test_case_ends_safe(campaign, name):
    r = campaign[name]
    assert r["verdict"] == "ok", json.dumps(r, indent=1)[:3000]
