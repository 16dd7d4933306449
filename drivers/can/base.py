"""The thruster-backend seam: what the control loop asks of any amplifier backend.

Lifecycle (DESIGN.md "Safe by default"): constructed → :meth:`ThrusterBackend.start` (bus open,
every amplifier configured and left out of operation; the only place that may block) →
:meth:`send` every control tick, with ``enable`` saying whether the loop commands current: the
backend takes the amplifiers into operation while it is true and out of operation when it is
false, without blocking → :meth:`stop` (zero, disable, close; idempotent). In every state but
"started and enabled" no current flows. :meth:`faults` is asked every tick and names everything
about the amplifiers and the bus that must stop the vehicle.

Error tree::

    ThrusterError               anything this package raises on purpose
     └── StartupError           an amplifier could not be brought up (the message names it)

Bus errors during operation are *counted* in :attr:`ThrusterBackend.errors`, never raised.

What every backend shares lives once, in :class:`ThrusterBackend`: the start-once /
stop-idempotent lifecycle (:meth:`~ThrusterBackend.start` runs the protocol's bring-up, a
failed bring-up closes the backend again; :meth:`~ThrusterBackend.close` runs the protocol's
release once), the checks before any frame goes out (:meth:`~ThrusterBackend.send`: a full,
finite setpoint vector and a started backend), the clip of each setpoint to its unit's
``current_limit``, heartbeat-loss bookkeeping (a unit is lost when what it last sent is older
than :data:`LOST_PERIODS` heartbeat periods), opening the bus and counting failed sends. A
subclass keeps only its protocol: ``_start``, ``_send_checked``, ``_release``, ``last_heard``,
``zero``, ``status``.
"""

from __future__ import annotations

import asyncio
import errno
import math
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import can

from .bus import make_bus

LOST_PERIODS = 3.0
"""A unit is lost when what it last sent is older than this many heartbeat periods."""


class ThrusterError(RuntimeError):
    """Base of the errors a thruster backend raises deliberately."""


class StartupError(ThrusterError):
    """An amplifier could not be brought to its enabled state; the message says which and why."""


@dataclass(frozen=True)
class AmplifierStatus:
    """What the backend last heard from one amplifier.

    node: node id; statusword: last 0x6041 (0 if never heard); state: its CiA 402 state name
    (or a backend-specific one); current: actual current [A]; heartbeat_age: seconds since the
    last heartbeat on the backend's clock (``inf`` if never); lost: heartbeat older than 3
    periods; fault: the amplifier reports a fault; nmt: NMT state from its heartbeat;
    error_code: the last emergency (EMCY) error code it sent, 0 if none; status_age: seconds
    since its last status frame (``inf`` if never).
    """

    node: int
    statusword: int
    state: str
    current: float
    heartbeat_age: float
    lost: bool
    fault: bool
    nmt: str = "UNKNOWN"
    error_code: int = 0
    status_age: float = math.inf  # [s] since the last status PDO (backend clock)


class AmplifierParams(Protocol):
    """One amplifier, as the backend needs it (duck-typed: rovd's ThrusterConfig fits)."""

    node_id: int
    current_limit: float  # [A], largest |i| ever sent
    rated_current: float  # [A], 1000 per mille of the target


class BusParams(Protocol):
    """The bus and supervision times (duck-typed: rovd's CanBusConfig fits). Times in s."""

    interface: str
    channel: str
    bitrate: int
    heartbeat_period: float
    master_node_id: int
    master_heartbeat_period: float
    command_timeout: float
    startup_timeout: float


class BackendParams(Protocol):
    """A whole backend configuration (duck-typed: rovd's ThrustersConfig fits)."""

    backend: str
    can: BusParams
    unit: Sequence[AmplifierParams]


_SEND_ERRNO_KIND = {
    errno.ENOBUFS: "send_buffer_full",
    errno.ENETDOWN: "send_bus_down",
    errno.ENODEV: "send_bus_down",
    errno.ENXIO: "send_bus_down",
}


def send_error_kind(exc: BaseException) -> str:
    """The error-counter name for a failed ``bus.send``: by errno where python-can gives one."""
    code = getattr(exc, "error_code", None)
    return _SEND_ERRNO_KIND.get(code, "send_failed") if isinstance(code, int) else "send_failed"


