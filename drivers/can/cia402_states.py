"""The drives' operation as rovd drives it: out of operation, being enabled, enabled.

``disabled``: every drive in SWITCH ON DISABLED and NMT PRE-OPERATIONAL, where no RPDO from anyone
is processed; a drive heard OPERATIONAL again was started by someone else and is put back.
``enabling``: NMT start, then one CiA 402 transition per tick (shutdown, switch on, enable
operation; :func:`.cia402_od.step_to_enabled`), each confirmed by a status PDO before the next,
with zero targets; bounded by ``enable_timeout``. ``enabled``: every drive reported OPERATION
ENABLED in NMT OPERATIONAL; a drive that leaves it (or is lost) is disabled and every drive gets
zero until the operator's reset.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

from . import cia402_od as od
from .cia402_pdo import DriveFrames

# The backend's lines under one name, whichever of its parts writes them.
log = logging.getLogger(f"{__package__}.cia402")

GUARD_INTERVAL_S = 0.1
"""A drive started behind our back is put back, and an NMT start repeated, at most this often."""


class DriveStates:
    """The CiA 402 state machine of the drives ``nodes``, stepped by the control loop.

    ``frames``: what is heard from the drives and the frames to them; ``enable_timeout`` [s]:
    bound on taking every drive into operation; ``heartbeat_period`` [s]: the drives' own, the
    time a heartbeat sent before we disabled them may still show them OPERATIONAL.
    """

    def __init__(
        self,
        nodes: Sequence[int],
        frames: DriveFrames,
        enable_timeout: float,
        heartbeat_period: float,
    ):
        self.nodes = list(nodes)
        self.frames = frames
        self.heard = frames.heard
        self.enable_timeout = enable_timeout
        self.heartbeat_period = heartbeat_period
        self.state = "disabled"  # -> "enabling" -> "enabled"
        self.enable_failure: str | None = None  # why enabling failed, while it lasts
        self._enable_t0 = 0.0
        self._enable_seq: dict[int, int] = {}  # status PDOs heard before enabling began
        self._nmt_sent: dict[int, float] = {}
        self._disabled_at = 0.0
        self._guard_sent: dict[int, float] = {}

    def configured(self, now: float) -> None:
        """Every drive was just brought to SWITCH ON DISABLED by SDO (start-up)."""
        self.state = "disabled"
        self._disabled_at = now

    def released(self) -> None:
        """The backend is closing: the drives were disabled for good."""
        self.state = "disabled"

    # -- disabled ---------------------------------------------------------------------------

    def disable(self, now: float) -> None:
        """Disable voltage and NMT PRE-OPERATIONAL to every drive, zero targets."""
        self.frames.send_targets([0] * len(self.nodes), od.CW_DISABLE_VOLTAGE)
        for n in self.nodes:
            self.frames.nmt(od.NMT_ENTER_PREOP, n)
        if self.state != "disabled":
            log.info("amplifiers out of operation (disable voltage, NMT pre-operational)")
        self.state = "disabled"
        self._disabled_at = now
        self.enable_failure = None
        self._guard_sent.clear()

    def guard_disabled(self, now: float) -> None:
        """A drive heard OPERATIONAL after we put it in PRE-OPERATIONAL was started by someone
        else: put it back (at most every ``GUARD_INTERVAL_S``); the supervision reports it."""
        for n in self.operational_while_disabled():
            if now - self._guard_sent.get(n, -math.inf) >= GUARD_INTERVAL_S:
                self._guard_sent[n] = now
                self.frames.send_controlword(n, od.CW_DISABLE_VOLTAGE)
                self.frames.nmt(od.NMT_ENTER_PREOP, n)

    def operational_while_disabled(self) -> list[int]:
        """Drives heard NMT OPERATIONAL since a heartbeat period after we disabled them."""
        settle = self._disabled_at + self.heartbeat_period
        return [
            n
            for n in self.nodes
            if (heard := self.heard[n]).nmt == od.NMT_CODES["OPERATIONAL"]
            and heard.hb_time is not None
            and heard.hb_time > settle
        ]

    # -- enabling ---------------------------------------------------------------------------

    def begin_enable(self, now: float, reinit_busy: bool) -> None:
        """Start taking the drives into operation: NMT start (unless a re-initialisation still
        holds them; then it is sent once the drives can be asked)."""
        self.state = "enabling"
        self._enable_t0 = now
        self.enable_failure = None
        for n in self.nodes:
            self._enable_seq[n] = self.heard[n].tpdo_seq
            if not reinit_busy:
                self.frames.nmt(od.NMT_START, n)
                self._nmt_sent[n] = now
            else:
                self._nmt_sent[n] = -math.inf

    def enable_step(self, now: float, reinit_busy: bool) -> None:
        """One controlword per drive towards OPERATION ENABLED (none to a drive not yet heard in
        NMT OPERATIONAL); all there -> ``enabled``."""
        controlwords = self._next_controlwords(now, reinit_busy)
        for n, controlword in controlwords.items():
            if controlword is not None:
                self.frames.send_controlword(n, controlword)

    def _next_controlwords(self, now: float, reinit_busy: bool) -> dict[int, int | None]:
        controlwords: dict[int, int | None] = {}
        if reinit_busy:
            self._enable_t0 = now  # the bound runs from when the drives can be asked
            return controlwords
        waiting: list[str] = []
        for n in self.nodes:
            heard = self.heard[n]
            if heard.tpdo_seq <= self._enable_seq[n]:  # status PDOs come only in NMT OPERATIONAL
                controlwords[n] = None
                if now - self._nmt_sent[n] >= GUARD_INTERVAL_S:
                    self.frames.nmt(od.NMT_START, n)
                    self._nmt_sent[n] = now
                waiting.append(f"amplifier {n}: no status PDO (NMT {heard.nmt_name})")
                continue
            state = od.state_name(heard.statusword)
            controlword = od.step_to_enabled(state)
            if controlword is None:
                self.enable_failure = self.enable_failure or (
                    f"amplifier {n}: {state} (EMCY 0x{heard.emcy:04X}) while enabling; "
                    "reset to clear it"
                )
                controlwords[n] = od.CW_DISABLE_VOLTAGE
                continue
            controlwords[n] = controlword
            if state != od.OE or heard.nmt != od.NMT_CODES["OPERATIONAL"]:
                waiting.append(f"amplifier {n}: {state} (NMT {heard.nmt_name})")
        if not waiting and self.enable_failure is None:
            self.state = "enabled"
            log.info("amplifiers in OPERATION ENABLED after %.3f s", now - self._enable_t0)
        elif now - self._enable_t0 > self.enable_timeout and self.enable_failure is None:
            self.enable_failure = (
                f"{waiting[0]} after {now - self._enable_t0:.2f} s of enabling"
                + (f" (and {len(waiting) - 1} more)" if len(waiting) > 1 else "")
            )
        return controlwords

    # -- enabled ----------------------------------------------------------------------------

    def unhealthy(self, now: float, lost_after: float) -> list[int]:
        """Drives not OPERATION ENABLED, or not heard for ``lost_after`` [s], at ``now``."""
        heard_of, state_name, oe = self.heard, od.state_name, od.OE
        return [
            n
            for n in self.nodes
            if state_name((heard := heard_of[n]).statusword) != oe
            or heard.hb_time is None  # never heard: lost (heartbeat_age is inf)
            or now - heard.hb_time > lost_after
        ]

    def hold(self, unhealthy: Sequence[int]) -> None:
        """Zero targets to every drive; the ``unhealthy`` ones are disabled: a drive that left
        operation stays out, only the operator's reset brings it back."""
        for n in self.nodes:
            controlword = od.CW_DISABLE_VOLTAGE if n in unhealthy else od.CW_ENABLE_OPERATION
            self.frames.send_controlword(n, controlword)
