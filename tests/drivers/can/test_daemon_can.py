"""The daemon and the CiA 402 backend together: what the drives do follows the mode, bus faults
reach the mode and the status, a reset re-initialises, a second daemon is refused."""

from __future__ import annotations

import asyncio
import threading

from rovd.hil import rogue
from rovd.hil.amplifier import AmplifierEmulator

from rovd.config import load_config
from rovd.config.base import deep_merge
from rovd.control.core import Mode
from rovd.runtime.daemon import Daemon

from .harness import fresh_channel

NODES = [1, 2, 3, 4, 5]


def daemon_cfg(jhurov_path, channel, tmp_path, run_for=2.0):
    base = load_config(jhurov_path)
    over = {
        "sensors": {n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
        "thrusters": {"can": {"interface": "virtual", "channel": channel}},
        "ops": {
            "command_endpoint": f"ipc://{tmp_path}/cmd.sock",
            "telemetry_endpoint": f"ipc://{tmp_path}/tel.sock",
        },
        # Not a timing test: a loaded machine must not trip the overrun failsafe here.
        "daemon": {"run_for_s": run_for, "overrun_limit_s": 5.0, "realtime": {"gc_freeze": False}},
    }
    return type(base).model_validate(deep_merge(base.model_dump(), over))


async def until(cond, timeout=5.0):
    end = asyncio.get_running_loop().time() + timeout
    while not cond():
        assert asyncio.get_running_loop().time() < end, "timed out"
        await asyncio.sleep(0.01)


def run_through(daemon, scenario) -> int:
    """Run ``daemon`` while the coroutine function ``scenario`` plays, then stop it: its exit
    code."""

    async def main():
        task = asyncio.create_task(daemon.run())
        try:
            await scenario()
        finally:
            daemon.request_stop("test over")
        return await task

    return asyncio.run(main())


def test_rogue_frames_fault_the_daemon_status_counts_them_and_reset_reinitialises(
    jhurov_path, tmp_path
):
    channel = fresh_channel()
    cfg = daemon_cfg(jhurov_path, channel, tmp_path)
    emu = AmplifierEmulator(NODES, channel=channel)
    emu.start()
    bad = rogue.make_bus("virtual", channel)
    daemon = Daemon(cfg)
    reinits = []
    seen = {}

    async def scenario():
        await until(lambda: daemon.ticks > 5)
        # mode off: every drive out of operation
        assert daemon.core.mode is Mode.OFF
        assert all(emu.state(n) == "SWITCH ON DISABLED" for n in NODES)
        assert all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES)
        st = daemon.status()["backend"]
        assert st["drives"] == "disabled" and st["errors"] == {}
        await asyncio.to_thread(rogue.rpdo_flood, bad, NODES, duration=0.1)
        await until(lambda: daemon.core.mode is Mode.FAULT)
        seen["reason"] = daemon.core.reason
        seen["status"] = daemon.status()["backend"]
        seen["applied"] = [emu.applied_current(n) for n in NODES]
        await asyncio.sleep(0.3)  # the flood's last frames are heard before the reset
        real = daemon.backend.reinit
        daemon.backend.reinit = lambda: (reinits.append(1), real())
        daemon.core.reset()  # what the command handler does on "reset"
        await until(lambda: reinits)
        await until(lambda: daemon.core.mode is Mode.OFF)

    try:
        assert run_through(daemon, scenario) == 0
    finally:
        bad.shutdown()
        emu.stop()
    assert seen["reason"].startswith("foreign RPDO on 0x201 (controlword 0x000F, target 1000")
    assert seen["status"]["errors"]["foreign_rpdo"] >= 100
    assert seen["status"]["foreign_frames"]["rpdo:201"] >= 20
    assert "log_lines_suppressed" in seen["status"]
    assert seen["applied"] == [0.0] * 5
    assert reinits == [1]


def test_a_second_daemon_is_refused_and_leaves_the_drives_alone(jhurov_path, tmp_path, caplog):
    channel = fresh_channel()
    cfg = daemon_cfg(jhurov_path, channel, tmp_path)
    emu = AmplifierEmulator(NODES, channel=channel)
    emu.start()
    bad = rogue.make_bus("virtual", channel)
    stop = threading.Event()
    first = threading.Thread(  # the first master: its heartbeat every 50 ms
        target=rogue.spoof_heartbeat, args=(bad, 127), kwargs={"duration": 10, "stop": stop}
    )
    first.start()
    try:
        code = asyncio.run(Daemon(cfg).run())
    finally:
        stop.set()
        first.join()
        bad.shutdown()
    try:
        assert code == 1
        assert "another master is on the bus" in caplog.text
        # nothing configured, nothing started, nothing disabled: the drives never heard it
        assert emu._drives[1].node.sdo[0x1017].raw == 100
        assert all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES)
    finally:
        emu.stop()
