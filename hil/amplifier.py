"""Emulated CiA 402 current-mode amplifiers for the bench (the far end of rovd.drivers.can.cia402).

Each amplifier is a canopen ``LocalNode`` on its own view of the bus, with the object
dictionary of :func:`rovd.drivers.can.cia402_od.build_od`. canopen gives the SDO server and the NMT
state; this module adds what ``LocalNode`` lacks (HARDWARE_PROTOCOLS.md §5.1):

- the CiA 402 state machine driven by the controlword (RPDO1 or SDO writes of 0x6040); quick
  stop behaves as quick stop option code 2 (0x605A): once stopped (at once, in current mode) the
  drive falls to SWITCH ON DISABLED, so a later "enable operation" does not revive it;
- NMT as a drive does it: RPDOs only in OPERATIONAL, TPDOs only in OPERATIONAL, heartbeat in
  every state; leaving OPERATIONAL while enabled disables voltage; *reset node* reboots (object
  dictionary back to its defaults, boot-up message, PRE-OPERATIONAL, SWITCH ON DISABLED) and
  *reset communication* does the same for the communication objects 0x1000-0x1FFF;
- RPDO1 decoding: target torque 0x6071 [per mille of 0x6075] becomes the applied current, but
  only in NMT OPERATIONAL and OPERATION ENABLED;
- TPDO1 (statusword, current actual) every event-timer period and on every state change;
- the heartbeat every 0x1017 ms, sent by the emulator's own thread (not canopen's periodic
  task, so that :meth:`AmplifierEmulator.set_lost` can silence it);
- its own command timeout: no RPDO1 for the RPDO deadline (0x1400 sub 5, written by the master)
  → applied current zero until setpoints come back;
- consumer heartbeat 0x1016: the master's heartbeat, once seen, missing for the consumer time →
  abort-connection reaction 0x6007 (1 fault, 2 disable voltage, 3 quick stop), current zero.

The bench plant reads the current actually applied, :meth:`AmplifierEmulator.applied_current`,
and turns it into thrust ``f = k_t · i_c``.
"""

from __future__ import annotations

import contextlib
import struct
import threading
import time
from collections.abc import Callable, Iterable, Mapping

import can
import canopen
from rovd.drivers.can import cia402_od as od
from rovd.drivers.can.bus import make_bus

_OE = "OPERATION ENABLED"
_SW = {
    "NOT READY TO SWITCH ON": 0x0000,
    "SWITCH ON DISABLED": 0x0040,
    "READY TO SWITCH ON": 0x0021,
    "SWITCHED ON": 0x0023,
    _OE: 0x0027,
    "QUICK STOP ACTIVE": 0x0007,
    "FAULT": 0x0008,
}
_CACHED = (0x1016, 0x1017, 0x1400, 0x1800, 0x6007)  # read by the tick thread via _Drive.param
_VOLTAGE_ENABLED = 0x0010  # statusword bit 4, set whenever the power stage may be on
_REMOTE = 0x0200  # bit 9: the drive follows the controlword


def next_state(state: str, cw: int, last_cw: int) -> str:
    """CiA 402 device control: the state after controlword ``cw`` in ``state``.

    Transitions (CiA 402 numbering): 2/6/8 shutdown, 3 switch on, 4/16 enable operation,
    5 disable operation, 7/9/10/12 disable voltage, 11 quick stop, 15 fault reset (rising edge
    of bit 7). A controlword that fits no transition leaves the state as it is.
    """
    if state == "FAULT":
        return "SWITCH ON DISABLED" if cw & 0x80 and not last_cw & 0x80 else state
    if not cw & 0x02:  # disable voltage
        return "SWITCH ON DISABLED" if state != "NOT READY TO SWITCH ON" else state
    if not cw & 0x04:  # quick stop
        if state == _OE:
            return "QUICK STOP ACTIVE"
        return "SWITCH ON DISABLED" if state in ("READY TO SWITCH ON", "SWITCHED ON") else state
    low = cw & 0x0F
    if low in (0x06, 0x0E):  # shutdown
        if state in ("SWITCH ON DISABLED", "SWITCHED ON", _OE):
            return "READY TO SWITCH ON"
        return state
    if low == 0x07:  # switch on / disable operation
        return "SWITCHED ON" if state in ("READY TO SWITCH ON", _OE) else state
    if low == 0x0F:  # enable operation; from ready to switch on it is transitions 3 + 4
        if state in ("SWITCHED ON", "QUICK STOP ACTIVE", "READY TO SWITCH ON"):
            return _OE
        return state
    return state


