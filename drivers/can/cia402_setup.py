"""Bringing the CiA 402 drives up by SDO: at start-up, and again after an operator's reset.

Blocking work (canopen's SDO client busy-waits), run in an executor or a thread of its own,
never on the control loop. Per drive: presence by SDO, NMT PRE-OPERATIONAL, profile torque and
rated current checked, mode 4, heartbeat producer 0x1017, consumer 0x1016 (watching our
heartbeat), abort option 0x6007, the RPDO deadline and the PDO layout of :mod:`.cia402_od`; a
faulted drive is fault-reset; every drive is left in SWITCH ON DISABLED and NMT
PRE-OPERATIONAL. Before any of it, :func:`listen` refuses a bus with another master on it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import can
import canopen

from . import cia402_od as od
from .base import LOST_PERIODS, BusParams, StartupError
from .buswatch import describe
from .cia402_pdo import DriveFrames

# The backend's lines under one name, whichever of its parts writes them.
log = logging.getLogger(f"{__package__}.cia402")


def listen(bus: can.BusABC, claimed: dict[int, str], listen_s: float, where: str) -> None:
    """Listen for ``listen_s`` [s] before sending anything on ``bus`` (named ``where``).

    Raises:
        StartupError: a frame on an identifier only the master may use (``claimed``) was
            heard: another master is on the bus.
    """
    end = time.monotonic() + listen_s
    seen: dict[str, int] = {}
    while (left := end - time.monotonic()) > 0:
        msg = bus.recv(timeout=left)
        if msg is None or msg.is_extended_id or msg.is_error_frame:
            continue
        kind = claimed.get(msg.arbitration_id)
        if kind is not None:
            what = describe(kind, msg).split(" (")[0]
            seen[what] = seen.get(what, 0) + 1
    if seen:
        what = "; ".join(f"{w} ({k}x)" for w, k in seen.items())
        raise StartupError(
            f"another master is on the bus {where} ({what} in {listen_s:.2f} s of listening); "
            "refusing to configure the amplifiers: stop the other master first"
        )


class DriveSetup:
    """The SDO configuration of the drives of ``frames``.

    ``bus``: the supervision times the drives are configured for; ``status_period`` [s]: their
    TPDO1 event timer; ``stall_tolerance`` [s]: the longest stall of the loop the daemon
    tolerates (see :attr:`consumer_ms`); ``needs_config``: the supervision's set of drives to
    configure again on the next re-initialisation; ``clock``: the backend's monotonic clock [s]
    (heartbeat ages).
    """

    def __init__(
        self,
        frames: DriveFrames,
        bus: BusParams,
        status_period: float,
        stall_tolerance: float,
        needs_config: set[int],
        clock: Callable[[], float],
    ):
        self.frames = frames
        self.nodes = frames.nodes
        self.bus_params = bus
        self.status_period = status_period
        self.stall_tolerance = stall_tolerance
        self.needs_config = needs_config
        self._clock = clock
        self.drives: dict[int, canopen.RemoteNode] = {}
        self.reinit_errors: dict[int, str] = {}
        self._reinit_thread: threading.Thread | None = None

    @property
    def consumer_ms(self) -> int:
        """The drives' heartbeat watch on us [ms]: three of our periods, and longer than the
        longest stall the daemon tolerates plus two periods (our heartbeat may have been due
        just before the stall)."""
        period = self.bus_params.master_heartbeat_period
        return round(max(LOST_PERIODS * period, self.stall_tolerance + 2.0 * period) * 1000)

    def add_drives(self, network: canopen.Network) -> None:
        """A canopen node with rovd's object dictionary per drive, on ``network``."""
        for n in self.nodes:
            drive = canopen.RemoteNode(n, od.build_od(n, round(self.frames.rated[n] * 1000)))
            network.add_node(drive)
            self.drives[n] = drive

    # -- start-up ---------------------------------------------------------------------------

    def bring_up(self, deadline: float) -> None:
        """Configure every drive and leave it in SWITCH ON DISABLED by ``deadline``
        (``time.monotonic()``) [s].

        Raises:
            StartupError: a drive did not answer, lacks profile torque, disagrees with config on
                its rated current or could not be brought to SWITCH ON DISABLED in time.
        """
        for n in self.nodes:
            self.configure(n, deadline)
        for n in self.nodes:
            self.to_switch_on_disabled(n, deadline)
        self.needs_config.clear()

    def configure(self, n: int, deadline: float) -> None:
        """Everything of the module docstring but the state, for drive ``n``."""
        p = self.bus_params
        rated = self.frames.rated[n]
        drive = self.drives[n]
        while True:  # presence: the first SDO answer (a drive may still be booting)
            try:
                drive.sdo[0x1000].raw  # noqa: B018 - the read is the probe
                break
            except Exception as e:
                if time.monotonic() > deadline:
                    raise StartupError(f"node {n}: no SDO answer ({e})") from e
        try:
            self.frames.nmt(od.NMT_ENTER_PREOP, n)
            if not drive.sdo[0x6502].raw & od.SUPPORTED_PROFILE_TORQUE:
                raise StartupError(f"node {n}: drive does not support profile torque (0x6502)")
            rated_ma = drive.sdo[0x6075].raw
            want_ma = rated * 1000.0
            if abs(rated_ma - want_ma) > 0.01 * want_ma:
                raise StartupError(
                    f"node {n}: drive's rated current 0x6075 = {rated_ma} mA, config says "
                    f"{rated} A; per-mille targets would be wrong"
                )
            drive.sdo[0x6071].raw = 0
            drive.sdo[0x6060].raw = od.MODE_PROFILE_TORQUE
            mode = drive.sdo[0x6061].raw
            if mode != od.MODE_PROFILE_TORQUE:
                raise StartupError(f"node {n}: mode display 0x6061 = {mode}, wanted 4")
            drive.sdo[0x1017].raw = round(p.heartbeat_period * 1000)
            drive.sdo[0x1016][1].raw = p.master_node_id << 16 | self.consumer_ms
            drive.sdo[0x6007].raw = 2  # abort connection: disable voltage
            self.map_pdos(drive)
        except StartupError:
            raise
        except Exception as e:
            raise StartupError(f"node {n}: configuration by SDO failed: {e}") from e

    def map_pdos(self, drive: canopen.RemoteNode) -> None:
        """RPDO1 and TPDO1 as :mod:`.cia402_od` lays them out; PDOs 2-4 off."""
        n = drive.id
        for k in (2, 3, 4):  # PDOs 2-4: cleared, on identifiers of their own, off
            for maps, base in ((drive.rpdo, od.RPDO1_BASE), (drive.tpdo, od.TPDO1_BASE)):
                unused = maps[k]
                unused.clear()
                unused.cob_id = base + 0x100 * (k - 1) + n
                unused.enabled = False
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

    def to_switch_on_disabled(self, n: int, deadline: float) -> None:
        """By SDO (the drive is pre-operational): fault reset if faulted, then disable voltage;
        read the statusword back."""
        sdo = self.drives[n].sdo
        try:
            statusword = sdo[0x6041].raw
            if od.state_name(statusword) in ("FAULT", "FAULT REACTION ACTIVE"):
                sdo[0x6040].raw = od.CW_DISABLE_VOLTAGE
                sdo[0x6040].raw = od.CW_FAULT_RESET  # rising edge of bit 7
            sdo[0x6040].raw = od.CW_DISABLE_VOLTAGE
            while od.state_name(statusword := sdo[0x6041].raw) != "SWITCH ON DISABLED":
                if time.monotonic() > deadline:
                    raise StartupError(
                        f"node {n}: statusword 0x{statusword:04X} ({od.state_name(statusword)}), "
                        "wanted SWITCH ON DISABLED"
                    )
                time.sleep(0.005)
            self.frames.heard[n].statusword = statusword
        except StartupError:
            raise
        except Exception as e:
            raise StartupError(f"node {n}: cannot disable it by SDO: {e}") from e

    # -- re-initialisation ------------------------------------------------------------------

    @property
    def reinit_busy(self) -> bool:
        """A re-initialisation thread is running (the drives are not to be asked meanwhile)."""
        t = self._reinit_thread
        return t is not None and t.is_alive()

    def reinit(self, lost_after: float) -> None:
        """Re-configure drives that rebooted or dropped out and fault-reset faulted ones, in a
        thread (unless one runs); what fails stays in :attr:`reinit_errors` until the next. A
        drive not heard for ``lost_after`` [s] is not asked."""
        if self.reinit_busy:
            return
        self.reinit_errors = {}
        self._reinit_thread = threading.Thread(
            target=self._reinit_blocking, args=(lost_after,), name="cia402-reinit", daemon=True
        )
        self._reinit_thread.start()

    def _reinit_blocking(self, lost_after: float) -> None:
        deadline = time.monotonic() + self.bus_params.startup_timeout
        now = self._clock()
        for n in self.nodes:
            heard = self.frames.heard[n]
            age = math.inf if heard.hb_time is None else now - heard.hb_time
            if age > lost_after:
                self.reinit_errors[n] = f"amplifier {n}: cannot re-initialise: no heartbeat"
                continue
            try:
                if n in self.needs_config or heard.nmt not in (
                    od.NMT_CODES["PRE-OPERATIONAL"],
                    od.NMT_CODES["OPERATIONAL"],
                ):
                    self.configure(n, deadline)
                    self.needs_config.discard(n)
                else:
                    self.frames.nmt(od.NMT_ENTER_PREOP, n)
                self.to_switch_on_disabled(n, deadline)
            except Exception as e:
                self.reinit_errors[n] = f"amplifier {n}: re-initialisation failed: {e}"
        if self.reinit_errors:
            log.warning("re-initialisation: %s", "; ".join(self.reinit_errors.values()))
        else:
            log.info("amplifiers %s re-initialised; out of operation", self.nodes)
