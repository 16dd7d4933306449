"""LN-200 IMU heading (paper Table V: 0.01°, 20 Hz) through the project's converter frame.

The LN-200 speaks synchronous HDLC at 400 Hz, which a UART cannot receive, and its ICD is not
public (HARDWARE_PROTOCOLS.md §3). The project therefore reads it through a small
synchronous-serial-to-UART converter (microcontroller or FPGA) that checks the IMU's own
frames, sums the 400 Hz delta angles and delta velocities over 20 samples and sends one frame of
this layout at 20 Hz (big-endian, 34 bytes):

=======  ====  ===========================================================================
offset   size  field
=======  ====  ===========================================================================
0        2     sync ``A5 4C``
2        1     frame type ``01`` (summed delta angles and velocities)
3        1     status: bit 0 gyro data valid, bit 1 accelerometer data valid, bit 2 LN-200
               BIT passed, bit 7 the converter missed IMU frames in this interval
4        2     sequence number, uint16, +1 per frame, wraps
6        1     n, number of 400 Hz IMU samples summed (20 at 20 Hz; 1…200 accepted)
7        1     reserved, 0
8        12    Δθ x, y, z: int32, **2^-19 rad per count**, summed over the n samples
20       12    ΔV x, y, z: int32, **2^-14 m/s per count**, summed over the n samples
32       2     CRC-16/CCITT-FALSE over bytes 0–31: poly 0x1021, init 0xFFFF, no reflection,
               xorout 0 (check value 0x29B1 for ``"123456789"``); ``binascii.crc_hqx``
=======  ====  ===========================================================================

Axes are the LN-200 body axes after the converter's mounting rotation: x forward, y starboard,
z down, so a positive Δθ_z turns the heading clockwise seen from above, as heading does. The
driver integrates Δθ_z into the heading (``heading += Δθ_z``), which is exact for a vehicle level
in roll and pitch — the JHUROV is passively stable in both (paper §IV); the residual
(1 − cos θ cos φ) is far below the drift the gyro reset removes. Frames lost according to the
sequence number are counted under ``gap`` and, for short gaps (≤ ``max_bridge_frames``), bridged
with the rate of the next good frame; a frame carrying the previous frame's sequence number is a
repeat (a stuck converter re-sending its buffer) and is refused, ``repeat``, without integrating
its angle again. Values: ``heading`` [rad] (continuous, not wrapped),
``rate`` [rad/s] (Δθ_z over n × 2.5 ms, for display and velocity), ``dtheta_z`` [rad].
"""

from __future__ import annotations

import binascii
import math
import struct
from typing import Unpack

from .measurement import Measurement
from .serial_base import PortOptions, SerialSensorDriver

SYNC = b"\xa5\x4c"
FRAME_TYPE = 0x01
FRAME_LEN = 34
GYRO_SCALE = 2.0**-19
"""Delta angle per count [rad] (LN-200 scale factor, HARDWARE_PROTOCOLS.md §3)."""
ACCEL_SCALE = 2.0**-14
"""Delta velocity per count [m/s]."""
IMU_PERIOD_S = 0.0025
"""LN-200 sample period [s] (400 Hz)."""

STATUS_GYRO_OK = 0x01
STATUS_ACCEL_OK = 0x02
STATUS_BIT_OK = 0x04
STATUS_MISSED = 0x80

_BODY = struct.Struct(">2sBBHBB3i3i")
_CRC = struct.Struct(">H")


def crc16_ccitt(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (poly 0x1021, init 0xFFFF)."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_frame(
    dtheta: tuple[float, float, float],
    dvel: tuple[float, float, float] = (0.0, 0.0, 0.0),
    *,
    seq: int = 0,
    n: int = 20,
    status: int = STATUS_GYRO_OK | STATUS_ACCEL_OK | STATUS_BIT_OK,
) -> bytes:
    """One converter frame: summed delta angles [rad] and delta velocities [m/s] over n samples.

    Values are rounded to whole counts (2^-19 rad, 2^-14 m/s); ``seq`` is taken modulo 2^16.
    A caller integrating a true angle should carry the rounding remainder into the next frame.
    """
    counts_t = [round(a / GYRO_SCALE) for a in dtheta]
    counts_v = [round(v / ACCEL_SCALE) for v in dvel]
    body = _BODY.pack(SYNC, FRAME_TYPE, status, seq % 65536, n, 0, *counts_t, *counts_v)
    return body + _CRC.pack(crc16_ccitt(body))


