"""The Paroscientific double used by the bench: replies to the documented commands."""

from __future__ import annotations

from rovd.drivers.paro import ParoDriver, ParoEmulator


def test_emulator_commands() -> None:
    emu = ParoEmulator(lambda: 101_325.0, unit=2, serial_number="99887", streaming=True)
    assert emu.sample() == b"*00011013.2500\r\n"
    assert emu.handle(b"*0100SN\r\n") == b"*0001SN=99887\r\n"
    assert not emu.streaming  # any command stops continuous output
    assert emu.handle(b"*0100P3\r\n") == b"*00011013.2500\r\n"
    assert emu.handle(b"*0100UN=1\r\n") == b""  # a write without EW is ignored
    assert emu.unit == 2
    assert emu.handle(b"*0100EW*0100UN=1\r\n") == b"*0001UN=1\r\n"
    assert emu.handle(b"*0100P3\r\n") == b"*000114.6959\r\n"  # psi
    assert emu.handle(b"*0200P3\r\n") == b""  # another unit's address
    assert emu.handle(b"*9900VR\r\n") == b"*0001VR=R5.10\r\n"  # global address
    assert emu.handle(b"*0100P") == b""  # partial line kept ...
    assert emu.handle(b"4\r\n") == b"" and emu.streaming  # ... and completed
    assert emu.sample().startswith(b"*000114.69")


def test_driver_decodes_emulator_output() -> None:
    emu = ParoEmulator(lambda: 101_325.0 + 10_000.0, unit=4)
    d = ParoDriver("loop://", unit=4, water_density=1000.0, gravity=10.0)
    emu.handle(d.command("P4"))
    out = d.feed(emu.sample() + emu.sample(), 0.0) + d.feed(emu.sample(), 0.125)
    assert [round(m.values["depth"], 6) for m in out] == [1.0, 1.0, 1.0]
    assert [m.t for m in out] == [0.0, 0.0, 0.125]
