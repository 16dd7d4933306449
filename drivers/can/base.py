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
"""

from __future__ import annotations

import errno
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol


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

    Subclasses keep the protocol; this base keeps the error counters.
    """

    def __init__(self) -> None:
        #: Bus errors counted by kind (``send_buffer_full``, ``send_bus_down``, ``send_failed``,
        #: ``error_frame``, ``emcy``, ``unhealthy_zeroed``, ...). Never raised in the loop.
        self.errors: dict[str, int] = {}

    def count(self, kind: str) -> None:
        """Count one error of ``kind``."""
        self.errors[kind] = self.errors.get(kind, 0) + 1

    @abstractmethod
    async def start(self) -> None:
        """Open the bus and bring every amplifier to its enabled state with zero current.

        Raises:
            StartupError: naming the amplifier and the reason.
        """

    @abstractmethod
    def send(self, currents: Sequence[float], enable: bool = True) -> Sequence[float]:
        """Send one setpoint [A] per amplifier, now; called by the control loop every tick.

        ``enable`` false: the loop commands no current; the amplifiers are taken (or kept) out
        of operation and ``currents`` is ignored. Returns the currents [A] actually commanded
        (zeros while amplifiers are being enabled, out of operation or unhealthy).

        Raises:
            ValueError: a non-finite or missing entry; then nothing is sent.
            ThrusterError: the backend is not started.
        """

    @abstractmethod
    def zero(self) -> None:
        """Send zero current to every amplifier now (never raises on bus errors)."""

    @abstractmethod
    def status(self) -> list[AmplifierStatus]:
        """The last status of every amplifier, in configuration order."""

    @abstractmethod
    def lost(self, now: float) -> list[int]:
        """Node ids whose heartbeat is older than 3 periods at ``now`` (backend clock, s)."""

    def faults(self, now: float, lateness: float = 0.0) -> list[str]:
        """Reasons to stop the vehicle at ``now`` (backend clock, s), each naming the amplifier
        or bus identifier and what was seen; empty when all is well. ``lateness`` [s]: how late
        the calling tick is (a stalled caller has not heard the bus either)."""
        return [f"amplifier {n}: lost" for n in self.lost(now)]

    def reinit(self) -> None:
        """After an operator reset: bring amplifiers that rebooted, dropped out or faulted back
        to their configured, out-of-operation state (non-blocking; what fails shows up in
        :meth:`faults`). Default: nothing to do."""
        return None

    def diagnostics(self) -> dict[str, object]:
        """Counters and state for the daemon's status (JSON-able)."""
        return {"errors": dict(self.errors)}

    @abstractmethod
    async def stop(self) -> None:
        """Zero, disable and release the bus. Idempotent; never raises on bus errors."""

    async def __aenter__(self) -> ThrusterBackend:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()