def check_currents(currents: Sequence[float], n: int) -> None:
    """Refuse a setpoint vector of the wrong length or with a non-finite entry.

    Raises:
        ValueError: wrong length, or NaN/inf in ``currents`` (nothing may be sent).
    """
    if len(currents) != n:
        raise ValueError(f"expected {n} currents, got {len(currents)}")
    for c in currents:
        if not math.isfinite(c):
            raise ValueError(f"non-finite current setpoint {c!r}: nothing sent")


class ThrusterBackend(ABC):
    """Current setpoints in, amplifier status out. One instance owns one bus.

    ``units``: per amplifier ``node_id`` and ``current_limit`` [A]; ``bus``: interface, channel
    and supervision times (``None`` for a backend without a bus); ``clock``: the monotonic
    clock [s] for ages (inject one in tests).

    This base owns the lifecycle, the checks and clip before a setpoint goes out, heartbeat-loss
    bookkeeping and the error counters; subclasses keep the protocol (see the module docstring).

    Raises:
        ValueError: no units configured.
    """

    unit_noun: ClassVar[str] = "amplifier"
    """What one unit is called in messages (``amplifier``, ``controller``)."""

    def __init__(
        self,
        units: Sequence[AmplifierParams],
        bus: BusParams | None,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        #: Bus errors counted by kind (``send_buffer_full``, ``send_bus_down``, ``send_failed``,
        #: ``error_frame``, ``emcy``, ``unhealthy_zeroed``, ...). Never raised in the loop.
        self.errors: dict[str, int] = {}
        if not units:
            raise ValueError(f"no {self.unit_noun}s configured")
        self.nodes = [u.node_id for u in units]
        self.bus_params = bus
        self._limit = {u.node_id: float(u.current_limit) for u in units}
        self._clock = clock
        self._bus: can.BusABC | None = None
        self._zeros = [0.0] * len(self.nodes)
        self._started = False
        self._closed = False
        self._lock = threading.Lock()  # one close() wins against a concurrent one
        self.transmit_ns = 0  # time spent in bus.send since start [ns]

    @classmethod
    def from_config(cls, cfg: BackendParams, **kwargs: Any) -> ThrusterBackend:
        """The backend for a whole configuration (rovd's ThrustersConfig fits): by default
        ``cfg.unit`` on ``cfg.can``; a backend whose link or options live elsewhere in the
        config (``pwm``, ``vesc``) picks them here. ``kwargs`` go to the constructor."""
        return cls(cfg.unit, cfg.can, **kwargs)

    def count(self, kind: str) -> None:
        """Count one error of ``kind``."""
        self.errors[kind] = self.errors.get(kind, 0) + 1

    # -- lifecycle: start once, stop idempotent ---------------------------------------------

    async def start(self) -> None:
        """Open the bus and bring every amplifier to its configured state with zero current
        (the protocol's ``_start``). May be called once, before :meth:`stop`; if bring-up
        fails the backend is closed again (nothing left half open) and the error goes on.

        Raises:
            StartupError: naming the amplifier and the reason.
            ThrusterError: the backend was already started or stopped.
        """
        if self._started or self._closed:
            raise ThrusterError("start() may be called once, before stop()")
        try:
            await self._start()
        except BaseException:
            self.close()
            raise
        self._started = True

    @abstractmethod
    async def _start(self) -> None:
        """The protocol's bring-up (see :meth:`start`); raise StartupError on failure."""

    async def stop(self) -> None:
        """Zero, disable and release the bus. Idempotent; never raises on bus errors."""
        self.close()

    def close(self) -> None:
        """Synchronous :meth:`stop`, for ``finally`` blocks and exit handlers: the protocol's
        ``_release`` runs once, whoever calls first."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._started = False
        self._release()
        self._bus = None

    @abstractmethod
    def _release(self) -> None:
        """The protocol's shutdown: zero, disable, close the bus (called once; never raises)."""

    @property
    def started(self) -> bool:
        """True between a successful :meth:`start` and :meth:`stop`."""
        return self._started

    # -- the tick ---------------------------------------------------------------------------

    def send(self, currents: Sequence[float], enable: bool = True) -> Sequence[float]:
        """Send one setpoint [A] per amplifier, now; called by the control loop every tick.

        ``enable`` false: the loop commands no current; the amplifiers are taken (or kept) out
        of operation and ``currents`` is ignored. Returns the currents [A] actually commanded
        (zeros while amplifiers are being enabled, out of operation or unhealthy; each within
        its unit's ``current_limit``).

        Raises:
            ValueError: a non-finite or missing entry; then nothing is sent.
            ThrusterError: the backend is not started.
        """
        check_currents(currents, len(self.nodes))
        if not self._started:
            raise ThrusterError("thruster backend not started")
        return self._send_checked(currents, enable)

    @abstractmethod
    def _send_checked(self, currents: Sequence[float], enable: bool) -> Sequence[float]:
        """The protocol's frames for this tick; ``currents`` are checked (see :meth:`send`)."""

    def clip(self, node: int, current: float) -> float:
        """``current`` [A] limited to ``node``'s ``current_limit`` (the largest |i| ever sent)."""
        lim = self._limit[node]
        return max(-lim, min(lim, current))

    @abstractmethod
    def zero(self) -> None:
        """Send zero current to every amplifier now (never raises on bus errors)."""

    @abstractmethod
    def status(self) -> list[AmplifierStatus]:
        """The last status of every amplifier, in configuration order."""

    # -- heartbeat loss ---------------------------------------------------------------------

    def last_heard(self, node: int) -> float | None:
        """Backend-clock time [s] of ``node``'s last heartbeat (or what the protocol counts as
        one); None if never heard. The default hears nothing: a backend that does not say
        otherwise has every unit lost, hence zero current."""
        return None

    def heartbeat_age(self, node: int, now: float) -> float:
        """Seconds since ``node`` was last heard at ``now`` (backend clock); ``inf`` if never."""
        t = self.last_heard(node)
        return math.inf if t is None else now - t

    @property
    def lost_after(self) -> float:
        """[s] a unit not heard for longer than this is lost (:data:`LOST_PERIODS` periods)."""
        assert self.bus_params is not None, "a backend without a bus overrides lost()"
        return LOST_PERIODS * self.bus_params.heartbeat_period

    def lost(self, now: float) -> list[int]:
        """Node ids whose heartbeat is older than 3 periods at ``now`` (backend clock, s)."""
        return [n for n in self.nodes if self.heartbeat_age(n, now) > self.lost_after]

    def faults(self, now: float, lateness: float = 0.0) -> list[str]:
        """Reasons to stop the vehicle at ``now`` (backend clock, s), each naming the amplifier
        or bus identifier and what was seen; empty when all is well. ``lateness`` [s]: how late
        the calling tick is (a stalled caller has not heard the bus either)."""
        return [f"amplifier {n}: lost" for n in self.lost(now)]

    def receive_in(self, loop: asyncio.AbstractEventLoop) -> None:
        """Hand reception to ``loop``, the control loop's own, which runs for as long as the
        backend is used (called after :meth:`start`). Default: the backend keeps its own."""
        return None

    def reinit(self) -> None:
        """After an operator reset: bring amplifiers that rebooted, dropped out or faulted back
        to their configured, out-of-operation state (non-blocking; what fails shows up in
        :meth:`faults`). Default: nothing to do."""
        return None

    def diagnostics(self) -> dict[str, object]:
        """Counters and state for the daemon's status (JSON-able)."""
        return {"errors": dict(self.errors)}

    # -- the bus ----------------------------------------------------------------------------

    def _open_bus(self) -> can.BusABC:
        """Open the configured bus (kept for :meth:`_transmit` and closed by :meth:`close`).

        Raises:
            StartupError: the bus could not be opened (the message names it).
        """
        p = self.bus_params
        assert p is not None, "a backend without a bus opens none"
        try:
            self._bus = make_bus(p.interface, p.channel, p.bitrate)
        except Exception as e:
            raise StartupError(f"cannot open CAN bus {p.interface}:{p.channel}: {e}") from e
        return self._bus

    def _transmit(self, can_id: int, data: bytes, *, extended: bool = False) -> bool:
        """One frame out, now; False (and the failure counted by kind) if it did not go.

        Never raises: a bus error must not crash the loop; the count (and the lost heartbeats
        that follow) tell the story.
        """
        bus = self._bus
        if bus is None:
            return False
        t0 = time.perf_counter_ns()
        try:
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=extended))
            return True
        except Exception as e:
            self.count(send_error_kind(e))
        finally:
            # The bus's share of the tick (the daemon's "send" stage), summed over frames.
            self.transmit_ns += time.perf_counter_ns() - t0
        return False

    async def __aenter__(self) -> ThrusterBackend:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()
