"""``rovd probe`` on a pseudo-terminal fed with frames (as a subprocess and in-process)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from rovd.cli import main
from tests.drivers.pty_helpers import fed

ROOT = Path(__file__).resolve().parents[2]
GOOD = b"$HCHDT,123.4,T*2D\r\n"
BAD = b"$HCHDT,123.4,T*2C\r\n"
PSIMSSB = b"$PSIMSSB,180554.432,M44,A,,C,N,M,-61.300,39.017,34.026,0.072,T,0.050576,*47\r\n"


def test_probe_json_on_pty() -> None:
    with fed(lambda k: BAD + GOOD) as pty:
        cmd = [sys.executable, "-m", "rovd.cli", "probe", "kvh", "--port", pty.path]
        cmd += ["--duration", "3", "--json", "--config", str(ROOT / "config" / "jhurov.toml")]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(out) >= {"accepted", "rejected", "rate_hz", "last"}
    assert out["sensor"] == "kvh" and out["port"] == pty.path
    assert out["accepted"] >= 2
    assert out["rejected"]["checksum"] >= 1
    assert out["rate_hz"] > 0
    assert out["last"] == {"heading": pytest.approx(math.radians(123.4))}


def test_probe_text_in_process(capsys: pytest.CaptureFixture[str]) -> None:
    with fed(lambda k: PSIMSSB) as pty:
        rc = main(["probe", "sharps", "--port", pty.path, "--duration", "1.5"])
    text = capsys.readouterr().out
    assert rc == 0
    assert f"probing sharps on {pty.path}" in text
    assert "x=-61.3000 m  y=39.0170 m  z=34.0260 m" in text
    assert "rejected: none" in text
    assert "last: x=-61.3000 m" in text


def test_probe_reports_nothing_received(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["probe", "ln200", "--port", "loop://", "--duration", "0.2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 1
    assert out["accepted"] == 0 and out["last"] is None and out["rate_hz"] == 0.0


def test_probe_bad_config_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    text = (ROOT / "config" / "jhurov.toml").read_text()
    bad.write_text(text.replace("stale_after_s = 0.25", "stale_after_s = -1.0", 1))
    rc = main(["probe", "kvh", "--port", "loop://", "--config", str(bad)])
    assert rc == 2
    assert "sensors.kvh.stale_after_s" in capsys.readouterr().err
