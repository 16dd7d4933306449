"""config/jhurov.dbc describes the frames rovd and the amplifiers exchange, for ``candump | cantools
decode``: the ids of the vehicle config's amplifiers and the payloads of drivers/can/cia402_od.
It sits beside the vehicle config whose node ids it names (and is installed with it, as
rovd.examples); docs/rovd.dbc is a link to it, so the documented command works from a checkout."""

from __future__ import annotations

import subprocess
import sys

import cantools
from hypothesis import given
from hypothesis import strategies as st
from rovd.drivers.can import cia402_od as od

from rovd.config import load_config


def _db(root):
    return cantools.database.load_file(root / "config" / "jhurov.dbc")


def test_every_configured_amplifier_and_the_master_have_their_frames(root, jhurov_path) -> None:
    db = _db(root)
    cfg = load_config(jhurov_path).thrusters
    ids = {m.frame_id for m in db.messages}
    for u in cfg.unit:
        assert {od.RPDO1_BASE + u.node_id, od.TPDO1_BASE + u.node_id} <= ids
        assert od.HEARTBEAT_BASE + u.node_id in ids
    assert od.HEARTBEAT_BASE + cfg.can.master_node_id in ids
    assert 0x000 in ids  # NMT


@given(cw=st.integers(0, 0xFFFF), value=st.integers(-32768, 32767), node=st.integers(1, 5))
def test_pdo_payloads_decode_to_what_was_packed(root, cw: int, value: int, node: int) -> None:
    db = _db(root)
    data = od.PDO_FORMAT.pack(cw, value)
    rpdo = db.decode_message(od.RPDO1_BASE + node, data)
    assert (rpdo["controlword"], rpdo["target_torque"]) == (cw, value)
    tpdo = db.decode_message(od.TPDO1_BASE + node, data)
    assert (tpdo["statusword"], tpdo["current_actual"]) == (cw, value)


def test_docs_names_the_one_dbc_file(root) -> None:
    assert (root / "docs" / "rovd.dbc").resolve() == (root / "config" / "jhurov.dbc").resolve()


def test_cantools_decodes_a_candump_line(root) -> None:
    # `candump can0 | python -m cantools decode docs/rovd.dbc`, run from the checkout
    line = "  vcan0  203   [4]  0F 00 00 FE\n"
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "docs/rovd.dbc"],
        cwd=root,
        input=line,
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout
    assert "RPDO1_amp3" in out and "target_torque: -512 permille" in out


def test_cantools_decodes_a_frame_stream_captured_from_the_backend(root, thr_cfg, tmp_path):
    # The backend drives five emulated amplifiers on python-can's virtual bus; a passive node
    # records every frame, written as `candump -l` would; cantools decodes it with docs/rovd.dbc
    # (the file the operations guide names) into what the backend packed.
    import asyncio
    import time

    import can
    from rovd.drivers.can import make_backend
    from rovd.hil.amplifier import AmplifierEmulator

    from tests.drivers.can.harness import Recorder, enable, fresh_channel, virtual_cfg

    channel = fresh_channel()
    cfg = virtual_cfg(thr_cfg, channel)
    nodes = [u.node_id for u in cfg.unit]
    emu = AmplifierEmulator(nodes, channel=channel)
    rec = Recorder(channel)
    emu.start()
    currents = [1.0, -2.0, 0.5, 0.0, 3.0]
    backend = make_backend(cfg)
    try:
        asyncio.run(backend.start())
        enable(backend)
        for _ in range(20):
            backend.send(currents)
            time.sleep(0.005)
        time.sleep(0.2)  # status PDOs and heartbeats of the new currents
        asyncio.run(backend.stop())
        frames = rec.drain()
    finally:
        emu.stop()
        rec.close()
    capture = tmp_path / "candump.log"
    writer = can.CanutilsLogWriter(capture, channel="vcan0")
    for m in frames:
        m.channel = "vcan0"  # candump names an interface; the virtual channel is no such name
        writer.on_message_received(m)
    writer.stop()

    dbc = root / "docs" / "rovd.dbc"
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line", str(dbc)],
        stdin=capture.open(),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
        cwd=root,
    ).stdout.splitlines()
    assert len(out) == len(frames)
    db = _db(root)
    known = {m.frame_id for m in db.messages}
    seen: set[str] = set()
    for m, line in zip(frames, out, strict=True):
        if m.arbitration_id not in known:  # SDO configuration at start-up: not in the DBC
            continue
        name = db.get_message_by_frame_id(m.arbitration_id).name
        seen.add(name.split("_")[0])
        assert f":: {name}(" in line, line
        data = bytes(m.data)
        # what the backend and the emulator packed (drivers/can/cia402_od), not the DBC's view
        if name.startswith("RPDO1"):
            cw, target = od.PDO_FORMAT.unpack(data)
            assert f"controlword: {cw}, target_torque: {target} permille" in line, line
        elif name.startswith("TPDO1"):
            sw, actual = od.PDO_FORMAT.unpack(data)
            assert f"statusword: {sw}, current_actual: {actual} permille" in line, line
        elif name.startswith("HEARTBEAT"):
            state = {0x00: "BOOTUP", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
            assert f"nmt_state: {state[data[0] & 0x7F]})" in line, line
    assert {"RPDO1", "TPDO1", "HEARTBEAT", "NMT"} <= seen
    # each amplifier was sent the commanded current in per mille of its rated current
    for u, amps in zip(cfg.unit, currents, strict=True):
        cob = od.RPDO1_BASE + u.node_id
        sent = {od.PDO_FORMAT.unpack(bytes(m.data)) for m in frames if m.arbitration_id == cob}
        assert (od.CW_ENABLE_OPERATION, od.amps_to_permille(amps, u.rated_current)) in sent
