"""What must stop the vehicle about the CiA 402 drives and their bus, asked every tick.

- Lost: a drive's heartbeat older than three periods (:data:`.base.LOST_PERIODS`), or none.
- While commanding: a drive not OPERATION ENABLED or not NMT OPERATIONAL, status PDOs older than
  three status periods (silent), or an actual current outside the commanded range for
  ``mismatch_s`` (:class:`CurrentCheck`).
- Any time: foreign frames on the identifiers rovd claims (:mod:`.buswatch`), a boot-up message,
  heartbeats or status PDOs at more than twice their rate (a second sender on the identifier).

After a stall of the caller the age checks wait one loss period, so that frames queued during the
stall are heard first. What the notifier thread sees is queued as an event and reported by the
loop's next :meth:`Supervision.events`; a drive that rebooted, dropped out or sent at a second
sender's rate is marked in :attr:`Supervision.needs_config` for the next re-initialisation.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Sequence

import can

from . import cia402_od as od
from .base import LOST_PERIODS
from .buswatch import describe
from .cia402_pdo import Heard

# The backend's lines under one name, whichever of its parts writes them.
log = logging.getLogger(f"{__package__}.cia402")

RATE_WINDOW_S = 1.0
"""Heartbeats and status PDOs are counted over this window to spot a second sender."""

COMMAND_HISTORY_S = 1.0
"""Commanded currents are kept this long [s] for the comparison with the actual current."""

STATUS_LAG_S = 0.03
"""[s] beyond a status period that a status PDO's actual current may lag the command."""

_HINT = {
    "SWITCH ON DISABLED": " (its heartbeat watch or abort-connection reaction?)",
    "READY TO SWITCH ON": " (a controlword from another node?)",
    "SWITCHED ON": " (a controlword from another node?)",
    "QUICK STOP ACTIVE": " (a quick stop from another node?)",
}


class CurrentCheck:
    """The actual current of each drive (TPDO1, 0x6078) against what was commanded.

    A status PDO is compared with every command in effect during its lag window (a status
    period plus :data:`STATUS_LAG_S`), within 5 % of the rated current or 10 % of the command;
    a drive that disagrees for longer than ``mismatch_s`` [s] is reported.
    """

    def __init__(
        self,
        nodes: Sequence[int],
        rated: dict[int, float],
        status_period: float,
        mismatch_s: float,
    ):
        self.nodes = list(nodes)
        self.rated = rated
        self.status_period = status_period
        self.mismatch_s = mismatch_s
        self._commands: dict[int, deque[tuple[float, float]]] = {n: deque() for n in self.nodes}
        self._mismatch_since: dict[int, float | None] = dict.fromkeys(self.nodes)
        self._checked_seq: dict[int, int] = dict.fromkeys(self.nodes, 0)

    def reset(self) -> None:
        """Forget what was commanded (the drives are being enabled afresh)."""
        for n in self.nodes:
            self._commands[n].clear()
            self._mismatch_since[n] = None

    def commanded(self, now: float, currents: Sequence[float]) -> None:
        """The currents [A] commanded at ``now`` [s], config order."""
        for n, amps in zip(self.nodes, currents, strict=True):
            history = self._commands[n]
            if not history or history[-1][1] != amps:
                history.append((now, amps))
            # Keep one entry older than the window: it was in effect at the window's start.
            while len(history) > 1 and now - history[1][0] > COMMAND_HISTORY_S:
                history.popleft()

    def commanded_range(self, n: int, t: float) -> tuple[float, float] | None:
        """Smallest and largest current [A] commanded to ``n`` in effect during the status
        PDO's lag window before ``t`` (None: nothing commanded yet)."""
        window_start = t - (self.status_period + STATUS_LAG_S)
        values = []
        held = None
        for t_command, amps in self._commands[n]:
            if t_command <= window_start:
                held = amps
            elif t_command <= t:
                values.append(amps)
        if held is not None:
            values.append(held)
        return (min(values), max(values)) if values else None

    def check(self, n: int, heard: Heard, now: float) -> str | None:
        """Why ``n``'s actual current is wrong at ``now`` [s], or None; a new status PDO is
        compared once (the caller has checked that one was heard)."""
        t_status = heard.tpdo_time
        if heard.tpdo_seq != self._checked_seq[n] and t_status is not None:
            self._checked_seq[n] = heard.tpdo_seq
            commanded = self.commanded_range(n, t_status)
            actual = od.permille_to_amps(heard.actual, self.rated[n])
            if commanded is not None:
                lo, hi = commanded
                tol = max(0.05 * self.rated[n], 0.1 * max(abs(lo), abs(hi)))
                if lo - tol <= actual <= hi + tol:
                    self._mismatch_since[n] = None
                elif self._mismatch_since[n] is None:
                    self._mismatch_since[n] = t_status
        since = self._mismatch_since[n]
        if since is None or now - since <= self.mismatch_s:
            return None
        lo, hi = self.commanded_range(n, now) or (0.0, 0.0)
        command = f"{lo:.2f} A" if lo == hi else f"{lo:.2f}..{hi:.2f} A"
        actual = od.permille_to_amps(heard.actual, self.rated[n])
        return (
            f"amplifier {n}: actual {actual:.2f} A against {command} commanded for "
            f"{now - since:.2f} s"
        )


