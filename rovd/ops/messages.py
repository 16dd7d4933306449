"""The command interface's messages: JSON requests and replies, as pydantic models.

A request is one JSON object with ``cmd`` naming the command; optional ``client`` (a name, for
the log), ``session`` (an id the client picks at random once per process) and ``seq`` (1, 2, 3 ...
within that session, so a replayed or stale change is refused). ``estop`` is accepted whatever
its ``session`` and ``seq``. A reply is

    {"ok": true,  "cmd": ..., "seq": ..., "state": {...}}          # the state after the change
    {"ok": false, "cmd": ..., "seq": ..., "error": {"code": ..., "field": ..., "message": ...}}

``field`` is the dotted path of the offending field (``kp``, ``spec.omega``), or null. Error
codes (``ErrorCode``): bad_json, too_large (over ``MAX_REQUEST_BYTES``), bad_request,
unknown_command, missing_seq, stale_seq, refused (valid but not possible now, e.g. enable while
in fault), busy (too many requests queued), stopping, internal. A refused request changes
nothing.

Validation is strict: ``"500"`` is not a number, ``NaN`` and infinities are refused, a key given
twice is refused, a gain out of its range is refused with the range in the message, nesting
deeper than ``MAX_DEPTH`` is refused before the JSON decoder sees it. The JSON Schema of every
request and reply is ``command_schema()`` (published as ``docs/command_schema.json``).
"""

from __future__ import annotations

import json
import re
from enum import StrEnum
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from rovd import DOFS
from rovd.config.base import Finite, format_loc
from rovd.config.control import ControllerName
from rovd.config.identify import ProfileName
from rovd.config.trajectory import TrajectorySpec
from rovd.config.vehicle import DofName

# Sanity bounds of operator-set gains: a typo of orders of magnitude is refused here, before
# anything else. Table VII's largest Γ entry is 5e6 (x3 d_q); kp, kd of Table VI are at most
# 800. What the vehicle can run is far less, and per DOF: its stability region
# (``rovd.control.stability``), which ``ControlCore.set_gains`` enforces.
KP_MAX = 1e5
KD_MAX = 1e5
GAMMA_MAX = 1e8
EPS_MAX = 100.0

Kp = Annotated[Finite, Field(gt=0, le=KP_MAX, description="kp [N/m | N m/rad], eq. (8)")]
Kd = Annotated[Finite, Field(gt=0, le=KD_MAX, description="kd [N s/m | N m s/rad], eq. (8)")]
GammaI = Annotated[Finite, Field(ge=0, le=GAMMA_MAX)]
Eps = Annotated[Finite, Field(ge=0, le=EPS_MAX, description="ε of eq. (32) [1/s]")]

# Bounds of what a trajectory request may ask for. Far beyond any vehicle (the SHARPS range is
# 10 km, the Paroscientific's 12 km; Table VI's fastest ω is 1.25 rad/s), but they keep every
# reference the planner builds finite: 1e300 m is a typo or an attack, not a mission.
POSITION_MAX = 1e5  # [m | rad] |offset|, |setpoint|, |target|
AMPLITUDE_MAX = 1e4  # [m | rad]
OMEGA_MAX = 100.0  # [rad/s]
RATE_MAX = 100.0  # [m/s | rad/s] and [m/s^2 | rad/s^2] v_max, a_max

# The decoder's bounds, checked on the raw bytes before json.loads: Python's decoder recurses
# once per bracket, so a few thousand of them would raise RecursionError. A request is at most
# three levels deep (request, spec, list); 64 KiB is a thousand times the largest one.
MAX_REQUEST_BYTES = 64 * 1024
MAX_DEPTH = 16
# seq counts the changes of one session from 1; a client that needs more starts a new session.
SEQ_MAX = 2**31 - 1
Session = Annotated[str, Field(min_length=8, max_length=64, pattern=r"^[A-Za-z0-9_.:-]+$")]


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
    TOO_LARGE = "too_large"
    BAD_REQUEST = "bad_request"
    UNKNOWN_COMMAND = "unknown_command"
    MISSING_SEQ = "missing_seq"
    STALE_SEQ = "stale_seq"
    REFUSED = "refused"
    BUSY = "busy"
    STOPPING = "stopping"
    INTERNAL = "internal"


class CommandError(Exception):
    """A request that is refused: ``code``, the offending ``field`` (or None), ``message`` and,
    for some refusals, ``detail`` (gains outside the stability region: the bound and the
    limits, see ``ErrorInfo``)."""

    def __init__(
        self,
        code: ErrorCode,
        message: str,
        field: str | None = None,
        detail: dict[str, Any] | None = None,
    ):
        super().__init__(message)
        self.code, self.message, self.field, self.detail = code, message, field, detail


