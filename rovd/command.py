"""The command interface's messages: JSON requests and replies, as pydantic models.

A request is one JSON object with ``cmd`` naming the command; optional ``client`` (a name) and
``seq`` (an integer that must grow from one request to the next of the same client, so a
replayed or stale request is refused). A reply is

    {"ok": true,  "cmd": ..., "seq": ..., "state": {...}}          # the state after the change
    {"ok": false, "cmd": ..., "seq": ..., "error": {"code": ..., "field": ..., "message": ...}}

``field`` is the dotted path of the offending field (``kp``, ``spec.omega``), or null. Error
codes (``ErrorCode``): bad_json, bad_request, unknown_command, missing_seq, stale_seq, refused
(valid but not possible now, e.g. enable while in fault), busy (too many requests queued),
stopping, internal. A refused request changes nothing.

Validation is strict: ``"500"`` is not a number, ``NaN`` and infinities are refused, a gain out
of its range is refused with the range in the message. The JSON Schema of every request and
reply is ``command_schema()`` (published as ``docs/command_schema.json``).
"""

from __future__ import annotations

import json
from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, TypeAdapter, ValidationError

from . import DOFS
from .config._base import Finite, format_loc
from .config.control import ControllerName
from .config.trajectory import TrajectorySpec
from .config.vehicle import DofName

# Sanity bounds of operator-set gains: a typo of orders of magnitude is refused. Table VII's
# largest Γ entry is 5e6 (x3 d_q); kp, kd of Table VI are at most 800.
KP_MAX = 1e5
KD_MAX = 1e5
GAMMA_MAX = 1e8
EPS_MAX = 100.0

Kp = Annotated[Finite, Field(gt=0, le=KP_MAX, description="kp [N/m | N m/rad], eq. (8)")]
Kd = Annotated[Finite, Field(gt=0, le=KD_MAX, description="kd [N s/m | N m s/rad], eq. (8)")]
GammaI = Annotated[Finite, Field(ge=0, le=GAMMA_MAX)]
Eps = Annotated[Finite, Field(ge=0, le=EPS_MAX, description="ε of eq. (32) [1/s]")]


def _dofs(value: object) -> object:
    if value == "all":
        return list(DOFS)
    if isinstance(value, str):  # "x1" or "x1,x3"
        return [d.strip() for d in value.split(",")]
    return value


Dofs = Annotated[list[DofName], BeforeValidator(_dofs), Field(min_length=1)]
"""DOFs: a list, one name, a comma-separated string, or ``"all"``."""


class ErrorCode(StrEnum):
    BAD_JSON = "bad_json"
    BAD_REQUEST = "bad_request"
    UNKNOWN_COMMAND = "unknown_command"
    MISSING_SEQ = "missing_seq"
    STALE_SEQ = "stale_seq"
    REFUSED = "refused"
    BUSY = "busy"
    STOPPING = "stopping"
    INTERNAL = "internal"


class CommandError(Exception):
    """A request that is refused: ``code``, the offending ``field`` (or None), ``message``."""

    def __init__(self, code: ErrorCode, message: str, field: str | None = None):
        super().__init__(message)
        self.code, self.message, self.field = code, message, field


