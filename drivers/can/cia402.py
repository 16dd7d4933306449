"""CANopen CiA 402 current-mode amplifiers through the ``canopen`` package (paper §IV).

The paper's thrusters run on current-mode amplifiers commanded with ``i_c = τ / k_t``; here each
amplifier is a CiA 402 drive in Profile Torque mode (4) whose target torque 0x6071 is taken as
per mille of its rated current 0x6075 (HARDWARE_PROTOCOLS.md §5.1, §5.4).

CAN has no authentication: any node can send an RPDO. The drives are therefore kept out of
operation whenever rovd does not command current, and the bus is watched.

Start-up (:meth:`Cia402Backend.start`, the only blocking part, in an executor because canopen's
SDO client busy-waits): listen first (``listen_s``, three master heartbeat periods by default)
and refuse, without sending a frame, if another master is on the bus (a heartbeat on our master
id, RPDOs, SDO requests or NMT commands to our nodes). Then, per node: presence by SDO, NMT
PRE-OPERATIONAL, profile torque and rated current checked, mode 4, heartbeat producer 0x1017,
consumer 0x1016 (watching our heartbeat), abort option 0x6007, the RPDO deadline and the PDO
layout of :mod:`.cia402_od`; a faulted drive is fault-reset; every drive is left in SWITCH ON
DISABLED and NMT PRE-OPERATIONAL, where no RPDO from anyone is processed.

Run time (:meth:`send`, every control tick, never a timer that would keep a stale current alive
if the loop hung):

- ``enable`` false (mode off, e-stop, fault): on the first such tick every drive gets
  controlword *disable voltage* and NMT *enter pre-operational*; afterwards only our heartbeat
  is sent, and a drive heard OPERATIONAL again is put back and reported.
- ``enable`` true: NMT start, then one CiA 402 transition per tick (shutdown, switch on, enable
  operation), each confirmed by a status PDO before the next; zero targets until every drive
  reports OPERATION ENABLED; after ``enable_timeout`` it is a fault naming the drive and state.
  Then one RPDO1 (controlword, target) per drive and tick.

Supervision (:meth:`faults`, every tick): heartbeat older than three periods (lost); while
commanding, a drive not OPERATION ENABLED or not NMT OPERATIONAL, status PDOs older than three
status periods, or an actual current outside the commanded range for ``mismatch_s``; any time,
foreign frames on the identifiers rovd claims (:mod:`.buswatch`), a boot-up message, heartbeats
or status PDOs at more than twice their rate (a second sender). After a stall of the caller the
age checks wait one loss period, so that frames queued during the stall are heard first.
TPDO1, heartbeats and EMCY are taken from canopen's notifier thread and only stored.

The parts, each a class of its own, composed by :class:`Cia402Backend`: the frames to and from
the drives (:mod:`.cia402_pdo`), the CiA 402 state machine (:mod:`.cia402_states`), the
supervision (:mod:`.cia402_supervision`) and the SDO bring-up (:mod:`.cia402_setup`).
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Sequence

import canopen

from . import cia402_od as od
from . import logfilter
from .base import AmplifierParams, AmplifierStatus, BusParams, ThrusterBackend
from .bus import echoes_own_frames
from .buswatch import BusWatch, OwnFrameLedger, claimed_ids
from .cia402_pdo import DrainingNotifier, DriveFrames, ErrorFrameCounter, track_own_frames
from .cia402_setup import DriveSetup, listen
from .cia402_states import DriveStates
from .cia402_supervision import CurrentCheck, Supervision

log = logging.getLogger(__name__)


class Cia402Backend(ThrusterBackend):
    """Five (or any number of) CiA 402 amplifiers on one CAN bus.

    ``units``: per amplifier ``node_id``, ``current_limit`` [A], ``rated_current`` [A];
    ``bus``: interface, channel and supervision times (see :class:`BusParams`); ``clock``: the
    monotonic clock [s] for ages and our heartbeat's schedule (inject one in tests);
    ``status_period`` [s]: TPDO1 event timer asked of each drive; ``stall_tolerance`` [s]: the
    longest stall of the loop the daemon itself tolerates (its overrun limit): the drives'
    heartbeat watch is set longer than that plus two heartbeat periods, so a stall the daemon
    accepts does not disable the drives behind its back; ``enable_timeout`` [s]: bound on
    taking every drive into operation; ``listen_s`` [s]: start-up listening time (default three
    master heartbeat periods); ``mismatch_s`` [s]: how long an actual current may disagree with
    the command. The settings are read at construction.
    """

    def __init__(
        self,
        units: Sequence[AmplifierParams],
        bus: BusParams,
        *,
        clock: Callable[[], float] = time.monotonic,
        status_period: float = 0.01,
        stall_tolerance: float = 0.0,
        enable_timeout: float = 1.0,
        listen_s: float | None = None,
        mismatch_s: float = 0.3,
    ):
        super().__init__(units, bus, clock=clock)
        rated = {u.node_id: float(u.rated_current) for u in units}
        self.status_period = status_period
        self.stall_tolerance = stall_tolerance
        self.enable_timeout = enable_timeout
        self.listen_s = 3.0 * bus.master_heartbeat_period if listen_s is None else listen_s
        self.mismatch_s = mismatch_s
        self._log_filter = logfilter.install()
        self._network: canopen.Network | None = None
        self._claimed = claimed_ids(self.nodes, bus.master_node_id)
        self._frames = DriveFrames(
            self.nodes,
            rated,
            self._limit,
            bus.master_node_id,
            bus.master_heartbeat_period,
            transmit=self._transmit,
            bus_open=lambda: self._bus is not None,
            clock=clock,
        )
        self._current = CurrentCheck(self.nodes, rated, status_period, mismatch_s)
        self._supervision = Supervision(
            self.nodes,
            self._frames.heard,
            self._current,
            self.lost_after,
            bus.heartbeat_period,
            status_period,
            clock=clock,
            count=self.count,
        )
        self._states = DriveStates(self.nodes, self._frames, enable_timeout, bus.heartbeat_period)
        self._setup = DriveSetup(
            self._frames,
            bus,
            status_period,
            stall_tolerance,
            self._supervision.needs_config,
            clock=clock,
        )
        self.receiving = "notifier thread"  # where received frames are handled

    @property
    def drive_state(self) -> str:
        """The drives' operation as rovd drives it: "disabled", "enabling" or "enabled"."""
        return self._states.state

    @property
    def consumer_ms(self) -> int:
        """The drives' heartbeat watch on us [ms] (:attr:`.cia402_setup.DriveSetup.consumer_ms`)."""
        return self._setup.consumer_ms

    # -- the contract -----------------------------------------------------------------------

    async def _start(self) -> None:
        """Listen, then configure every drive and leave it out of operation (blocking work in
        the default executor).

        Raises:
            StartupError: another master is on the bus (nothing was sent), or a drive did not
                answer, lacks profile torque, disagrees with config on its rated current or
                could not be brought to SWITCH ON DISABLED before ``startup_timeout``.
        """
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, self._start_blocking)

    def receive_in(self, loop: asyncio.AbstractEventLoop) -> None:
        """From here on, frames are read by ``loop`` between ticks (``add_reader`` on the bus's
        file descriptor), not by canopen's notifier thread: a receive thread could hold the GIL
        when the loop's timer fires and make the tick late. ``loop`` must run for as long as
        the backend is used (the control loop's own); frames that arrive during the change wait
        in the socket. A bus without a file descriptor keeps its thread."""
        network, bus = self._network, self._bus
        if network is None or bus is None or network.notifier is None:
            return
        try:
            fd = bus.fileno()
        except NotImplementedError:
            return
        if fd < 0:
            return
        network.notifier.stop(network.NOTIFIER_SHUTDOWN_TIMEOUT)
        network.notifier = DrainingNotifier(
            bus, network.listeners, network.NOTIFIER_CYCLE, loop=loop
        )
        self.receiving = "event loop"

    def _send_checked(self, currents: Sequence[float], enable: bool) -> Sequence[float]:
        """This tick's frames: see the module docstring. Returns the currents [A] commanded.

        While enabled, if any drive is faulted, lost or not OPERATION ENABLED, every drive gets
        zero instead (counted as ``unhealthy_zeroed``): one failed thruster makes the wrench
        unpredictable; :meth:`faults` says why on the same tick.
        """
        now = self._clock()
        states = self._states
        if not enable:
            if states.state != "disabled":
                states.disable(now)
            else:
                states.guard_disabled(now)
            self._frames.master_heartbeat(now)
            return self._zeros
        if states.state == "disabled":
            states.begin_enable(now, self._setup.reinit_busy)
            self._current.reset()
        out = self._zeros
        if states.state == "enabling":
            states.enable_step(now, self._setup.reinit_busy)
        else:
            out = self._send_enabled(now, currents)
        self._frames.master_heartbeat(now)
        return out

    def _send_enabled(self, now: float, currents: Sequence[float]) -> Sequence[float]:
        unhealthy = self._states.unhealthy(now, self.lost_after)
        if unhealthy:
            self.count("unhealthy_zeroed")
            self._states.hold(unhealthy)
            self._current.commanded(now, self._zeros)
            return self._zeros
        out = self._frames.send_currents(currents)
        self._current.commanded(now, out)
        return out

    def zero(self) -> None:
        """Zero target current on every drive now (their state is left as it is); no-op before
        anything was sent to them."""
        if self._bus is None or not self._frames.touched:
            return
        if self.drive_state == "enabled":
            self._frames.send_targets([0] * len(self.nodes), od.CW_ENABLE_OPERATION)
        if self._started:
            self._frames.master_heartbeat(self._clock())

    def status(self) -> list[AmplifierStatus]:
        """Last statusword, actual current [A] and heartbeat of every drive, config order."""
        now = self._clock()
        out = []
        for n in self.nodes:
            age = self.heartbeat_age(n, now)
            out.append(self._frames.status(n, now, age, lost=age > self.lost_after))
        return out

    def last_heard(self, node: int) -> float | None:
        """When ``node``'s last heartbeat arrived (backend clock) [s]; None if never."""
        return self._frames.heard[node].hb_time

    def faults(self, now: float, lateness: float = 0.0) -> list[str]:
        """Every reason to stop the vehicle at ``now`` [s]; see the module docstring."""
        supervision, states = self._supervision, self._states
        excuse = supervision.excused(now, lateness)
        reasons = supervision.events()
        reasons += self._setup.reinit_errors.values()
        reasons += supervision.lost(now, excuse)
        if states.state == "enabled":
            reasons += supervision.while_commanding(now, excuse)
        elif states.state == "enabling" and states.enable_failure:
            reasons.append(states.enable_failure)
        elif states.state == "disabled":
            reasons += supervision.started_elsewhere(states.operational_while_disabled())
        return reasons

    def reinit(self) -> None:
        """Re-configure drives that rebooted or dropped out and fault-reset faulted ones, in a
        thread; failures are reported by :meth:`faults` until the next successful reinit."""
        if not self._started or self.drive_state != "disabled":
            return
        self._setup.reinit(self.lost_after)

    def diagnostics(self) -> dict[str, object]:
        """Error and bus-watch counters, the drives' operation and the suppressed log lines."""
        own = self._frames.ledger
        return {
            "drives": self.drive_state,
            "receiving": self.receiving,
            "errors": dict(self.errors),
            "foreign_frames": dict(self._supervision.event_counts),
            "own_frames_sent": {f"0x{k:03X}": v for k, v in own.sent.items()} if own else {},
            "own_echoes_expired": own.expired if own else 0,
            "needs_config": sorted(self._supervision.needs_config.copy()),
            "reinit_running": self._setup.reinit_busy,
            "log_lines_suppressed": self._log_filter.suppressed,
        }

    def _release(self) -> None:
        """Disable voltage, NMT PRE-OPERATIONAL, close the bus. A backend that never sent a
        frame to the drives (e.g. refused at start-up) does not send one now."""
        if self._bus is not None and self._frames.touched:
            self._frames.send_targets([0] * len(self.nodes), od.CW_DISABLE_VOLTAGE)
            for n in self.nodes:
                self._frames.nmt(od.NMT_ENTER_PREOP, n)
        self._states.released()
        if self._network is not None:
            try:
                self._network.disconnect()
            except Exception:
                self.count("close_failed")
        elif self._bus is not None:
            self._bus.shutdown()
        self._network = None

    # -- frames heard (canopen's notifier thread, or the event loop's) -----------------------

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self._supervision.on_heartbeat(can_id - od.HEARTBEAT_BASE, data, timestamp, self._started)

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        n = can_id - od.TPDO1_BASE
        if self._frames.on_status(n, data) and self._started:
            self._supervision.on_status(n, timestamp)

    def _on_emcy(self, can_id: int, data: bytearray, _timestamp: float) -> None:
        if self._frames.on_emcy(can_id - od.EMCY_BASE, data):
            self.count("emcy")

    # -- start-up ---------------------------------------------------------------------------

    def _open(self) -> None:
        """The bus, listened to first (:func:`.cia402_setup.listen`), then canopen's network
        on it with the bus watch in front of its listener and the drives subscribed."""
        p = self.bus_params
        bus = self._open_bus()
        listen(bus, self._claimed, self.listen_s, f"{p.interface}:{p.channel}")
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = 0.1  # bounds how long stop() waits for the receive thread
        if echoes_own_frames(p.interface):
            self._frames.ledger = OwnFrameLedger(self._clock)
            track_own_frames(network, self._frames.ledger)
        network.listeners = [
            BusWatch(
                network.listeners[0],
                self._claimed,
                self._frames.ledger,
                self._supervision.on_foreign,
            )
        ]
        network.listeners.append(ErrorFrameCounter(self.count))
        self._setup.add_drives(network)
        for n in self.nodes:
            network.subscribe(od.HEARTBEAT_BASE + n, self._on_heartbeat)
            network.subscribe(od.TPDO1_BASE + n, self._on_tpdo)
            network.subscribe(od.EMCY_BASE + n, self._on_emcy)
        network.connect()
        self._network = network

    def _start_blocking(self) -> None:
        deadline = time.monotonic() + self.bus_params.startup_timeout
        self._open()
        self._frames.touched = True  # from here on the drives hear from us
        self._setup.bring_up(deadline)
        self._states.configured(self._clock())
        log.info(
            "amplifiers %s configured; out of operation (SWITCH ON DISABLED, NMT "
            "pre-operational) until rovd commands current",
            self.nodes,
        )
