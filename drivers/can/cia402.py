"""CANopen CiA 402 current-mode amplifiers through the ``canopen`` package (paper §IV).

The paper's thrusters run on current-mode amplifiers commanded with ``i_c = τ / k_t``; here each
amplifier is a CiA 402 drive in Profile Torque mode (4) whose target torque 0x6071 is taken as
per mille of its rated current 0x6075 (HARDWARE_PROTOCOLS.md §5.1, §5.4).

Start-up (:meth:`Cia402Backend.start`, the only blocking part, run in an executor because
canopen's SDO and state-machine helpers busy-wait): for each node, prove presence by SDO, NMT
PRE-OPERATIONAL, check profile torque support and the rated current against config, select
mode 4, write heartbeat producer 0x1017, consumer 0x1016 (watching our heartbeat), the abort
option 0x6007, the RPDO deadline (0x1400 sub 5) and the PDO layout of :mod:`.cia402_od`; then
NMT start and canopen's ``BaseNode402.state = 'OPERATION ENABLED'`` with zero target.

Run time (:meth:`send`, every control tick, never a timer or kernel periodic task that would
keep a stale current alive if the loop hung): one RPDO1 per amplifier (controlword, target),
plus our own heartbeat when due. TPDO1 (statusword, actual current), heartbeats and EMCY are
taken from canopen's notifier thread and only stored; the loop reads them with :meth:`status`.
Heartbeat loss uses this backend's clock: a node is lost when its last heartbeat is older than
three heartbeat periods (canopen has no heartbeat-loss timer).
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence

import can
import canopen
from canopen.profiles.p402 import BaseNode402

from . import cia402_od as od
from .base import (
    AmplifierParams,
    AmplifierStatus,
    BusParams,
    StartupError,
    ThrusterBackend,
    ThrusterError,
    check_currents,
    send_error_kind,
)
from .bus import DropOwnFrames, echoes_own_frames, make_bus

LOST_PERIODS = 3.0
"""An amplifier is lost when its heartbeat is older than this many heartbeat periods."""


class _ErrorFrameCounter(can.Listener):
    """Counts CAN error frames (socketcan delivers them when error reporting is on)."""

    def __init__(self, backend: ThrusterBackend):
        self.backend = backend

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.backend.count("error_frame")

    def on_error(self, exc: Exception) -> None:
        self.backend.count("receive_failed")


class Cia402Backend(ThrusterBackend):
    """Five (or any number of) CiA 402 amplifiers on one CAN bus.

    ``units``: per amplifier ``node_id``, ``current_limit`` [A], ``rated_current`` [A];
    ``bus``: interface, channel and supervision times (see :class:`BusParams`); ``clock``: the
    monotonic clock [s] for heartbeat ages and our heartbeat's schedule (inject one in tests);
    ``status_period`` [s]: TPDO1 event timer asked of each drive.
    """

    def __init__(
        self,
        units: Sequence[AmplifierParams],
        bus: BusParams,
        *,
        clock: Callable[[], float] = time.monotonic,
        status_period: float = 0.01,
    ):
        super().__init__()
        if not units:
            raise ValueError("no amplifiers configured")
        self.nodes = [u.node_id for u in units]
        self._limit = {u.node_id: float(u.current_limit) for u in units}
        self._rated = {u.node_id: float(u.rated_current) for u in units}
        self.bus_params = bus
        self._clock = clock
        self.status_period = status_period
        self._network: canopen.Network | None = None
        self._bus: can.BusABC | None = None
        self._drives: dict[int, BaseNode402] = {}
        self._started = False
        self._closed = False
        self._lock = threading.Lock()  # serialises sends from the loop with stop()
        # Written by canopen's notifier thread; single item assignments (atomic in CPython).
        self._hb_time: dict[int, float] = {}
        self._nmt: dict[int, int] = {}
        self._statusword: dict[int, int] = {}
        self._actual: dict[int, int] = {}
        self._emcy: dict[int, int] = {}
        self._next_master_hb = -math.inf
        self._cob = {n: od.RPDO1_BASE + n for n in self.nodes}

    # -- the contract -----------------------------------------------------------------------

    async def start(self) -> None:
        """Open the bus, configure every drive and enable it with zero target (blocking work in
        the default executor).

        Raises:
            StartupError: a drive did not answer, lacks profile torque, disagrees with config on
                its rated current, or did not reach OPERATION ENABLED before ``startup_timeout``.
            ThrusterError: the backend was already started or stopped.
        """
        if self._started or self._closed:
            raise ThrusterError("start() may be called once, before stop()")
        loop = asyncio.get_running_loop()
        try:
            await loop.run_in_executor(None, self._start_blocking)
        except BaseException:
            self.close()
            raise
        self._started = True

    def send(self, currents: Sequence[float]) -> None:
        """One RPDO1 per drive with ``currents`` [A] (clipped to each limit), now.

        If any drive is faulted, lost or not OPERATION ENABLED, every drive gets zero instead
        (counted as ``unhealthy_zeroed``): one failed thruster makes the wrench unpredictable.

        Raises:
            ValueError: non-finite or missing entry (nothing is sent).
            ThrusterError: not started (or already stopped).
        """
        check_currents(currents, len(self.nodes))
        if not self._started:
            raise ThrusterError("thruster backend not started")
        now = self._clock()
        if self._healthy(now):
            values = [
                od.amps_to_permille(max(-self._limit[n], min(self._limit[n], c)), self._rated[n])
                for n, c in zip(self.nodes, currents, strict=True)
            ]
        else:
            self.count("unhealthy_zeroed")
            values = [0] * len(self.nodes)
        self._send_targets(values, od.CW_ENABLE_OPERATION)
        self._master_heartbeat(now)

    def zero(self) -> None:
        """Zero target current on every drive now (keeps them enabled); no-op before start."""
        if self._bus is None:
            return
        self._send_targets([0] * len(self.nodes), od.CW_ENABLE_OPERATION)
        if self._started:
            self._master_heartbeat(self._clock())

    def status(self) -> list[AmplifierStatus]:
        """Last statusword, actual current [A] and heartbeat of every drive, config order."""
        now = self._clock()
        out = []
        for n in self.nodes:
            sw = self._statusword.get(n, 0)
            age = now - self._hb_time[n] if n in self._hb_time else math.inf
            out.append(
                AmplifierStatus(
                    node=n,
                    statusword=sw,
                    state=od.state_name(sw),
                    current=od.permille_to_amps(self._actual.get(n, 0), self._rated[n]),
                    heartbeat_age=age,
                    lost=age > self._lost_after,
                    fault=bool(sw & od.SW_FAULT_BIT),
                    nmt=od.NMT_NAMES.get(self._nmt.get(n, -1), "UNKNOWN"),
                    error_code=self._emcy.get(n, 0),
                )
            )
        return out

    def lost(self, now: float) -> list[int]:
        """Node ids whose last heartbeat is older than 3 heartbeat periods at ``now`` [s]."""
        return [
            n
            for n in self.nodes
            if n not in self._hb_time or now - self._hb_time[n] > self._lost_after
        ]

    async def stop(self) -> None:
        """Zero, then disable (controlword *shutdown*), NMT PRE-OPERATIONAL, close. Idempotent."""
        self.close()

    # -- beyond the contract ----------------------------------------------------------------

    def close(self) -> None:
        """Synchronous :meth:`stop`, for ``finally`` blocks and exit handlers."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._started = False
        if self._bus is not None:
            zeros = [0] * len(self.nodes)
            self._send_targets(zeros, od.CW_ENABLE_OPERATION)
            self._send_targets(zeros, od.CW_SHUTDOWN)
            for n in self.nodes:
                self._send_raw(0x000, bytes([0x80, n]))  # NMT enter PRE-OPERATIONAL
        if self._network is not None:
            try:
                self._network.disconnect()
            except Exception:
                self.count("close_failed")
        elif self._bus is not None:
            self._bus.shutdown()
        self._network = None
        self._bus = None

    @property
    def started(self) -> bool:
        """True between a successful :meth:`start` and :meth:`stop`."""
        return self._started

    # -- internals --------------------------------------------------------------------------

    @property
    def _lost_after(self) -> float:
        return LOST_PERIODS * self.bus_params.heartbeat_period

    def _healthy(self, now: float) -> bool:
        for n in self.nodes:
            sw = self._statusword.get(n, 0)
            if od.state_name(sw) != "OPERATION ENABLED":
                return False
            if n not in self._hb_time or now - self._hb_time[n] > self._lost_after:
                return False
        return True

    def _send_raw(self, can_id: int, data: bytes) -> bool:
        bus = self._bus
        if bus is None:
            return False
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        try:
            bus.send(msg)
            return True
        except Exception as e:
            # Never let the bus crash the loop; the count (and lost heartbeats) tell the story.
            self.count(send_error_kind(e))
        return False

    def _send_targets(self, values: Sequence[int], controlword: int) -> None:
        pack = od.PDO_FORMAT.pack
        for n, v in zip(self.nodes, values, strict=True):
            self._send_raw(self._cob[n], pack(controlword, v))

    def _master_heartbeat(self, now: float) -> None:
        if now >= self._next_master_hb:
            self._send_raw(od.HEARTBEAT_BASE + self.bus_params.master_node_id, b"\x05")
            self._next_master_hb = now + self.bus_params.master_heartbeat_period

    def _on_heartbeat(self, can_id: int, data: bytearray, _timestamp: float) -> None:
        if data:
            node = can_id - od.HEARTBEAT_BASE
            self._nmt[node] = data[0] & 0x7F
            self._hb_time[node] = self._clock()

    def _on_tpdo(self, can_id: int, data: bytearray, _timestamp: float) -> None:
        if len(data) >= od.PDO_FORMAT.size:
            sw, actual = od.PDO_FORMAT.unpack_from(data)
            node = can_id - od.TPDO1_BASE
            self._statusword[node] = sw
            self._actual[node] = actual

    def _on_emcy(self, can_id: int, data: bytearray, _timestamp: float) -> None:
        if len(data) >= 2:
            self._emcy[can_id - od.EMCY_BASE] = int.from_bytes(data[:2], "little")
            self.count("emcy")

    def _open(self) -> None:
        p = self.bus_params
        self._bus = make_bus(p.interface, p.channel, p.bitrate)
        network = canopen.Network(self._bus)
        network.NOTIFIER_CYCLE = 0.1  # bounds how long stop() waits for the receive thread
        if echoes_own_frames(p.interface):
            own = {0x000, od.HEARTBEAT_BASE + p.master_node_id}
            for n in self.nodes:
                own |= {od.RPDO1_BASE + n, od.SDO_RX_BASE + n}
            network.listeners = [DropOwnFrames(network.listeners[0], own)]
        network.listeners.append(_ErrorFrameCounter(self))
        for n in self.nodes:
            drive = BaseNode402(n, od.build_od(n, round(self._rated[n] * 1000)))
            # canopen's per-transition budget is 0.4 s; the overall bound is startup_timeout.
            drive.TIMEOUT_SWITCH_STATE_FINAL = max(0.8, p.startup_timeout)
            network.add_node(drive)
            self._drives[n] = drive
            network.subscribe(od.HEARTBEAT_BASE + n, self._on_heartbeat)
            network.subscribe(od.TPDO1_BASE + n, self._on_tpdo)
            network.subscribe(od.EMCY_BASE + n, self._on_emcy)
        network.connect()
        self._network = network

    def _start_blocking(self) -> None:
        p = self.bus_params
        deadline = time.monotonic() + p.startup_timeout
        try:
            self._open()
        except Exception as e:
            raise StartupError(f"cannot open CAN bus {p.interface}:{p.channel}: {e}") from e
        for n in self.nodes:
            self._configure(n, deadline)
        for n in self.nodes:
            self._drives[n].nmt.state = "OPERATIONAL"
        for n in self.nodes:
            self._wait(
                lambda n=n: self._nmt.get(n) == od.NMT_CODES["OPERATIONAL"],
                deadline,
                f"node {n}: no OPERATIONAL heartbeat after NMT start",
            )
        for n in self.nodes:
            self._enable(n, deadline)

    def _configure(self, n: int, deadline: float) -> None:
        p = self.bus_params
        drive = self._drives[n]
        while True:  # presence: the first SDO answer (a drive may still be booting)
            try:
                drive.sdo[0x1000].raw  # noqa: B018 - the read is the probe
                break
            except Exception as e:
                if time.monotonic() > deadline:
                    raise StartupError(f"node {n}: no SDO answer ({e})") from e
        try:
            drive.nmt.state = "PRE-OPERATIONAL"
            if not drive.sdo[0x6502].raw & od.SUPPORTED_PROFILE_TORQUE:
                raise StartupError(f"node {n}: drive does not support profile torque (0x6502)")
            rated_ma = drive.sdo[0x6075].raw
            want_ma = self._rated[n] * 1000.0
            if abs(rated_ma - want_ma) > 0.01 * want_ma:
                raise StartupError(
                    f"node {n}: drive's rated current 0x6075 = {rated_ma} mA, config says "
                    f"{self._rated[n]} A; per-mille targets would be wrong"
                )
            drive.sdo[0x6071].raw = 0
            drive.sdo[0x6060].raw = od.MODE_PROFILE_TORQUE
            mode = drive.sdo[0x6061].raw
            if mode != od.MODE_PROFILE_TORQUE:
                raise StartupError(f"node {n}: mode display 0x6061 = {mode}, wanted 4")
            drive.sdo[0x1017].raw = round(p.heartbeat_period * 1000)
            consumer_ms = round(LOST_PERIODS * p.master_heartbeat_period * 1000)
            drive.sdo[0x1016][1].raw = p.master_node_id << 16 | consumer_ms
            drive.sdo[0x6007].raw = 2  # abort connection: disable voltage
            self._map_pdos(drive)
            # Mode 0x6060/0x6061 are set once by SDO above on purpose; canopen would warn that
            # they are not PDO-mapped.
            p402_log = logging.getLogger("canopen.profiles.p402")
            level = p402_log.level
            p402_log.setLevel(logging.ERROR)
            try:
                drive.setup_402_state_machine(read_pdos=False)
            finally:
                p402_log.setLevel(level)
        except StartupError:
            raise
        except Exception as e:
            raise StartupError(f"node {n}: configuration by SDO failed: {e}") from e

    def _map_pdos(self, drive: BaseNode402) -> None:
        n = drive.id
        for k in (2, 3, 4):
            for maps, base in ((drive.rpdo, od.RPDO1_BASE), (drive.tpdo, od.TPDO1_BASE)):
                m = maps[k]
                m.clear()
                m.cob_id = base + 0x100 * (k - 1) + n
                m.enabled = False
        rpdo = drive.rpdo[1]
        rpdo.clear()
        rpdo.add_variable(0x6040)
        rpdo.add_variable(0x6071)
        rpdo.cob_id = od.RPDO1_BASE + n
        rpdo.trans_type = 255
        # RPDO event timer = deadline monitoring: the drive zeroes current without setpoints.
        rpdo.event_timer = round(self.bus_params.command_timeout * 1000)
        rpdo.enabled = True
        tpdo = drive.tpdo[1]
        tpdo.clear()
        tpdo.add_variable(0x6041)
        tpdo.add_variable(0x6078)
        tpdo.cob_id = od.TPDO1_BASE + n
        tpdo.trans_type = 255
        tpdo.event_timer = max(1, round(self.status_period * 1000))
        tpdo.enabled = True
        drive.rpdo.save()
        drive.tpdo.save()
        rpdo["Controlword"].raw = 0
        rpdo["Target torque"].raw = 0

    def _enable(self, n: int, deadline: float) -> None:
        drive = self._drives[n]
        try:
            drive.tpdo_values[0x6041] = drive.sdo[0x6041].raw
            drive.state = "OPERATION ENABLED"  # blocks: walks the 402 state machine
        except Exception as e:
            sw = self._statusword.get(n, 0)
            raise StartupError(
                f"node {n}: not OPERATION ENABLED (statusword 0x{sw:04X}, {od.state_name(sw)}): {e}"
            ) from e
        self._wait(
            lambda: od.state_name(self._statusword.get(n, 0)) == "OPERATION ENABLED",
            deadline,
            f"node {n}: no OPERATION ENABLED status PDO",
        )

    @staticmethod
    def _wait(cond: Callable[[], bool], deadline: float, reason: str) -> None:
        while not cond():
            if time.monotonic() > deadline:
                raise StartupError(reason)
            time.sleep(0.001)