class Supervision:
    """The checks of the module docstring over the drives ``nodes``.

    ``heard``: what the notifier last heard per drive (:class:`.cia402_pdo.DriveFrames`);
    ``lost_after`` [s]: heartbeat age of a lost drive; ``heartbeat_period``,
    ``status_period`` [s]: the rates the drives were configured for; ``clock``: the backend's
    monotonic clock [s]; ``count``: the backend's error counters.
    """

    def __init__(
        self,
        nodes: Sequence[int],
        heard: dict[int, Heard],
        current: CurrentCheck,
        lost_after: float,
        heartbeat_period: float,
        status_period: float,
        clock: Callable[[], float],
        count: Callable[[str], None],
    ):
        self.nodes = list(nodes)
        self.heard = heard
        self.current = current
        self.lost_after = lost_after
        self.heartbeat_period = heartbeat_period
        self.status_period = status_period
        self._clock = clock
        self._count = count
        self.needs_config: set[int] = set()  # drives the next re-initialisation configures
        self.event_counts: dict[str, int] = {}
        self._events: deque[tuple[str, str]] = deque()  # (key, reason) from the notifier
        self._last_call: float | None = None
        self._grace_until = float("-inf")

    # -- the loop's thread ------------------------------------------------------------------

    def excused(self, now: float, lateness: float) -> bool:
        """Whether the age checks wait at ``now`` [s]: the caller stalled (``lateness`` or the
        gap since the last call over half a loss period) less than a loss period ago."""
        gap = 0.0 if self._last_call is None else now - self._last_call
        self._last_call = now
        if max(lateness, gap) > 0.5 * self.lost_after:
            # We were not listening: what is queued for the notifier is heard first.
            self._grace_until = max(self._grace_until, now + self.lost_after)
        return now < self._grace_until

    def lost(self, now: float, excuse: bool) -> list[str]:
        """Drives never heard, or (unless ``excuse``) not heard for ``lost_after``."""
        out = []
        for n in self.nodes:
            heard = self.heard[n]
            if heard.hb_time is None:
                out.append(f"amplifier {n}: lost (no heartbeat heard)")
                self.needs_config.add(n)
            elif now - heard.hb_time > self.lost_after and not excuse:
                out.append(f"amplifier {n}: lost (no heartbeat for {now - heard.hb_time:.2f} s)")
                self.needs_config.add(n)
        return out

    def while_commanding(self, now: float, excuse: bool) -> list[str]:
        """While the drives are enabled: state, NMT state, silence, current."""
        out = []
        stale_after = max(LOST_PERIODS * self.status_period, 0.05)
        for n in self.nodes:
            heard = self.heard[n]
            state = od.state_name(heard.statusword)
            if state != od.OE:
                hint = f" (EMCY 0x{heard.emcy:04X})" if "FAULT" in state else _HINT.get(state, "")
                out.append(f"amplifier {n}: {state} while commanding{hint}")
            if heard.nmt != od.NMT_CODES["OPERATIONAL"]:
                out.append(
                    f"amplifier {n}: NMT {heard.nmt_name} while commanding "
                    "(an NMT command from another node, or a reboot?)"
                )
            if excuse:
                continue
            if heard.tpdo_time is None or now - heard.tpdo_time > stale_after:
                age = "none" if heard.tpdo_time is None else f"{now - heard.tpdo_time:.2f} s"
                out.append(f"amplifier {n}: status PDOs stopped (last: {age})")
                continue
            wrong_current = self.current.check(n, heard, now)
            if wrong_current is not None:
                out.append(wrong_current)
        return out

    @staticmethod
    def started_elsewhere(nodes: Sequence[int]) -> list[str]:
        """While disabled: the drives ``nodes`` heard NMT OPERATIONAL."""
        return [
            f"amplifier {n}: NMT OPERATIONAL while rovd commands nothing (started by another node?)"
            for n in nodes
        ]

    def events(self) -> list[str]:
        """What the notifier thread saw since the last call, one reason per kind (with the
        number of frames), each logged."""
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

    # -- the notifier thread ----------------------------------------------------------------

    def _event(self, key: str, reason: str) -> None:
        """Something seen on the bus that must stop the vehicle."""
        self._events.append((key, reason))
        self.event_counts[key] = self.event_counts.get(key, 0) + 1

    def on_foreign(self, kind: str, msg: can.Message) -> None:
        """A frame on a claimed identifier that rovd did not send (:class:`.buswatch.BusWatch`)."""
        self._count(f"foreign_{kind}")
        self._event(f"{kind}:{msg.arbitration_id:03X}", describe(kind, msg))

    def on_heartbeat(self, n: int, data: bytearray, stamp: float, started: bool) -> None:
        """A heartbeat of drive ``n`` (``stamp``: its receive time); after start-up a boot-up
        message and a heartbeat rate over twice the configured one are events."""
        if not data:
            return
        heard = self.heard[n]
        state = data[0] & 0x7F
        if state == od.NMT_CODES["INITIALISING"] and started:
            self.needs_config.add(n)
            self._event(f"boot:{n}", f"amplifier {n}: rebooted (boot-up message)")
        heard.nmt = state
        heard.hb_time = self._clock()
        heard.hb_seq += 1
        if started:
            heard.hb_window = self._rate_check(
                n, heard.hb_window, self.heartbeat_period, "heartbeats", stamp
            )

    def on_status(self, n: int, stamp: float) -> None:
        """A status PDO of drive ``n`` was stored: its rate against twice the configured one
        (the event timer plus one frame per state change)."""
        heard = self.heard[n]
        heard.tpdo_window = self._rate_check(
            n, heard.tpdo_window, self.status_period, "status PDOs", stamp
        )

    def _rate_check(
        self, n: int, window: tuple[float, int], expected_period: float, what: str, stamp: float
    ) -> tuple[float, int]:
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
            self._count(f"spoofed_{what}")
            self._event(
                f"{what}:{n}",
                f"amplifier {n}: {what} at {k / expected:.1f}x the configured rate "
                "(a second sender on its identifier?)",
            )
            self.needs_config.add(n)
        return (now, 1)
