"""The whole daemon on a virtual CAN bus with emulated amplifiers and no sensors."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def run_daemon_on_virtual_can(jhurov_path: Path, channel: str, daemon: dict[str, Any]):
    """Run the shipped vehicle's daemon for ``daemon["run_for_s"]`` against emulated drives on
    the virtual bus ``channel`` (no sensors, no sockets); ``daemon``: the ``[daemon]`` overlay.
    Returns ``(exit code, Daemon, config)``."""
    import asyncio

    from rovd.hil.amplifier import AmplifierEmulator

    from rovd.config import load_config
    from rovd.config.base import deep_merge
    from rovd.runtime.daemon import Daemon

    base = load_config(jhurov_path)
    over = {
        "sensors": {n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
        "thrusters": {"can": {"interface": "virtual", "channel": channel}},
        "ops": {"command_endpoint": None, "telemetry_endpoint": None},
        "daemon": {"overrun_limit_s": 5.0, **daemon},  # not a timing test
    }
    cfg = type(base).model_validate(deep_merge(base.model_dump(), over))
    amps = AmplifierEmulator([u.node_id for u in cfg.thrusters.unit], channel=channel)
    amps.start()
    try:
        d = Daemon(cfg)
        code = asyncio.run(d.run())
    finally:
        amps.stop()
    return code, d, cfg


if __name__ == "__main__":
    # A child process for tests that kill the daemon: ``virtual_daemon.py CONFIG CHANNEL JSON``
    # (JSON: the ``[daemon]`` overlay); exits with the daemon's code.
    import json
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from rovd.runtime.logfmt import configure_logging

    configure_logging()
    code, _, _ = run_daemon_on_virtual_can(Path(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3]))
    sys.exit(code)
