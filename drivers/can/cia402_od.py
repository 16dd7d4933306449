"""The CiA 402 object dictionary and PDO layout shared by the backend and the bench emulator.

Built in code (no EDS file): the objects a current-mode (profile torque) drive needs and that
the backend configures or reads at start-up. Index facts: HARDWARE_PROTOCOLS.md §5.1.

PDO layout (written by the backend at start-up, decoded with ``struct`` every tick):

- RPDO1 (master → drive, COB-ID 0x200 + node): controlword 0x6040 (u16), target torque 0x6071
  (i16, per mille of the rated current 0x6075), little-endian: ``<Hh``.
- TPDO1 (drive → master, COB-ID 0x180 + node): statusword 0x6041 (u16), current actual 0x6078
  (i16, per mille of 0x6075): ``<Hh``.
"""

from __future__ import annotations

import functools
import struct

from canopen import ObjectDictionary
from canopen.objectdictionary import ODRecord, ODVariable
from canopen.objectdictionary import datatypes as dt

RPDO1_BASE = 0x200
TPDO1_BASE = 0x180
HEARTBEAT_BASE = 0x700
EMCY_BASE = 0x080
SDO_RX_BASE = 0x600  # requests, master → drive
SDO_TX_BASE = 0x580  # responses

PDO_FORMAT = struct.Struct("<Hh")
"""RPDO1 (controlword, target torque) and TPDO1 (statusword, current actual) payloads."""

MODE_PROFILE_TORQUE = 4
SUPPORTED_PROFILE_TORQUE = 0x0008  # 0x6502 bit 3

CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_FAULT_RESET = 0x0080

SW_STATES: tuple[tuple[str, int, int], ...] = (
    # (name, mask, value), CiA 402 / canopen's State402; first match wins
    ("NOT READY TO SWITCH ON", 0x4F, 0x00),
    ("SWITCH ON DISABLED", 0x4F, 0x40),
    ("READY TO SWITCH ON", 0x6F, 0x21),
    ("SWITCHED ON", 0x6F, 0x23),
    ("OPERATION ENABLED", 0x6F, 0x27),
    ("FAULT", 0x4F, 0x08),
    ("FAULT REACTION ACTIVE", 0x4F, 0x0F),
    ("QUICK STOP ACTIVE", 0x6F, 0x07),
)
SW_FAULT_BIT = 0x0008

NMT_CODES = {"INITIALISING": 0x00, "STOPPED": 0x04, "OPERATIONAL": 0x05, "PRE-OPERATIONAL": 0x7F}
NMT_NAMES = {v: k for k, v in NMT_CODES.items()}
NMT_ID = 0x000
NMT_START = 0x01
NMT_STOP = 0x02
NMT_ENTER_PREOP = 0x80
NMT_RESET_NODE = 0x81
NMT_RESET_COMM = 0x82
NMT_COMMAND_NAMES = {
    NMT_START: "start",
    NMT_STOP: "stop",
    NMT_ENTER_PREOP: "enter pre-operational",
    NMT_RESET_NODE: "reset node",
    NMT_RESET_COMM: "reset communication",
}

OE = "OPERATION ENABLED"

# One CiA 402 step towards OPERATION ENABLED from each state: shutdown (2), switch on (3),
# enable operation (4); quick stop and unknown states go back through disable voltage (12/9).
# A FAULT is not stepped out of here: leaving it takes a fault reset, which only the operator's
# reset asks for.
_STEP_TO_ENABLED = {
    "SWITCH ON DISABLED": CW_SHUTDOWN,
    "READY TO SWITCH ON": CW_SWITCH_ON,
    "SWITCHED ON": CW_ENABLE_OPERATION,
    OE: CW_ENABLE_OPERATION,
}


def step_to_enabled(state: str) -> int | None:
    """The controlword that moves a drive in ``state`` one transition towards OPERATION ENABLED
    (idempotent: sent again before the drive moved, it leads to the same next state); ``None``
    for FAULT (a fault reset is an operator decision)."""
    if state in ("FAULT", "FAULT REACTION ACTIVE"):
        return None
    return _STEP_TO_ENABLED.get(state, CW_DISABLE_VOLTAGE)


@functools.lru_cache(maxsize=1024)  # asked per drive and tick; a drive shows few words
def state_name(statusword: int) -> str:
    """CiA 402 state of a statusword (``'UNKNOWN'`` if none matches)."""
    for name, mask, value in SW_STATES:
        if statusword & mask == value:
            return name
    return "UNKNOWN"


def _var(
    name: str,
    index: int,
    sub: int,
    data_type: int,
    access: str = "rw",
    default: int | None = None,
    mappable: bool = False,
) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type = data_type
    v.access_type = access
    v.default = default
    v.pdo_mappable = mappable
    return v


