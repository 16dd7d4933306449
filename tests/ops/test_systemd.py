"""The systemd units: required settings present, ExecStart lines parse, systemd-analyze verify."""

from __future__ import annotations

import shlex
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rovd.cli.app import build_parser

UNITS = ("rovd.service", "rov-hil.service", "rovd-canlink.service")


def parse_unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> every value (systemd keys repeat, so no configparser)."""
    out: dict[str, dict[str, list[str]]] = {}
    section = None
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = out.setdefault(line.strip("[]"), {})
            continue
        key, _, value = line.partition("=")
        assert section is not None, f"{path}: {line!r} outside a section"
        section.setdefault(key.strip(), []).append(value.strip())
    return out


@pytest.fixture(scope="module")
def rovd_unit(root) -> dict[str, dict[str, list[str]]]:
    return parse_unit(root / "systemd" / "rovd.service")


def test_rovd_service_settings(rovd_unit):
    u, s = rovd_unit["Unit"], rovd_unit["Service"]
    assert s["Type"] == ["notify"] and s["NotifyAccess"] == ["main"]
    assert s["WatchdogSec"] == ["2s"] and s["Restart"] == ["on-failure"]
    assert "rovd-canlink.service" in u["Requires"][0]
    assert "rovd-canlink.service" in u["After"][0].split()
    assert s["CPUSchedulingPolicy"] == ["fifo"] and int(s["LimitRTPRIO"][0]) >= 50
    assert s["NoNewPrivileges"] == ["yes"] and s["ProtectSystem"] == ["strict"]
    assert s["User"] == ["rovd"] and s["RuntimeDirectory"] == ["rovd"]
    assert "/var/log/rovd" in s["ReadWritePaths"][0].split()


def test_reload_and_stop_signals_match_the_daemon(rovd_unit):
    # systemctl reload sends SIGHUP, which rovd logs and ignores (rovd.runtime.signals.RELOAD); stop
    # sends SIGTERM, the clean stop (exit 0).
    from rovd.runtime import signals

    s = rovd_unit["Service"]
    assert shlex.split(s["ExecReload"][0]) == ["/bin/kill", "-HUP", "$MAINPID"]
    assert signal.SIGHUP in signals.RELOAD
    kill = s.get("KillSignal", ["SIGTERM"])[0]
    assert signals.exit_status(getattr(signal, kill)) == 0


def test_exec_lines_are_valid_command_lines(root):
    rovd = parse_unit(root / "systemd" / "rovd.service")["Service"]["ExecStart"]
    bench = parse_unit(root / "systemd" / "bench" / "rovd-bench.conf")["Service"]["ExecStart"]
    for line in [*rovd, bench[-1]]:
        argv = shlex.split(line)
        assert argv[0].endswith("/rovd")
        args = build_parser().parse_args(argv[1:])
        assert args.command == "run" and args.log == "/var/log/rovd/run.csv"
    assert bench[0] == ""  # the drop-in resets ExecStart before replacing it


def test_hil_unit_ordering(root):
    u = parse_unit(root / "systemd" / "rov-hil.service")["Unit"]
    assert "rovd-vcan.service" in u["Requires"][0] and "rovd.service" in u["Before"][0]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_verify(root, tmp_path):
    venv_bin = Path(sys.executable).parent
    for name in UNITS:
        text = (root / "systemd" / name).read_text().replace("/opt/rovd/.venv/bin", str(venv_bin))
        (tmp_path / name).write_text(text)
    vcan = root / "systemd" / "rovd-vcan.service"  # the bench's vcan unit (thrusters branch)
    if vcan.exists():
        shutil.copy(vcan, tmp_path / vcan.name)
    else:
        (tmp_path / vcan.name).write_text("[Unit]\n[Service]\nType=oneshot\nExecStart=/bin/true\n")
    dropin = tmp_path / "rovd.service.d"
    dropin.mkdir()
    text = (root / "systemd" / "bench" / "rovd-bench.conf").read_text()
    (dropin / "bench.conf").write_text(text.replace("/opt/rovd/.venv/bin", str(venv_bin)))
    r = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", *(str(tmp_path / n) for n in UNITS)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
