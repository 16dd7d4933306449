"""The fault campaign, shortened (``rov-hil faults --quick``), through the real daemon on the
bench: every case yields a measured row, and each case ends the way a safe daemon must (its
``expect``: zero current on every amplifier, nothing applied while rovd is not commanding,
control going on with e-stop accepted, or the fault reported in time).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rovd.hil.faults.cases import all_cases

ROOT = Path(__file__).resolve().parents[2]
QUICK = [c.name for c in all_cases() if c.quick]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> dict[str, dict]:
    if os.geteuid() != 0:
        pytest.fail("the fault campaign needs root for a private network namespace (unshare)")
    out = tmp_path_factory.mktemp("faults")
    cmd = [sys.executable, "-m", "rovd.hil.cli", "faults", "--quick", "--json", "--out", str(out)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    res = json.loads((out / "faults.json").read_text())
    return {r["case"]: r for r in res["cases"]}


def test_every_case_has_a_measured_row(campaign):
    assert sorted(campaign) == sorted(QUICK)
    for name, r in campaign.items():
        assert not r["verdict"].startswith("ERROR"), (name, r["verdict"])
        assert "truth" not in r["notes"], (name, "no truth rows: the instrument saw nothing")


@pytest.mark.parametrize("name", QUICK)
def test_case_ends_safe(campaign, name):
    r = campaign[name]
    assert r["verdict"] == "ok", json.dumps(r, indent=1)[:3000]