class _Req(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    client: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    seq: Annotated[int, Field(ge=0)] | None = None


class StatusReq(_Req):
    """Mode, enables, controllers, gains, Ψ̂, sensors, amplifiers, loop timing."""

    cmd: Literal["status"]


class ConfigReq(_Req):
    """The running configuration (with every change made through commands)."""

    cmd: Literal["config"]


class EnableReq(_Req):
    """Enable DOFs (default all); each reference starts from the DOF's current state."""

    cmd: Literal["enable"]
    dofs: Dofs = list(DOFS)


class DisableReq(_Req):
    """Disable DOFs (default all): zero force, adaptation frozen."""

    cmd: Literal["disable"]
    dofs: Dofs = list(DOFS)


class EstopReq(_Req):
    """Zero current on every amplifier, latched until ``reset``."""

    cmd: Literal["estop"]
    reason: Annotated[str, Field(max_length=200)] = "operator e-stop"


class ResetReq(_Req):
    """Clear a latched fault or e-stop (back to off: nothing enabled)."""

    cmd: Literal["reset"]


class ControllerReq(_Req):
    """Select the controller law of DOFs (PD, EL, NL, AEL, ANL, EANL/εANL)."""

    cmd: Literal["controller"]
    dofs: Dofs
    law: ControllerName


class GainsReq(_Req):
    """Change gains of one DOF; kp and kd ramp over ``ops.gain_ramp_s`` so τ does not jump."""

    cmd: Literal["gains"]
    dof: DofName
    kp: Kp | None = None
    kd: Kd | None = None
    gamma: tuple[GammaI, GammaI, GammaI, GammaI] | None = Field(
        None, description="diag(Γ) for [m, d_q, d_l, b], eqs. (23)/(29)/(32)"
    )
    eps: Eps | None = None


class TrajectoryReq(_Req):
    """A new reference for one DOF: sinusoid, hold (setpoint or here), move (with limits)."""

    cmd: Literal["trajectory"]
    dof: DofName
    spec: TrajectorySpec


class ParamsReq(_Req):
    """Adaptive estimates Ψ̂ = [m, d_q, d_l, b]: get, reset (to psi0), set, save, load
    (``ops.params_file``)."""

    cmd: Literal["params"]
    action: Literal["get", "reset", "set", "save", "load"] = "get"
    dof: DofName | None = None
    psi: tuple[Finite, Finite, Finite, Finite] | None = None


class HeartbeatReq(_Req):
    """Operator link keep-alive (see ``ops.heartbeat``)."""

    cmd: Literal["heartbeat"]


Request = Annotated[
    StatusReq
    | ConfigReq
    | EnableReq
    | DisableReq
    | EstopReq
    | ResetReq
    | ControllerReq
    | GainsReq
    | TrajectoryReq
    | ParamsReq
    | HeartbeatReq,
    Field(discriminator="cmd"),
]
REQUEST = TypeAdapter(Request)
COMMANDS: tuple[str, ...] = (
    "status",
    "config",
    "enable",
    "disable",
    "estop",
    "reset",
    "controller",
    "gains",
    "trajectory",
    "params",
    "heartbeat",
)
READ_ONLY = frozenset({"status", "config"})


class ErrorInfo(BaseModel):
    code: ErrorCode
    field: str | None = None
    message: str


class Reply(BaseModel):
    """Every reply: ``ok`` and ``state`` (after the change), or ``error``."""

    ok: bool
    cmd: str | None = None
    seq: int | None = None
    state: dict[str, Any] | None = None
    error: ErrorInfo | None = None


def parse_request(raw: bytes | str) -> Request:  # type: ignore[valid-type]
    """Validate one request.

    Raises:
        CommandError: malformed JSON (bad_json), no or unknown ``cmd`` (unknown_command or
            bad_request), any field of the wrong type or out of range (bad_request, ``field``
            naming it).
    """
    try:
        doc = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as e:
        raise CommandError(ErrorCode.BAD_JSON, f"not JSON: {e}") from None
    if not isinstance(doc, dict):
        raise CommandError(ErrorCode.BAD_REQUEST, "a request is a JSON object")
    cmd = doc.get("cmd")
    if cmd is None:
        raise CommandError(ErrorCode.BAD_REQUEST, "cmd: missing (the command name)", "cmd")
    if cmd not in COMMANDS:
        raise CommandError(
            ErrorCode.UNKNOWN_COMMAND,
            f"cmd: unknown command {cmd!r}; expected one of {', '.join(COMMANDS)}",
            "cmd",
        )
    try:
        # Parsed again by pydantic so JSON arrays may fill tuples under strict types; NaN and
        # Infinity literals parse to floats that Finite refuses by field.
        return REQUEST.validate_json(raw, strict=True)
    except ValidationError as e:
        err = e.errors(include_url=False)[0]
        loc = list(err["loc"])
        if loc and loc[0] == cmd:  # the discriminator's own level
            loc = loc[1:]
        loc = [p for p in loc if p not in ("sinusoid", "hold", "move")]
        field = format_loc(tuple(loc)) or None
        msg = err["msg"].removeprefix("Value error, ")
        if err.get("type") == "extra_forbidden":
            msg = "unknown field"
        elif err.get("type") in ("missing", "too_long") and loc and isinstance(loc[-1], int):
            field = format_loc(tuple(loc[:-1]))
            msg = "needs 4 values [m, d_q, d_l, b]"
        elif "input" in err and not isinstance(err["input"], dict):
            msg = f"{msg} (got {err['input']!r})"
        more = f" (and {len(e.errors()) - 1} more)" if len(e.errors()) > 1 else ""
        raise CommandError(ErrorCode.BAD_REQUEST, f"{field}: {msg}{more}", field) from None


def ok_reply(req: Any, state: dict[str, Any]) -> dict[str, Any]:
    return {"ok": True, "cmd": req.cmd, "seq": req.seq, "state": state}


def error_reply(err: CommandError, cmd: str | None = None, seq: int | None = None) -> dict:
    return {
        "ok": False,
        "cmd": cmd,
        "seq": seq,
        "error": {"code": err.code.value, "field": err.field, "message": err.message},
    }


def encode(reply: dict[str, Any]) -> bytes:
    """JSON bytes; non-finite numbers (an invalid state) become null, numpy values plain."""
    return json.dumps(_clean(reply), separators=(",", ":"), allow_nan=False).encode()


def _clean(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    if hasattr(v, "tolist"):  # numpy arrays and scalars
        return _clean(v.tolist())
    if isinstance(v, float):
        return v if v == v and abs(v) != float("inf") else None
    if isinstance(v, bool | int | str) or v is None:
        return v
    return str(v)


def command_schema() -> dict[str, Any]:
    """The JSON Schema of requests and replies, as published in ``docs/command_schema.json``."""
    return {
        "title": "rovd command interface",
        "description": __doc__.strip().splitlines()[0],
        "request": REQUEST.json_schema(),
        "reply": Reply.model_json_schema(),
    }