class _KeepReceiving(can.Listener):
    """Handles receive errors so python-can's Notifier thread goes on after one.

    Unhandled, the first error (ENETDOWN while a SocketCAN link is down) ends the thread and
    the emulated drives stay deaf after the link is back, which no real drive does. Handled, it
    is counted and forgotten: canopen re-raises a notifier's stored error on every send.
    """

    def __init__(self, network: canopen.Network) -> None:
        self.network = network
        self.errors = 0

    def on_message_received(self, msg: can.Message) -> None:
        pass

    def on_error(self, exc: Exception) -> None:
        self.errors += 1
        if self.network.notifier is not None:
            self.network.notifier.exception = None


class _Drive:
    """State of one emulated amplifier; guarded by ``lock``."""

    def __init__(self, node: canopen.LocalNode, rated_current: float, now: float):
        self.node = node
        self.rated = rated_current
        self.lock = threading.Lock()
        self.state = "SWITCH ON DISABLED"
        self.last_cw = 0
        self.target = 0  # per mille
        self.applied = 0.0  # [A]
        self.last_rpdo = now
        self.timed_out = False
        self.master_hb: float | None = None
        self.lost = False
        self.next_hb = now
        self.next_tpdo = now
        self.state_changed = False
        self.timeouts = 0
        self.consumer_trips = 0
        self.output_scale = 1.0  # fraction of the target the power stage delivers
        self.params: dict[tuple[int, int], int] = {}

    @property
    def statusword(self) -> int:
        sw = _SW.get(self.state, 0) | _REMOTE
        if self.state in ("READY TO SWITCH ON", "SWITCHED ON", _OE, "QUICK STOP ACTIVE"):
            sw |= _VOLTAGE_ENABLED
        return sw

    def param(self, index: int, sub: int = 0) -> int:
        """A configuration value, cached: the tick thread must not do SDO-server work."""
        key = (index, sub)
        if key not in self.params:
            obj = self.node.sdo[index][sub] if sub else self.node.sdo[index]
            self.params[key] = obj.raw
        return self.params[key]


STALL_REPORT_S = 0.05
"""[s] a gap in the emulator thread longer than this (one status period of the daemon's drives)
is recorded in :attr:`AmplifierEmulator.stalls`: the emulated drives said nothing meanwhile."""


