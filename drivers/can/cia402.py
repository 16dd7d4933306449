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
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence

import can
import canopen

from . import cia402_od as od
from . import logfilter
from .base import (
    LOST_PERIODS,
    AmplifierParams,
    AmplifierStatus,
    BusParams,
    StartupError,
    ThrusterBackend,
)
from .bus import echoes_own_frames
from .buswatch import BusWatch, OwnFrameLedger, claimed_ids, describe

log = logging.getLogger(__name__)

RATE_WINDOW_S = 1.0
"""Heartbeats and status PDOs are counted over this window to spot a second sender."""

_HINT = {
    "SWITCH ON DISABLED": " (its heartbeat watch or abort-connection reaction?)",
    "READY TO SWITCH ON": " (a controlword from another node?)",
    "SWITCHED ON": " (a controlword from another node?)",
    "QUICK STOP ACTIVE": " (a quick stop from another node?)",
}


class _DrainingNotifier(can.Notifier):
    """python-can's notifier on the event loop, reading every frame that is waiting when the
    bus's descriptor is readable (up to ``DRAIN_MAX``), not one per pass of the loop: our
    five setpoints' echoes and the drives' status frames come in bursts, and each pass of the
    loop costs as much as a frame."""

    DRAIN_MAX = 64

    def _on_message_available(self, bus: can.BusABC) -> None:
        for _ in range(self.DRAIN_MAX):
            try:
                msg = bus.recv(0)
                if msg is None:
                    return
                self._on_message_received(msg)
            except Exception as exc:
                # As the receive thread does: the listeners' on_error counts it (a malformed
                # datagram, a bus error) and reception goes on; an error nobody handles is
                # raised to the event loop's handler, which logs it and keeps the reader.
                if not self._on_error(exc):
                    raise


class _ErrorFrameCounter(can.Listener):
    """Counts CAN error frames (socketcan delivers them when error reporting is on)."""

    def __init__(self, backend: ThrusterBackend):
        self.backend = backend

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.backend.count("error_frame")

    def on_error(self, exc: Exception) -> None:
        self.backend.count("receive_failed")