class Ln200Driver(SerialSensorDriver):
    """Decoder of the converter frame; integrates Δθ_z into ``heading`` [rad].

    Options: ``initial_heading`` [rad] (heading before the first frame; the gyro reset
    re-references it), ``heading_sign`` (+1, or −1 for a converter mounted upside down),
    ``max_bridge_frames`` (longest sequence gap bridged with the current rate).
    """

    name = "ln200"
    default_baudrate = 115200

    def __init__(
        self,
        url: str,
        *,
        initial_heading: float = 0.0,
        heading_sign: float = 1.0,
        max_bridge_frames: int = 5,
        **port: Unpack[PortOptions],
    ) -> None:
        super().__init__(url, **port)
        self.heading = float(initial_heading)
        self.heading_sign = 1.0 if heading_sign >= 0 else -1.0
        self.max_bridge_frames = int(max_bridge_frames)
        self._buf = bytearray()
        self._marks: list[tuple[int, float]] = []  # (offset in _buf, arrival time of that chunk)
        self._seq: int | None = None

    def _reset_decoder(self) -> None:
        self._buf.clear()
        self._marks.clear()
        self._seq = None  # a reconnect is not a gap in the count

    def _time_at(self, i: int) -> float:
        t = self._marks[0][1]
        for off, tm in self._marks:
            if off > i:
                break
            t = tm
        return t

    def _consume(self, k: int) -> None:
        del self._buf[:k]
        marks = [(off - k, tm) for off, tm in self._marks]
        keep = [(o, tm) for o, tm in marks if o > 0]
        head = [tm for o, tm in marks if o <= 0]
        self._marks = ([(0, head[-1])] if head else []) + keep
        if not self._buf:
            self._marks.clear()

    def _decode(self, data: bytes, t: float) -> list[Measurement]:
        out: list[Measurement] = []
        self._marks.append((len(self._buf), t))
        self._buf += data
        buf = self._buf
        while True:
            i = buf.find(SYNC)
            if i == -1:
                # keep a trailing first sync byte; everything else is noise
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                self.skipped_bytes += len(buf) - keep
                self._consume(len(buf) - keep)
                break
            if i:
                self.skipped_bytes += i
                self._consume(i)
            if len(buf) < FRAME_LEN:
                break
            frame = bytes(buf[:FRAME_LEN])
            t0 = self._time_at(0)
            if _CRC.unpack_from(frame, 32)[0] != crc16_ccitt(frame[:32]):
                self.health.reject("checksum")
                self._consume(1)  # the sync pair may have been data: hunt again from the next byte
                continue
            self._consume(FRAME_LEN)
            m = self._frame(frame, t0)
            if m is not None:
                out.append(m)
        return out

    def _frame(self, frame: bytes, t: float) -> Measurement | None:
        _sync, ftype, status, seq, n, _res, _tx, _ty, tz, *_dv = _BODY.unpack_from(frame)
        if ftype != FRAME_TYPE or not 1 <= n <= 200:
            self.health.reject("framing")
            return None
        if seq == self._seq:  # the same frame again (a converter re-sending): no new angle
            self.health.reject("repeat")
            return None
        missed = 0 if self._seq is None else (seq - self._seq - 1) % 65536
        self._seq = seq
        if not status & STATUS_GYRO_OK:
            self.health.reject("status")
            return None
        dtheta = self.heading_sign * tz * GYRO_SCALE
        rate = dtheta / (n * IMU_PERIOD_S)
        if missed:
            self.health.reject("gap", missed)
            if missed <= self.max_bridge_frames:
                self.heading += dtheta * missed
        self.heading += dtheta
        if not math.isfinite(self.heading):  # cannot happen with int32 counts; belt and braces
            self.heading = 0.0
        return Measurement(
            t=t,
            sensor=self.name,
            values={"heading": self.heading, "rate": rate, "dtheta_z": dtheta},
        )