class AmplifierEmulator:
    """A set of emulated CiA 402 amplifiers on one CAN bus.

    ``nodes``: node ids; ``rated_current`` [A]: per node (mapping) or one value for all (the
    drive's 0x6075); ``interface``/``channel``: the bus (python-can names, as in
    :func:`rovd.drivers.can.bus.make_bus`); ``tick`` [s]: the emulator thread's period (heartbeat,
    TPDO and timeout resolution); ``clock``: monotonic clock [s].
    """

    def __init__(
        self,
        nodes: Iterable[int],
        *,
        rated_current: float | Mapping[int, float] = 10.0,
        interface: str = "virtual",
        channel: str = "rovd",
        tick: float = 0.001,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.node_ids = list(nodes)
        self._rated = {
            n: float(rated_current[n] if isinstance(rated_current, Mapping) else rated_current)
            for n in self.node_ids
        }
        self.interface = interface
        self.channel = channel
        self.tick = tick
        self._clock = clock
        self._network: canopen.Network | None = None
        self._drives: dict[int, _Drive] = {}
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._watched: set[int] = set()
        self.stalls: list[tuple[float, float]] = []

    # -- public -----------------------------------------------------------------------------

    def start(self) -> None:
        """Open the bus, boot every node (boot-up message, PRE-OPERATIONAL) and run."""
        bus = make_bus(self.interface, self.channel)
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = 0.1  # quick stop()
        now = self._clock()
        for n in self.node_ids:
            node = canopen.LocalNode(n, od.build_od(n, round(self._rated[n] * 1000)))
            # Our thread produces the heartbeat; canopen's would use a periodic task.
            node._write_callbacks.remove(node.nmt.on_write)
            network.add_node(node)
            drive = _Drive(node, self._rated[n], now)
            self._drives[n] = drive
            node.add_read_callback(self._make_read(drive))
            node.add_write_callback(self._make_write(drive))
            network.subscribe(od.RPDO1_BASE + n, self._make_rpdo(drive))
        network.subscribe(0x000, self._on_nmt)
        network.listeners.append(_KeepReceiving(network))
        network.connect()
        self._network = network
        for n in self.node_ids:
            # INITIALISING → boot-up message → PRE-OPERATIONAL, as a powered-on drive does.
            self._send(od.HEARTBEAT_BASE + n, b"\x00")
            self._drives[n].node.nmt._state = od.NMT_CODES["PRE-OPERATIONAL"]
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="amp-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the bus (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._network is not None:
            self._network.disconnect()
            self._network = None

    def applied_current(self, node: int) -> float:
        """The current [A] the amplifier applies now (zero unless enabled and commanded)."""
        return self._drives[node].applied

    def state(self, node: int) -> str:
        """The amplifier's CiA 402 state name."""
        return self._drives[node].state

    def nmt_state(self, node: int) -> str:
        """The amplifier's NMT state name."""
        return self._drives[node].node.nmt.state

    def timeouts(self, node: int) -> int:
        """How often this amplifier's command timeout zeroed its current."""
        return self._drives[node].timeouts

    def set_lost(self, node: int, lost: bool) -> None:
        """Fault injection: a lost amplifier is silent (no heartbeat, TPDO or SDO answer) and
        deaf (ignores NMT and RPDOs, so its own command timeout zeroes its current)."""
        d = self._drives[node]
        net = self._network
        with d.lock:
            if lost == d.lost:
                return
            d.lost = lost
            if net is not None:
                if lost:
                    net.unsubscribe(d.node.sdo.rx_cobid, d.node.sdo.on_request)
                    net.unsubscribe(0x000, d.node.nmt.on_command)
                else:
                    net.subscribe(d.node.sdo.rx_cobid, d.node.sdo.on_request)
                    net.subscribe(0x000, d.node.nmt.on_command)
            d.next_hb = d.next_tpdo = self._clock()

    def reboot(self, node: int) -> None:
        """Fault injection: the drive resets (power glitch, watchdog): configuration lost,
        boot-up message, PRE-OPERATIONAL, SWITCH ON DISABLED."""
        d = self._drives[node]
        with d.lock:
            self._reboot(d, comm_only=False)

    def set_output_scale(self, node: int, scale: float) -> None:
        """Fault injection: the power stage delivers ``scale`` x the target (0: an open motor
        phase) while the drive's state machine says all is well."""
        d = self._drives[node]
        with d.lock:
            d.output_scale = scale
            self._apply(d)

    def inject_fault(self, node: int, code: int = 0x2310) -> None:
        """Fault injection: enter FAULT (current zero) and send EMCY ``code`` (default 0x2310,
        continuous over-current)."""
        d = self._drives[node]
        with d.lock:
            self._fault(d, code)

    # -- internals --------------------------------------------------------------------------

    def _send(self, can_id: int, data: bytes) -> None:
        net = self._network
        if net is not None and net.bus is not None:
            # A bench device does not die of a full bus either.
            with contextlib.suppress(Exception):
                net.send_message(can_id, data)

    def _set_state(self, d: _Drive, state: str) -> None:
        if state != d.state:
            d.state = state
            d.state_changed = True
        if state != _OE:
            d.applied = 0.0
            d.target = 0

    def _fault(self, d: _Drive, code: int) -> None:
        self._set_state(d, "FAULT")
        d.node.data_store.setdefault(0x603F, {})[0] = struct.pack("<H", code)
        # EMCY: error code, error register (bit 0 generic), 5 manufacturer bytes.
        self._send(od.EMCY_BASE + d.node.id, struct.pack("<HB5x", code, 0x01))

    def _apply(self, d: _Drive) -> None:
        """Applied current from the target, only when commands may drive the power stage."""
        if d.state == _OE and d.node.nmt.state == "OPERATIONAL" and not d.timed_out:
            d.applied = od.permille_to_amps(d.target, d.rated) * d.output_scale
        else:
            d.applied = 0.0

    def _controlword(self, d: _Drive, cw: int) -> None:
        self._set_state(d, next_state(d.state, cw, d.last_cw))
        d.last_cw = cw

    def _make_rpdo(self, d: _Drive) -> Callable[[int, bytearray, float], None]:
        def on_rpdo(_can_id: int, data: bytearray, _ts: float) -> None:
            with d.lock:
                if d.lost or d.node.nmt.state != "OPERATIONAL":
                    return  # CiA 301: PDOs only in OPERATIONAL
                if len(data) < od.PDO_FORMAT.size:
                    return
                cw, target = od.PDO_FORMAT.unpack_from(data)
                d.last_rpdo = self._clock()
                d.timed_out = False
                self._controlword(d, cw)
                d.target = target if d.state == _OE else 0
                self._apply(d)

        return on_rpdo

    def _make_read(self, d: _Drive) -> Callable[..., int | None]:
        def on_read(index: int, subindex: int, od: object) -> int | None:
            if index == 0x6041:
                return d.statusword
            if index == 0x6061:
                return d.node.sdo[0x6060].raw
            if index in (0x6077, 0x6078):
                return round(d.applied / d.rated * 1000)
            return None

        return on_read

    def _make_write(self, d: _Drive) -> Callable[..., None]:
        def on_write(index: int, subindex: int, od: object, data: bytes) -> None:
            # ``od`` is the written ODVariable (canopen's keyword); keep the cache current.
            if index in _CACHED:
                d.params[(index, subindex)] = od.decode_raw(data)  # type: ignore[attr-defined]
            if index == 0x6040:
                (cw,) = struct.unpack_from("<H", data)
                with d.lock:
                    self._controlword(d, cw)
                    self._apply(d)
            elif index == 0x1016 and subindex == 1:
                (value,) = struct.unpack_from("<L", data)
                if value & 0xFFFF:
                    self._watch_master(value >> 16 & 0x7F)

        return on_write

    def _on_nmt(self, _can_id: int, data: bytearray, _ts: float) -> None:
        # canopen's NmtSlave has already changed the node's NMT state; leaving OPERATIONAL
        # while enabled is a lost connection for the power stage (0x6007 reaction).
        if len(data) < 2:
            return
        for d in self._drives.values():
            if data[1] in (0, d.node.id):
                with d.lock:
                    if d.lost:
                        continue
                    if data[0] in (od.NMT_RESET_NODE, od.NMT_RESET_COMM):
                        self._reboot(d, comm_only=data[0] == od.NMT_RESET_COMM)
                        continue
                    if d.node.nmt.state != "OPERATIONAL" and d.state == _OE:
                        self._set_state(d, "SWITCH ON DISABLED")
                    d.last_rpdo = self._clock()
                    d.next_hb = self._clock()

    def _reboot(self, d: _Drive, comm_only: bool) -> None:
        """Reset node (or communication): stored values back to the object dictionary's
        defaults, boot-up message, PRE-OPERATIONAL."""
        store = d.node.data_store
        for index in list(store):
            if not comm_only or 0x1000 <= index < 0x2000:
                del store[index]
        d.params.clear()
        self._set_state(d, "SWITCH ON DISABLED")
        d.last_cw = 0
        d.master_hb = None
        d.timed_out = False
        d.node.nmt._state = od.NMT_CODES["INITIALISING"]
        self._send(od.HEARTBEAT_BASE + d.node.id, b"\x00")  # boot-up
        d.node.nmt._state = od.NMT_CODES["PRE-OPERATIONAL"]
        now = self._clock()
        d.last_rpdo = d.next_hb = d.next_tpdo = now

    def _run(self) -> None:
        last = self._clock()
        while not self._stop.wait(self.tick):
            now = self._clock()
            if now - last > STALL_REPORT_S and len(self.stalls) < 1000:
                # Real drives have their own processors; these share the host with the daemon,
                # so a host stall silences them: recorded, so that a run can be judged void.
                self.stalls.append((last, now - last))
            last = now
            for d in self._drives.values():
                with d.lock:
                    self._step(d, now)

    def _step(self, d: _Drive, now: float) -> None:
        n = d.node.id
        if d.state == "QUICK STOP ACTIVE":  # option code 2: stopped, then voltage off
            self._set_state(d, "SWITCH ON DISABLED")
        # A lost drive is cut off from the bus, not dead: its own timers still run (so its
        # command timeout zeroes the current), only what it would transmit is suppressed.
        # Own command timeout (RPDO deadline, 0x1400 sub 5 [ms]).
        deadline = d.param(0x1400, 5) / 1000.0
        if d.state == _OE and deadline > 0 and now - d.last_rpdo > deadline and not d.timed_out:
            d.timed_out = True
            d.timeouts += 1
            self._apply(d)
        # Consumer heartbeat 0x1016 sub 1: master id << 16 | time [ms]; armed by the first beat.
        consumer = d.param(0x1016, 1)
        c_ms = consumer & 0xFFFF
        if c_ms and d.master_hb is not None and now - d.master_hb > c_ms / 1000.0:
            d.master_hb = None
            d.consumer_trips += 1
            if d.state == _OE:
                reaction = d.param(0x6007)
                if reaction == 1:
                    self._fault(d, 0x8130)  # heartbeat error
                elif reaction == 2:
                    self._set_state(d, "SWITCH ON DISABLED")
                elif reaction == 3:
                    self._set_state(d, "QUICK STOP ACTIVE")
                d.applied = 0.0
        if d.lost:
            return
        # Heartbeat producer.
        hb_ms = d.param(0x1017)
        if hb_ms and now >= d.next_hb:
            self._send(od.HEARTBEAT_BASE + n, bytes([d.node.nmt._state & 0x7F]))
            d.next_hb = now + hb_ms / 1000.0
        # TPDO1: event timer and on change, in OPERATIONAL only.
        if d.node.nmt.state == "OPERATIONAL":
            ev_ms = d.param(0x1800, 5)
            if d.state_changed or (ev_ms and now >= d.next_tpdo):
                actual = round(d.applied / d.rated * 1000)
                self._send(od.TPDO1_BASE + n, od.PDO_FORMAT.pack(d.statusword, actual))
                d.next_tpdo = now + (ev_ms or 10) / 1000.0
                d.state_changed = False

    def _watch_master(self, master_node_id: int) -> None:
        """Listen for the master's heartbeat once 0x1016 names it (consumer heartbeat)."""
        net = self._network
        if net is None or master_node_id in self._watched:
            return
        self._watched.add(master_node_id)

        def on_master(_can_id: int, _data: bytearray, _ts: float) -> None:
            now = self._clock()
            for d in self._drives.values():
                if not d.lost:
                    d.master_hb = now  # single assignment; read under the lock by _step

        net.subscribe(od.HEARTBEAT_BASE + master_node_id, on_master)