class _Req(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    client: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    session: Session | None = Field(
        None, description="random id a client picks once per process; seq counts within it"
    )
    seq: Annotated[int, Field(ge=1, le=SEQ_MAX)] | None = None

    @model_validator(mode="after")
    def _seq_needs_session(self) -> _Req:
        if self.seq is not None and self.session is None:
            raise ValueError("session: a seq counts within a session; give one")
        return self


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
    """Zero current on every amplifier, latched until ``reset``. Accepted whatever its
    ``session`` and ``seq`` (neither is checked nor recorded), never queued behind other
    requests, and it refuses every change still queued."""

    cmd: Literal["estop"]
    reason: Annotated[str, Field(max_length=200)] = "operator e-stop"
    session: str | None = None  # type: ignore[assignment]
    seq: int | None = None  # type: ignore[assignment]

    @model_validator(mode="after")
    def _seq_needs_session(self) -> EstopReq:
        return self


class ResetReq(_Req):
    """Clear a latched fault or e-stop (back to off: nothing enabled), or acknowledge a safe
    state (back to active: the DOFs it flies are the operator's, where their references are)."""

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
    """A new reference for one DOF: sinusoid, hold (setpoint or here), move (with limits).

    Bounded: positions |·| <= POSITION_MAX, amplitude <= AMPLITUDE_MAX, omega <= OMEGA_MAX,
    v_max, a_max <= RATE_MAX."""

    cmd: Literal["trajectory"]
    dof: DofName
    spec: TrajectorySpec

    @model_validator(mode="after")
    def _physical(self) -> TrajectoryReq:
        limits = {
            "offset": POSITION_MAX,
            "setpoint": POSITION_MAX,
            "target": POSITION_MAX,
            "amplitude": AMPLITUDE_MAX,
            "omega": OMEGA_MAX,
            "v_max": RATE_MAX,
            "a_max": RATE_MAX,
        }
        for name, limit in limits.items():
            value = getattr(self.spec, name, None)
            if value is not None and abs(value) > limit:
                raise ValueError(f"spec.{name}: {value:g} is beyond the bound {limit:g}")
        return self


class ParamsReq(_Req):
    """Adaptive estimates Ψ̂ = [m, d_q, d_l, b]: get, reset (to psi0), set, save, load
    (``ops.params_file``)."""

    cmd: Literal["params"]
    action: Literal["get", "reset", "set", "save", "load"] = "get"
    dof: DofName | None = None
    psi: tuple[Finite, Finite, Finite, Finite] | None = None


class IdentifyModeReq(_Req):
    """Allow identification trials (``on``), or not; off ends a trial under way."""

    cmd: Literal["identify_mode"]
    on: bool


class IdentifyReq(_Req):
    """Start identification profile ``profile`` (``[identify.profiles.NAME]``) on ``dof``, or
    ``stop`` the trial running on it; only in identification mode."""

    cmd: Literal["identify"]
    dof: DofName
    profile: ProfileName | None = None
    stop: bool = False

    @model_validator(mode="after")
    def _one_action(self) -> IdentifyReq:
        if (self.profile is None) == (not self.stop):
            raise ValueError("profile: give a profile to start, or stop: true (not both)")
        return self


class CommissionReq(_Req):
    """``rovd commission``: ``start`` the thruster test (every DOF enabled and holding; each
    thruster pulsed in turn, ``daemon.commission``), ``abort`` it, or read its ``status``."""

    cmd: Literal["commission"]
    action: Literal["start", "status", "abort"] = "status"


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
    | IdentifyModeReq
    | IdentifyReq
    | CommissionReq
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
    "identify_mode",
    "identify",
    "commission",
    "heartbeat",
)
READ_ONLY = frozenset({"status", "config"})
UNSEQUENCED = READ_ONLY | {"estop"}  # never refused for their seq, never advance it


class ErrorInfo(BaseModel):
    """``detail``, only on gains refused by the stability region (``rovd.control.stability``):
    ``bound`` (loop_rate, estimator_loop, thrust_noise, eps_step), its ``value`` and ``limit``,
    and ``kp_max``, ``kd_max`` (at the DOF's gains now) and ``margin``."""

    code: ErrorCode
    field: str | None = None
    message: str
    detail: dict[str, Any] | None = None


class Reply(BaseModel):
    """Every reply: ``ok`` and ``state`` (after the change), or ``error``."""

    ok: bool
    cmd: str | None = None
    seq: int | None = None
    state: dict[str, Any] | None = None
    error: ErrorInfo | None = None


_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)


def _depth(raw: bytes) -> int:
    """The deepest nesting of arrays and objects in ``raw`` (outside strings), without parsing."""
    if raw.count(b"[") + raw.count(b"{") <= MAX_DEPTH:
        return 0  # cannot be deeper: the common case costs two scans
    a = np.frombuffer(_STRING.sub(b'""', raw), dtype=np.uint8)
    opens = (a == ord("[")) | (a == ord("{"))
    closes = (a == ord("]")) | (a == ord("}"))
    return int(np.cumsum(opens.astype(np.int32) - closes).max(initial=0))


