"""config/jhurov.dbc describes the frames rovd and the amplifiers exchange, for ``candump | cantools
decode``: the ids of the vehicle config's amplifiers and the payloads of drivers/can/cia402_od."""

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


def test_cantools_decodes_a_candump_line(root) -> None:
    line = "  vcan0  203   [4]  0F 00 00 FE\n"
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", str(root / "config" / "jhurov.dbc")],
        input=line,
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout
    assert "RPDO1_amp3" in out and "target_torque: -512 permille" in out
