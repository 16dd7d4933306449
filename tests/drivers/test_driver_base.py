"""The serial-driver bases own the port keywords and the line framer's decode loop; ``feed``
is the entry point for bytes that do not come through the port."""

from __future__ import annotations

import pytest
from rovd.drivers import SENSORS, Measurement, sensor_driver_class
from rovd.drivers.framing import RateGate
from rovd.drivers.serial_base import LineSensorDriver, PortOptions


@pytest.mark.parametrize("name", sorted(SENSORS))
def test_every_driver_takes_the_port_options(name: str) -> None:
    cls = sensor_driver_class(name)
    d = cls("loop://")
    assert d.baudrate == cls.default_baudrate and d.reconnect_delay_s == 0.5
    port: PortOptions = {"baudrate": 19200, "reconnect_delay_s": 0.01}
    d = cls("loop://", **port)
    assert (d.baudrate, d.reconnect_delay_s) == (19200, 0.01)
    with pytest.raises(TypeError):
        cls("loop://", baud=19200)  # a misspelt option is an error, not ignored


class Counter(LineSensorDriver):
    """A new line protocol: ``#<int>`` lines; only the line parser is written here."""

    name = "counter"
    frame_starts = b"#"
    max_line = 8

    def __init__(self, url: str, *, gated: bool = False, **port) -> None:
        super().__init__(url, **port)
        if gated:
            self._gate = RateGate(1.0, 0.5, 1.0, seed_count=1)

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        if not frame[1:].isdigit():
            self.health.reject("field")
            return []
        v = float(frame[1:])
        return self._admit(Measurement(t=t, sensor=self.name, values={"n": v}), v)


def test_a_line_protocol_gets_the_decode_loop_from_the_base() -> None:
    d = Counter("loop://")
    assert d.feed(b"xx#1", 1.0) == []  # a partial line is kept
    out = d.feed(b"2\r\nnoise#x\n#123456789\n#7\n", 2.0)
    assert [(m.t, m.values["n"]) for m in out] == [(1.0, 12.0), (2.0, 7.0)]
    assert d.skipped_bytes == 2 + 5  # "xx" and "noise"
    assert d.health.rejected == {"field": 1, "overflow": 1}
    assert d.latest is out[-1] and d.health.accepted == 2


def test_the_rate_gate_is_owned_and_reset_with_the_framer() -> None:
    d = Counter("loop://", gated=True)
    d.feed(b"#1\n#9\n", 0.0)
    assert d.health.rejected == {"rate": 1}
    d._reset_decoder()  # what a reconnect does
    assert [m.values["n"] for m in d.feed(b"#9\n", 5.0)] == [9.0]  # re-seeded