def _pdo_comm(name: str, index: int, cob_id: int, event_ms: int) -> ODRecord:
    rec = ODRecord(name, index)
    rec.add_member(_var("Highest sub-index supported", index, 0, dt.UNSIGNED8, "const", 5))
    rec.add_member(_var("COB-ID", index, 1, dt.UNSIGNED32, "rw", cob_id))
    rec.add_member(_var("Transmission type", index, 2, dt.UNSIGNED8, "rw", 255))
    rec.add_member(_var("Inhibit time", index, 3, dt.UNSIGNED16, "rw", 0))
    rec.add_member(_var("Event timer", index, 5, dt.UNSIGNED16, "rw", event_ms))
    return rec


def _pdo_map(name: str, index: int, entries: list[int]) -> ODRecord:
    rec = ODRecord(name, index)
    rec.add_member(_var("Number of mapped objects", index, 0, dt.UNSIGNED8, "rw", len(entries)))
    for sub in range(1, 9):
        value = entries[sub - 1] if sub <= len(entries) else 0
        rec.add_member(_var(f"Mapped object {sub}", index, sub, dt.UNSIGNED32, "rw", value))
    return rec


def _entry(index: int, sub: int, bits: int) -> int:
    return index << 16 | sub << 8 | bits


def build_od(node_id: int, rated_current_ma: int = 10_000) -> ObjectDictionary:
    """Object dictionary of one current-mode CiA 402 drive with node id ``node_id``.

    Defaults are what an unconfigured drive would hold: RPDO1/TPDO1 in the layout above with
    their predefined COB-IDs, heartbeat 100 ms, RPDO deadline 100 ms, TPDO1 event timer 10 ms.
    """
    od = ObjectDictionary()
    od.node_id = node_id
    add = od.add_object
    add(_var("Device type", 0x1000, 0, dt.UNSIGNED32, "ro", 0x00020192))
    add(_var("Error register", 0x1001, 0, dt.UNSIGNED8, "ro", 0))
    hb = ODRecord("Consumer heartbeat time", 0x1016)
    hb.add_member(_var("Number of entries", 0x1016, 0, dt.UNSIGNED8, "const", 1))
    hb.add_member(_var("Consumer heartbeat time 1", 0x1016, 1, dt.UNSIGNED32, "rw", 0))
    add(hb)
    add(_var("Producer heartbeat time", 0x1017, 0, dt.UNSIGNED16, "rw", 100))
    for k in range(4):
        add(
            _pdo_comm(
                f"RPDO{k + 1} communication", 0x1400 + k, RPDO1_BASE + 0x100 * k + node_id, 100
            )
        )
        add(
            _pdo_comm(
                f"TPDO{k + 1} communication", 0x1800 + k, TPDO1_BASE + 0x100 * k + node_id, 10
            )
        )
    add(_pdo_map("RPDO1 mapping", 0x1600, [_entry(0x6040, 0, 16), _entry(0x6071, 0, 16)]))
    add(_pdo_map("TPDO1 mapping", 0x1A00, [_entry(0x6041, 0, 16), _entry(0x6078, 0, 16)]))
    for k in range(1, 4):
        add(_pdo_map(f"RPDO{k + 1} mapping", 0x1600 + k, []))
        add(_pdo_map(f"TPDO{k + 1} mapping", 0x1A00 + k, []))
    # Abort connection option: 2 = disable voltage on a lost master heartbeat or RPDO deadline.
    add(_var("Abort connection option code", 0x6007, 0, dt.INTEGER16, "rw", 2))
    add(_var("Error code", 0x603F, 0, dt.UNSIGNED16, "ro", 0))
    add(_var("Controlword", 0x6040, 0, dt.UNSIGNED16, "rw", 0, mappable=True))
    add(_var("Statusword", 0x6041, 0, dt.UNSIGNED16, "ro", 0, mappable=True))
    add(_var("Modes of operation", 0x6060, 0, dt.INTEGER8, "rw", 0, mappable=True))
    add(_var("Modes of operation display", 0x6061, 0, dt.INTEGER8, "ro", 0, mappable=True))
    add(_var("Target torque", 0x6071, 0, dt.INTEGER16, "rw", 0, mappable=True))
    add(_var("Max torque", 0x6072, 0, dt.UNSIGNED16, "rw", 32767))
    add(_var("Motor rated current", 0x6075, 0, dt.UNSIGNED32, "rw", rated_current_ma))
    add(_var("Torque actual value", 0x6077, 0, dt.INTEGER16, "ro", 0, mappable=True))
    add(_var("Current actual value", 0x6078, 0, dt.INTEGER16, "ro", 0, mappable=True))
    add(_var("Supported drive modes", 0x6502, 0, dt.UNSIGNED32, "ro", SUPPORTED_PROFILE_TORQUE))
    return od


def amps_to_permille(current: float, rated_current: float) -> int:
    """Target torque 0x6071 for ``current`` [A]: per mille of the rated current, INTEGER16."""
    value = round(current / rated_current * 1000.0)
    return max(-32767, min(32767, value))


def permille_to_amps(value: int, rated_current: float) -> float:
    """Current [A] for a per-mille value of 0x6071 / 0x6078."""
    return value * rated_current / 1000.0