class _Heard:
    """What the notifier thread last heard from one drive (single assignments only)."""

    def __init__(self) -> None:
        self.hb_time: float | None = None
        self.hb_seq = 0
        self.nmt = -1
        self.tpdo_time: float | None = None
        self.tpdo_seq = 0
        self.statusword = 0
        self.actual = 0  # per mille
        self.emcy = 0
        self.hb_window = (0.0, 0)  # (start, count)
        self.tpdo_window = (0.0, 0)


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
    the command.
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
        self._rated = {u.node_id: float(u.rated_current) for u in units}
        self.status_period = status_period
        self.stall_tolerance = stall_tolerance
        self.enable_timeout = enable_timeout
        self.listen_s = 3.0 * bus.master_heartbeat_period if listen_s is None else listen_s
        self.mismatch_s = mismatch_s
        self._log_filter = logfilter.install()
        self._network: canopen.Network | None = None
        self._drives: dict[int, canopen.RemoteNode] = {}
        self._touched = False  # any frame sent to the drives: only then does close() talk
        self._heard = {n: _Heard() for n in self.nodes}
        self._next_master_hb = -math.inf
        self._cob = {n: od.RPDO1_BASE + n for n in self.nodes}
        self._claimed = claimed_ids(self.nodes, bus.master_node_id)
        self._ledger: OwnFrameLedger | None = None
        # Drives' operation as rovd drives it: "disabled" -> "enabling" -> "enabled".
        self.drive_state = "disabled"
        self._arm_t0 = 0.0
        self._arm_fail: str | None = None
        self._arm_seq: dict[int, int] = {}
        self._nmt_sent: dict[int, float] = {}
        self._disarmed_at = 0.0
        self._guard_sent: dict[int, float] = {}
        self._cmd: dict[int, deque[tuple[float, float]]] = {n: deque() for n in self.nodes}
        self._mis_since: dict[int, float | None] = dict.fromkeys(self.nodes)
        self._mis_seq: dict[int, int] = dict.fromkeys(self.nodes, 0)
        self._last_faults_call: float | None = None
        self._grace_until = -math.inf
        self._events: deque[tuple[str, str]] = deque()  # (key, reason) from the notifier
        self._event_counts: dict[str, int] = {}
        self._needs_config: set[int] = set()
        self._reinit_thread: threading.Thread | None = None
        self._reinit_errors: dict[int, str] = {}
        self.receiving = "notifier thread"  # where received frames are handled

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
        network.notifier = _DrainingNotifier(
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
        if not enable:
            if self.drive_state != "disabled":
                self._disarm(now)
            else:
                self._guard_disabled(now)
            self._master_heartbeat(now)
            return self._zeros
        if self.drive_state == "disabled":
            self._begin_enable(now)
        out = self._zeros
        if self.drive_state == "enabling":
            cws = self._enable_step(now)
            for n, cw in cws.items():
                if cw is not None:
                    self._send_raw(self._cob[n], od.PDO_FORMAT.pack(cw, 0))
        else:
            out = self._send_enabled(now, currents)
        self._master_heartbeat(now)
        return out

    def zero(self) -> None:
        """Zero target current on every drive now (their state is left as it is); no-op before
        anything was sent to them."""
        if self._bus is None or not self._touched:
            return
        if self.drive_state == "enabled":
            self._send_targets([0] * len(self.nodes), od.CW_ENABLE_OPERATION)
        if self._started:
            self._master_heartbeat(self._clock())

    def status(self) -> list[AmplifierStatus]:
        """Last statusword, actual current [A] and heartbeat of every drive, config order."""
        now = self._clock()
        out = []
        for n in self.nodes:
            h = self._heard[n]
            sw = h.statusword
            age = self.heartbeat_age(n, now)
            out.append(
                AmplifierStatus(
                    node=n,
                    statusword=sw,
                    state=od.state_name(sw),
                    current=od.permille_to_amps(h.actual, self._rated[n]),
                    heartbeat_age=age,
                    lost=age > self.lost_after,
                    fault=bool(sw & od.SW_FAULT_BIT),
                    nmt=od.NMT_NAMES.get(h.nmt, "UNKNOWN"),
                    error_code=h.emcy,
                    status_age=math.inf if h.tpdo_time is None else now - h.tpdo_time,
                )
            )
        return out

    def last_heard(self, node: int) -> float | None:
        """When ``node``'s last heartbeat arrived (backend clock) [s]; None if never."""
        return self._heard[node].hb_time

    def faults(self, now: float, lateness: float = 0.0) -> list[str]:
        """Every reason to stop the vehicle at ``now`` [s]; see the module docstring."""
        gap = 0.0 if self._last_faults_call is None else now - self._last_faults_call
        self._last_faults_call = now
        if max(lateness, gap) > 0.5 * self.lost_after:
            # We were not listening: what is queued for the notifier is heard first.
            self._grace_until = max(self._grace_until, now + self.lost_after)
        excuse = now < self._grace_until
        reasons = self._drain_events()
        reasons += self._reinit_errors.values()
        for n in self.nodes:
            h = self._heard[n]
            if h.hb_time is None:
                reasons.append(f"amplifier {n}: lost (no heartbeat heard)")
                self._needs_config.add(n)
            elif now - h.hb_time > self.lost_after and not excuse:
                reasons.append(f"amplifier {n}: lost (no heartbeat for {now - h.hb_time:.2f} s)")
                self._needs_config.add(n)
        if self.drive_state == "enabled":
            reasons += self._enabled_faults(now, excuse)
        elif self.drive_state == "enabling" and self._arm_fail:
            reasons.append(self._arm_fail)
        elif self.drive_state == "disabled":
            reasons += self._disabled_faults()
        return reasons

    def reinit(self) -> None:
        """Re-configure drives that rebooted or dropped out and fault-reset faulted ones, in a
        thread; failures are reported by :meth:`faults` until the next successful reinit."""
        if not self._started or self.drive_state != "disabled":
            return
        if self._reinit_thread is not None and self._reinit_thread.is_alive():
            return
        self._reinit_errors = {}
        self._reinit_thread = threading.Thread(
            target=self._reinit_blocking, name="cia402-reinit", daemon=True
        )
        self._reinit_thread.start()

    def diagnostics(self) -> dict[str, object]:
        """Error and bus-watch counters, the drives' operation and the suppressed log lines."""
        own = self._ledger
        return {
            "drives": self.drive_state,
            "receiving": self.receiving,
            "errors": dict(self.errors),
            "foreign_frames": dict(self._event_counts),
            "own_frames_sent": {f"0x{k:03X}": v for k, v in own.sent.items()} if own else {},
            "own_echoes_expired": own.expired if own else 0,
            "needs_config": sorted(self._needs_config.copy()),
            "reinit_running": bool(self._reinit_thread and self._reinit_thread.is_alive()),
            "log_lines_suppressed": self._log_filter.suppressed,
        }

    def _release(self) -> None:
        """Disable voltage, NMT PRE-OPERATIONAL, close the bus. A backend that never sent a
        frame to the drives (e.g. refused at start-up) does not send one now."""
        if self._bus is not None and self._touched:
            self._send_targets([0] * len(self.nodes), od.CW_DISABLE_VOLTAGE)
            for n in self.nodes:
                self._nmt(od.NMT_ENTER_PREOP, n)
        self.drive_state = "disabled"
        if self._network is not None:
            try:
                self._network.disconnect()
            except Exception:
                self.count("close_failed")
        elif self._bus is not None:
            self._bus.shutdown()
        self._network = None

    # -- operation: disabled / enabling / enabled ---------------------------------------------

    def _disarm(self, now: float) -> None:
        self._send_targets([0] * len(self.nodes), od.CW_DISABLE_VOLTAGE)
        for n in self.nodes:
            self._nmt(od.NMT_ENTER_PREOP, n)
        if self.drive_state != "disabled":
            log.info("amplifiers out of operation (disable voltage, NMT pre-operational)")
        self.drive_state = "disabled"
        self._disarmed_at = now
        self._arm_fail = None
        self._guard_sent.clear()

    def _guard_disabled(self, now: float) -> None:
        """A drive heard OPERATIONAL after we put it in PRE-OPERATIONAL was started by someone
        else: put it back (at most every 0.1 s); :meth:`faults` reports it."""
        for n in self._operational_while_disabled():
            if now - self._guard_sent.get(n, -math.inf) >= 0.1:
                self._guard_sent[n] = now
                self._send_raw(self._cob[n], od.PDO_FORMAT.pack(od.CW_DISABLE_VOLTAGE, 0))
                self._nmt(od.NMT_ENTER_PREOP, n)

    def _operational_while_disabled(self) -> list[int]:
        settle = self._disarmed_at + self.bus_params.heartbeat_period
        return [
            n
            for n in self.nodes
            if (h := self._heard[n]).nmt == od.NMT_CODES["OPERATIONAL"]
            and h.hb_time is not None
            and h.hb_time > settle
        ]

    def _begin_enable(self, now: float) -> None:
        self.drive_state = "enabling"
        self._arm_t0 = now
        self._arm_fail = None
        for n in self.nodes:
            self._arm_seq[n] = self._heard[n].tpdo_seq
            self._cmd[n].clear()
            self._mis_since[n] = None
            if not self._reinit_busy():
                self._nmt(od.NMT_START, n)
                self._nmt_sent[n] = now
            else:
                self._nmt_sent[n] = -math.inf

    def _enable_step(self, now: float) -> dict[int, int | None]:
        """One controlword per drive towards OPERATION ENABLED (``None``: not yet heard in NMT
        OPERATIONAL, no RPDO); all there -> "enabled"."""
        cws: dict[int, int | None] = {}
        if self._reinit_busy():
            self._arm_t0 = now  # the bound runs from when the drives can be asked
            return cws
        waiting: list[str] = []
        for n in self.nodes:
            h = self._heard[n]
            if h.tpdo_seq <= self._arm_seq[n]:  # status PDOs come only in NMT OPERATIONAL
                cws[n] = None
                if now - self._nmt_sent[n] >= 0.1:
                    self._nmt(od.NMT_START, n)
                    self._nmt_sent[n] = now
                waiting.append(f"amplifier {n}: no status PDO (NMT {self._nmt_name(n)})")
                continue
            state = od.state_name(h.statusword)
            cw = od.step_to_enabled(state)
            if cw is None:
                self._arm_fail = self._arm_fail or (
                    f"amplifier {n}: {state} (EMCY 0x{h.emcy:04X}) while enabling; "
                    "reset to clear it"
                )
                cws[n] = od.CW_DISABLE_VOLTAGE
                continue
            cws[n] = cw
            if state != od.OE or h.nmt != od.NMT_CODES["OPERATIONAL"]:
                waiting.append(f"amplifier {n}: {state} (NMT {self._nmt_name(n)})")
        if not waiting and self._arm_fail is None:
            self.drive_state = "enabled"
            log.info("amplifiers in OPERATION ENABLED after %.3f s", now - self._arm_t0)
        elif now - self._arm_t0 > self.enable_timeout and self._arm_fail is None:
            self._arm_fail = f"{waiting[0]} after {now - self._arm_t0:.2f} s of enabling" + (
                f" (and {len(waiting) - 1} more)" if len(waiting) > 1 else ""
            )
        return cws

    def _send_enabled(self, now: float, currents: Sequence[float]) -> Sequence[float]:
        lost_after, heard, state_name, oe = self.lost_after, self._heard, od.state_name, od.OE
        bad = [
            n
            for n in self.nodes
            if state_name((h := heard[n]).statusword) != oe
            or h.hb_time is None  # never heard: lost (heartbeat_age is inf)
            or now - h.hb_time > lost_after
        ]
        pack = od.PDO_FORMAT.pack
        if bad:
            self.count("unhealthy_zeroed")
            for n in self.nodes:
                # A drive that left operation stays out: only the operator's reset brings it back.
                cw = od.CW_DISABLE_VOLTAGE if n in bad else od.CW_ENABLE_OPERATION
                self._send_raw(self._cob[n], pack(cw, 0))
                self._command(n, now, 0.0)
            return self._zeros
        out = []
        cw, to_pm, to_amps = od.CW_ENABLE_OPERATION, od.amps_to_permille, od.permille_to_amps
        rated_of, cob, limit = self._rated, self._cob, self._limit
        for n, c in zip(self.nodes, currents, strict=True):
            rated, lim = rated_of[n], limit[n]
            pm = to_pm(-lim if c < -lim else (lim if c > lim else c), rated)  # clip()
            self._send_raw(cob[n], pack(cw, pm))
            amps = to_amps(pm, rated)
            self._command(n, now, amps)
            out.append(amps)
        return out

    def _command(self, n: int, now: float, amps: float) -> None:
        q = self._cmd[n]
        if not q or q[-1][1] != amps:
            q.append((now, amps))
        # Keep one entry older than the window: it was in effect at the window's start.
        while len(q) > 1 and now - q[1][0] > 1.0:
            q.popleft()

    def _commanded_range(self, n: int, t: float) -> tuple[float, float] | None:
        """Smallest and largest current [A] commanded to ``n`` in effect during the status
        PDO's lag window before ``t`` (None: nothing commanded yet)."""
        w0 = t - (self.status_period + 0.03)
        vals = []
        held = None
        for tc, a in self._cmd[n]:
            if tc <= w0:
                held = a
            elif tc <= t:
                vals.append(a)
        if held is not None:
            vals.append(held)
        return (min(vals), max(vals)) if vals else None

    def _enabled_faults(self, now: float, excuse: bool) -> list[str]:
        out = []
        stale_after = max(LOST_PERIODS * self.status_period, 0.05)
        for n in self.nodes:
            h = self._heard[n]
            state = od.state_name(h.statusword)
            if state != od.OE:
                hint = f" (EMCY 0x{h.emcy:04X})" if "FAULT" in state else _HINT.get(state, "")
                out.append(f"amplifier {n}: {state} while commanding{hint}")
            if h.nmt != od.NMT_CODES["OPERATIONAL"]:
                out.append(
                    f"amplifier {n}: NMT {self._nmt_name(n)} while commanding "
                    "(an NMT command from another node, or a reboot?)"
                )
            if excuse:
                continue
            if h.tpdo_time is None or now - h.tpdo_time > stale_after:
                age = "none" if h.tpdo_time is None else f"{now - h.tpdo_time:.2f} s"
                out.append(f"amplifier {n}: status PDOs stopped (last: {age})")
                continue
            if h.tpdo_seq != self._mis_seq[n]:
                self._mis_seq[n] = h.tpdo_seq
                rng = self._commanded_range(n, h.tpdo_time)
                actual = od.permille_to_amps(h.actual, self._rated[n])
                if rng is not None:
                    lo, hi = rng
                    tol = max(0.05 * self._rated[n], 0.1 * max(abs(lo), abs(hi)))
                    if lo - tol <= actual <= hi + tol:
                        self._mis_since[n] = None
                    elif self._mis_since[n] is None:
                        self._mis_since[n] = h.tpdo_time
            since = self._mis_since[n]
            if since is not None and now - since > self.mismatch_s:
                lo, hi = self._commanded_range(n, now) or (0.0, 0.0)
                cmd = f"{lo:.2f} A" if lo == hi else f"{lo:.2f}..{hi:.2f} A"
                actual = od.permille_to_amps(h.actual, self._rated[n])
                out.append(
                    f"amplifier {n}: actual {actual:.2f} A against {cmd} commanded for "
                    f"{now - since:.2f} s"
                )
        return out

    def _disabled_faults(self) -> list[str]:
        return [
            f"amplifier {n}: NMT OPERATIONAL while rovd commands nothing (started by another node?)"
            for n in self._operational_while_disabled()
        ]

    def _nmt_name(self, n: int) -> str:
        return od.NMT_NAMES.get(self._heard[n].nmt, "UNKNOWN")

    # -- bus watch --------------------------------------------------------------------------

    def _event(self, key: str, reason: str) -> None:
        """From the notifier thread: something seen on the bus that must stop the vehicle."""
        self._events.append((key, reason))
        self._event_counts[key] = self._event_counts.get(key, 0) + 1

    def _drain_events(self) -> list[str]:
        seen: dict[str, tuple[str, int]] = {}
        while self._events:
            key, reason = self._events.popleft()
            first, k = seen.get(key, (reason, 0))
            seen[key] = (first, k + 1)
        out = []
        for first, k in seen.values():
            reason = first if k == 1 else f"{first} ({k} frames)"
            log.warning("bus watch: %s", reason)
            out.append(reason)
        return out

    def _on_foreign(self, kind: str, msg: can.Message) -> None:
        self.count(f"foreign_{kind}")
        self._event(f"{kind}:{msg.arbitration_id:03X}", describe(kind, msg))

    def _rate_check(
        self, n: int, window: tuple[float, int], expected_period: float, what: str, stamp: float
    ):
        """Frames of one kind from node ``n`` counted over ``RATE_WINDOW_S`` of the frames' own
        receive times (``stamp``: the kernel's, on SocketCAN and udp_multicast), not of when this
        thread got to them: a notifier starved by a busy host hands over a backlog at once,
        which is no second sender."""
        now = stamp if stamp > 0.0 else self._clock()
        start, k = window
        if now < start:  # a stamp of another clock than the window's: start again
            return (now, 1)
        if now - start < RATE_WINDOW_S:
            return (start, k + 1)
        expected = (now - start) / expected_period
        if k > 2.0 * expected + 3:
            self.count(f"spoofed_{what}")
            self._event(
                f"{what}:{n}",
                f"amplifier {n}: {what} at {k / expected:.1f}x the configured rate "
                "(a second sender on its identifier?)",
            )
            self._needs_config.add(n)
        return (now, 1)

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not data:
            return
        n = can_id - od.HEARTBEAT_BASE
        h = self._heard[n]
        state = data[0] & 0x7F
        if state == od.NMT_CODES["INITIALISING"] and self._started:
            self._needs_config.add(n)
            self._event(f"boot:{n}", f"amplifier {n}: rebooted (boot-up message)")
        h.nmt = state
        h.hb_time = self._clock()
        h.hb_seq += 1
        if self._started:
            h.hb_window = self._rate_check(
                n, h.hb_window, self.bus_params.heartbeat_period, "heartbeats", timestamp
            )

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) >= od.PDO_FORMAT.size:
            sw, actual = od.PDO_FORMAT.unpack_from(data)
            h = self._heard[can_id - od.TPDO1_BASE]
            h.statusword = sw
            h.actual = actual
            h.tpdo_time = self._clock()
            h.tpdo_seq += 1
            if self._started:
                # Event timer plus one frame per state change: twice the timer rate is generous.
                h.tpdo_window = self._rate_check(
                    can_id - od.TPDO1_BASE,
                    h.tpdo_window,
                    self.status_period,
                    "status PDOs",
                    timestamp,
                )

    def _on_emcy(self, can_id: int, data: bytearray, _timestamp: float) -> None:
        if len(data) >= 2:
            self._heard[can_id - od.EMCY_BASE].emcy = int.from_bytes(data[:2], "little")
            self.count("emcy")

    # -- frames out -------------------------------------------------------------------------

    def _send_raw(self, can_id: int, data: bytes) -> bool:
        if self._bus is None:
            return False
        ledger = self._ledger
        if ledger is not None:
            ledger.add(can_id, data)  # before it goes: the echo may beat the return
        self._touched = True
        sent = self._transmit(can_id, data)
        if not sent and ledger is not None:
            ledger.cancel(can_id, data)
        return sent

    def _nmt(self, command: int, node: int) -> None:
        self._send_raw(od.NMT_ID, bytes([command, node]))

    def _send_targets(self, values: Sequence[int], controlword: int) -> None:
        pack = od.PDO_FORMAT.pack
        for n, v in zip(self.nodes, values, strict=True):
            self._send_raw(self._cob[n], pack(controlword, v))

    def _master_heartbeat(self, now: float) -> None:
        if now >= self._next_master_hb:
            self._send_raw(od.HEARTBEAT_BASE + self.bus_params.master_node_id, b"\x05")
            self._next_master_hb = now + self.bus_params.master_heartbeat_period

    # -- start-up and re-initialisation ---------------------------------------------------------

    def _listen(self, bus: can.BusABC) -> None:
        """Refuse to start if another master is on the bus; nothing has been sent yet."""
        end = time.monotonic() + self.listen_s
        seen: dict[str, int] = {}
        while (left := end - time.monotonic()) > 0:
            msg = bus.recv(timeout=left)
            if msg is None or msg.is_extended_id or msg.is_error_frame:
                continue
            kind = self._claimed.get(msg.arbitration_id)
            if kind is not None:
                what = describe(kind, msg)
                seen[what.split(" (")[0]] = seen.get(what.split(" (")[0], 0) + 1
        if seen:
            what = "; ".join(f"{w} ({k}x)" for w, k in seen.items())
            raise StartupError(
                f"another master is on the bus {self.bus_params.interface}:"
                f"{self.bus_params.channel} ({what} in {self.listen_s:.2f} s of listening); "
                "refusing to configure the amplifiers: stop the other master first"
            )

    def _open(self) -> None:
        p = self.bus_params
        bus = self._open_bus()
        self._listen(bus)
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = 0.1  # bounds how long stop() waits for the receive thread
        if echoes_own_frames(p.interface):
            self._ledger = OwnFrameLedger(self._clock)
            ledger = self._ledger
            send = network.send_message

            # canopen's own frames (SDO requests, NMT) must be in the ledger as well.
            def tracked(can_id: int, data: bytes, remote: bool = False) -> None:
                data = bytes(data)
                ledger.add(can_id, data)
                try:
                    send(can_id, data, remote)
                except Exception:
                    ledger.cancel(can_id, data)
                    raise

            network.send_message = tracked  # type: ignore[method-assign]
        network.listeners = [
            BusWatch(network.listeners[0], self._claimed, self._ledger, self._on_foreign)
        ]
        network.listeners.append(_ErrorFrameCounter(self))
        for n in self.nodes:
            drive = canopen.RemoteNode(n, od.build_od(n, round(self._rated[n] * 1000)))
            network.add_node(drive)
            self._drives[n] = drive
            network.subscribe(od.HEARTBEAT_BASE + n, self._on_heartbeat)
            network.subscribe(od.TPDO1_BASE + n, self._on_tpdo)
            network.subscribe(od.EMCY_BASE + n, self._on_emcy)
        network.connect()
        self._network = network

    def _start_blocking(self) -> None:
        deadline = time.monotonic() + self.bus_params.startup_timeout
        self._open()
        self._touched = True  # from here on the drives hear from us
        for n in self.nodes:
            self._configure(n, deadline)
        for n in self.nodes:
            self._to_switch_on_disabled(n, deadline)
        self._needs_config.clear()
        self.drive_state = "disabled"
        self._disarmed_at = self._clock()
        log.info(
            "amplifiers %s configured; out of operation (SWITCH ON DISABLED, NMT "
            "pre-operational) until rovd commands current",
            self.nodes,
        )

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
            self._nmt(od.NMT_ENTER_PREOP, n)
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
            drive.sdo[0x1016][1].raw = p.master_node_id << 16 | self.consumer_ms
            drive.sdo[0x6007].raw = 2  # abort connection: disable voltage
            self._map_pdos(drive)
        except StartupError:
            raise
        except Exception as e:
            raise StartupError(f"node {n}: configuration by SDO failed: {e}") from e

    @property
    def consumer_ms(self) -> int:
        """The drives' heartbeat watch on us [ms]: three of our periods, and longer than the
        longest stall the daemon tolerates plus two periods (our heartbeat may have been due
        just before the stall)."""
        p = self.bus_params.master_heartbeat_period
        return round(max(LOST_PERIODS * p, self.stall_tolerance + 2.0 * p) * 1000)

    def _map_pdos(self, drive: canopen.RemoteNode) -> None:
        n = drive.id
        for k in (2, 3, 4):
            for maps, base in ((drive.rpdo, od.RPDO1_BASE), (drive.tpdo, od.TPDO1_BASE)):
                m = maps[k]
                m.clear()
                m.cob_id = base + 0x100 * (k - 1) + n
                m.enabled = False
        # RPDO1 (controlword, target torque); its event timer is the drive's deadline
        # monitoring: it zeroes current without setpoints. TPDO1 (statusword, actual current).
        rx_ms = round(self.bus_params.command_timeout * 1000)
        tx_ms = max(1, round(self.status_period * 1000))
        for pdo, cob_id, variables, event_ms in (
            (drive.rpdo[1], od.RPDO1_BASE + n, (0x6040, 0x6071), rx_ms),
            (drive.tpdo[1], od.TPDO1_BASE + n, (0x6041, 0x6078), tx_ms),
        ):
            pdo.clear()
            for index in variables:
                pdo.add_variable(index)
            pdo.cob_id = cob_id
            pdo.trans_type = 255
            pdo.event_timer = event_ms
            pdo.enabled = True
        drive.rpdo.save()
        drive.tpdo.save()

    def _to_switch_on_disabled(self, n: int, deadline: float) -> None:
        """By SDO (the drive is pre-operational): fault reset if faulted, then disable voltage;
        read the statusword back."""
        sdo = self._drives[n].sdo
        try:
            sw = sdo[0x6041].raw
            if od.state_name(sw) in ("FAULT", "FAULT REACTION ACTIVE"):
                sdo[0x6040].raw = od.CW_DISABLE_VOLTAGE
                sdo[0x6040].raw = od.CW_FAULT_RESET  # rising edge of bit 7
            sdo[0x6040].raw = od.CW_DISABLE_VOLTAGE
            while od.state_name(sw := sdo[0x6041].raw) != "SWITCH ON DISABLED":
                if time.monotonic() > deadline:
                    raise StartupError(
                        f"node {n}: statusword 0x{sw:04X} ({od.state_name(sw)}), "
                        "wanted SWITCH ON DISABLED"
                    )
                time.sleep(0.005)
            self._heard[n].statusword = sw
        except StartupError:
            raise
        except Exception as e:
            raise StartupError(f"node {n}: cannot disable it by SDO: {e}") from e

    def _reinit_busy(self) -> bool:
        t = self._reinit_thread
        return t is not None and t.is_alive()

    def _reinit_blocking(self) -> None:
        deadline = time.monotonic() + self.bus_params.startup_timeout
        now = self._clock()
        for n in self.nodes:
            h = self._heard[n]
            if self.heartbeat_age(n, now) > self.lost_after:
                self._reinit_errors[n] = f"amplifier {n}: cannot re-initialise: no heartbeat"
                continue
            try:
                if n in self._needs_config or h.nmt not in (
                    od.NMT_CODES["PRE-OPERATIONAL"],
                    od.NMT_CODES["OPERATIONAL"],
                ):
                    self._configure(n, deadline)
                    self._needs_config.discard(n)
                else:
                    self._nmt(od.NMT_ENTER_PREOP, n)
                self._to_switch_on_disabled(n, deadline)
            except Exception as e:
                self._reinit_errors[n] = f"amplifier {n}: re-initialisation failed: {e}"
        if self._reinit_errors:
            log.warning("re-initialisation: %s", "; ".join(self._reinit_errors.values()))
        else:
            log.info("amplifiers %s re-initialised; out of operation", self.nodes)
