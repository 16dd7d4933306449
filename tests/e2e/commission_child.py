"""Inside a private network namespace: the bench and the real daemon as two processes (the
fault campaign's ``Session``), then the real ``rovd commission`` against them, twice: the
vehicle as built, and with the lateral thruster's rotor reversed just before its pulse (the
online thrust check off in that daemon, so that the commissioning's own verdict names it).
Prints one JSON line: both reports and the CLI's exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from rovd.hil.faults.session import PY, Session


def commission(s: Session, reverse_lateral: bool) -> tuple[int, dict]:
    cmd = [
        PY,
        "-m",
        "rovd.cli",
        "commission",
        "--endpoint",
        s.endpoint,
        "--server-key",
        str(s.keys.dir / "server.key"),
        "--client-cert",
        str(s.keys.dir / "operator.key_secret"),
        "--timeout",
        "5",
        "--json",
    ]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if reverse_lateral:
        rep = None
        for _ in range(100):
            rep = ((s.ctl.request({"cmd": "commission"}) or {}).get("state") or {}).get(
                "commission"
            )
            if rep is not None:
                break
            time.sleep(0.1)
        assert rep is not None, "the test did not start"
        pulse = rep["t0"] + 2 * rep["slot_s"] + rep["config"]["settle_s"]  # lateral is third
        time.sleep(max(0.0, pulse - 0.1 - time.monotonic()))
        s.bench_request({"op": "amp", "node": 3, "do": "reverse"})
    out, err = p.communicate(timeout=120)
    if reverse_lateral:
        s.bench_request({"op": "amp", "node": 3, "do": "unreverse"})
    return p.returncode, json.loads(out) if out.strip() else {"stderr": err[-2000:]}


def main(out: Path) -> None:
    s = Session(out)
    try:
        s.start_bench()
        s.start_daemon()
        time.sleep(6.0)  # the velocity filters converge; the vehicle tracks Table VI
        rc_ok, ok = commission(s, False)
        s.stop_daemon()
        off = out / "no-thrust-check.toml"
        off.write_text("[daemon.thrust_check]\nenabled = false\n")
        s.start_daemon(extra=["--overlay", str(off)])
        time.sleep(3.0)
        rc_rev, rev = commission(s, True)
    finally:
        s.close()
    print(json.dumps({"ok": [rc_ok, ok], "reversed": [rc_rev, rev]}))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