class _DuplicateKey(Exception):
    def __init__(self, key: str):
        self.key = key


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def _decode(raw: bytes | str) -> Any:
    """``json.loads`` behind the size and depth bounds, refusing keys given twice.

    Raises:
        CommandError: too_large, bad_request (too deep, a duplicate key), bad_json.
    """
    if isinstance(raw, str):
        try:
            raw = raw.encode("utf-8")
        except UnicodeEncodeError:
            raise CommandError(ErrorCode.BAD_JSON, "not JSON: not encodable as UTF-8") from None
    if len(raw) > MAX_REQUEST_BYTES:
        raise CommandError(
            ErrorCode.TOO_LARGE, f"request of {len(raw)} bytes; at most {MAX_REQUEST_BYTES}"
        )
    if _depth(raw) > MAX_DEPTH:
        raise CommandError(ErrorCode.BAD_REQUEST, f"nested deeper than {MAX_DEPTH} levels")
    try:
        return json.loads(raw, object_pairs_hook=_pairs)
    except _DuplicateKey as e:
        key = e.key[:64]
        raise CommandError(ErrorCode.BAD_REQUEST, f"{key}: key given twice", key) from None
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError, over-long integers
        raise CommandError(ErrorCode.BAD_JSON, f"not JSON: {e}") from None
    except RecursionError:  # cannot happen behind MAX_DEPTH; kept so no input escapes
        raise CommandError(ErrorCode.BAD_REQUEST, "nested too deep") from None


def parse_request(raw: bytes | str) -> Request:  # type: ignore[valid-type]
    """Validate one request. Every input, of any size or shape, either returns a request or
    raises ``CommandError``.

    Raises:
        CommandError: too_large; malformed JSON (bad_json); no or unknown ``cmd``
            (unknown_command or bad_request); nesting too deep, a key given twice, any field of
            the wrong type or out of range (bad_request, ``field`` naming it).
    """
    doc = _decode(raw)
    if isinstance(raw, str):
        raw = raw.encode("utf-8")
    if not isinstance(doc, dict):
        raise CommandError(ErrorCode.BAD_REQUEST, "a request is a JSON object")
    cmd = doc.get("cmd")
    if cmd is None:
        raise CommandError(ErrorCode.BAD_REQUEST, "cmd: missing (the command name)", "cmd")
    if not isinstance(cmd, str) or cmd not in COMMANDS:
        shown = repr(cmd)[:80]
        raise CommandError(
            ErrorCode.UNKNOWN_COMMAND,
            f"cmd: unknown command {shown}; expected one of {', '.join(COMMANDS)}",
            "cmd",
        )
    try:
        # Parsed again by pydantic so JSON arrays may fill tuples under strict types; NaN and
        # Infinity literals parse to floats that Finite refuses by field.
        return REQUEST.validate_json(raw, strict=True)
    except ValidationError as e:
        err = _bad_request(e, cmd)
        if cmd == "estop":  # whatever else is wrong with it, the operator asked to stop
            return EstopReq(cmd="estop", reason=f"operator e-stop (malformed: {err.message})"[:200])
        raise err from None


def _bad_request(e: ValidationError, cmd: str) -> CommandError:
    err = e.errors(include_url=False)[0]
    loc = list(err["loc"])
    if loc and loc[0] == cmd:  # the discriminator's own level
        loc = loc[1:]
    loc = [p for p in loc if p not in ("sinusoid", "hold", "move")]
    field = format_loc(tuple(loc)) or None
    msg = err["msg"].removeprefix("Value error, ")
    if field is None and (m := re.match(r"^([A-Za-z_][\w.]*): (.*)$", msg)):
        field, msg = m.group(1), m.group(2)  # a model-level check names its field
    if err.get("type") == "extra_forbidden":
        msg = "unknown field"
    elif err.get("type") in ("missing", "too_long") and loc and isinstance(loc[-1], int):
        field = format_loc(tuple(loc[:-1]))
        msg = "needs 4 values [m, d_q, d_l, b]"
    elif "input" in err and not isinstance(err["input"], dict):
        msg = f"{msg} (got {_short(err['input'])})"
    if field is not None and len(field) > 80:
        field = field[:80]
    more = f" (and {len(e.errors()) - 1} more)" if len(e.errors()) > 1 else ""
    return CommandError(ErrorCode.BAD_REQUEST, f"{field}: {msg}{more}", field)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def ok_reply(req: Any, state: dict[str, Any]) -> dict[str, Any]:
    return {"ok": True, "cmd": req.cmd, "seq": req.seq, "state": state}


def error_reply(err: CommandError, cmd: str | None = None, seq: int | None = None) -> dict:
    error: dict[str, Any] = {"code": err.code.value, "field": err.field, "message": err.message}
    if err.detail is not None:
        error["detail"] = err.detail
    return {"ok": False, "cmd": cmd, "seq": seq, "error": error}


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
