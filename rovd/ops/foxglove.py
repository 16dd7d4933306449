"""The live view: the daemon's telemetry served over Foxglove's WebSocket protocol.

A process of its own (``rovd foxglove``), never the control process: it subscribes to the
telemetry PUB socket (:mod:`rovd.ops.telemetry`) like any other client and republishes each
record on the topics and JSON schemas of the MCAP run log (:mod:`rovd.records.topics`:
``/rovd/health``, ``/rovd/state``, ``/rovd/reference``, ``/rovd/error``, ``/rovd/tau``,
``/rovd/estimates``, ``/rovd/currents``, ``/rovd/pose``), so one Foxglove layout
(``docs/foxglove_layout.json``) shows a dive live and its log afterwards. A message's log time
is the record's ``wall`` (UTC when the daemon built it). A slow or stuck viewer costs the daemon
nothing: the telemetry socket drops records for a subscriber that falls behind, and this bridge
drops what its viewers cannot take (the SDK's per-client backlog).

The ``foxglove-sdk`` package is an optional extra (``pip install 'rovd[foxglove]'``), imported
only here; :func:`load_sdk` says how to install it when it is missing.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from rovd import DOFS, SENSORS
from rovd.records.tick import TickRecord
from rovd.records.topics import encode_message, tick_messages, topic_schemas

INSTALL_HINT = "the live view needs foxglove-sdk: pip install 'rovd[foxglove]'"
# Not in telemetry records (the run log has them): published as null.
_NAN = math.nan


class SdkMissing(RuntimeError):
    """``foxglove-sdk`` is not installed."""


def load_sdk() -> Any:
    """The ``foxglove`` module.

    Raises:
        SdkMissing: not installed (the message says how to install it).
    """
    try:
        import foxglove
    except ImportError:
        raise SdkMissing(INSTALL_HINT) from None
    return foxglove


def _num(v: Any) -> float:
    return _NAN if v is None else float(v)


def tick_record(rec: dict[str, Any]) -> TickRecord:
    """A telemetry record as the run log's :class:`TickRecord` (null back to NaN; what the
    telemetry does not carry, the send time and sample age, as NaN; ``tracking`` as enabled).

    Raises:
        KeyError, TypeError, ValueError: not a telemetry record.
    """

    def per(key: str) -> list[float]:
        vals = rec[key]
        if len(vals) != len(DOFS):
            raise ValueError(f"{key}: {len(vals)} values, not {len(DOFS)}")
        return [_num(v) for v in vals]

    enabled = [bool(v) for v in rec["enabled"]]
    return TickRecord(
        t=float(rec["t"]),
        mode=str(rec["mode"]),
        reason=str(rec.get("reason", "")),
        lateness_us=_num(rec.get("lateness_us")),
        compute_us=_num(rec.get("compute_us")),
        send_us=_NAN,
        sample_age_ms=_NAN,
        missed=int(rec.get("missed", 0)),
        enabled=enabled,
        tracking=enabled,
        x_d=per("x_d"),
        v_d=per("v_d"),
        x=per("x"),
        v=per("v"),
        dx=per("dx"),
        dv=per("dv"),
        tau=per("tau"),
        tau_ff=per("tau_ff"),
        tau_p=per("tau_p"),
        tau_d=per("tau_d"),
        saturated=[bool(v) for v in rec["saturated"]],
        psi=[[_num(p) for p in row] for row in rec["psi"]],
        currents=[_num(c) for c in rec["currents"]],
        t_utc=float(rec["wall"]),
        heading_offset=_num(rec.get("heading_offset", 0.0)),
        heading_correction=_num(rec.get("heading_correction", 0.0)),
        refused=[int(v) for v in rec.get("gate_refused", [0] * len(DOFS))],
        restarts=[int(v) for v in rec.get("filter_restarts", [0] * len(DOFS))],
        suspect=[n in (rec.get("suspect") or {}) for n in SENSORS],
    )


class Bridge:
    """Foxglove channels for the run log's topics on a context of its own, fed one telemetry
    record at a time (:meth:`publish`); ``names``: the thrusters, in config order."""

    def __init__(self, names: Sequence[str], sdk: Any | None = None):
        self.fox = sdk or load_sdk()
        self.names = list(names)
        self.context = self.fox.Context()
        self.channels: dict[str, Any] = {}
        for topic, (name, schema) in topic_schemas(self.names).items():
            if topic == "/rovd/events":  # the daemon's log lines are not in its telemetry
                continue
            self.channels[topic] = self.fox.Channel(
                topic,
                schema=self.fox.Schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                ),
                message_encoding="json",
                context=self.context,
            )
        self.published = 0
        self.refused = 0

    def publish(self, rec: dict[str, Any]) -> bool:
        """Publish one telemetry record; False (and counted) when it is not one."""
        try:
            tick = tick_record(rec)
            if len(tick.currents) != len(self.names):
                raise ValueError(f"{len(tick.currents)} currents, {len(self.names)} thrusters")
        except (KeyError, TypeError, ValueError):
            self.refused += 1
            return False
        assert tick.t_utc is not None
        ns = round(tick.t_utc * 1e9)
        for topic, body in tick_messages(tick, self.names):
            self.channels[topic].log(encode_message(body), log_time=ns)
        self.published += 1
        return True

    def serve(self, host: str, port: int) -> Any:
        """Start Foxglove's WebSocket server for these channels (the SDK's own thread); the
        caller stops it (``.stop()``). ``port`` 0: any free port (``.port`` says which)."""
        return self.fox.start_server(
            name="rovd", host=host, port=port, context=self.context, supported_encodings=["json"]
        )


# ---- the layout --------------------------------------------------------------------------


def layout(names: Sequence[str]) -> str:
    """The Foxglove layout of ``docs/foxglove_layout.json`` (JSON), for the live view and for
    an MCAP run log alike: tabs of plots (reference and estimate, errors, τ by term, Ψ̂,
    thruster currents ``names``, loop timing), the mode over time, the pose in 3D and the
    daemon's events; every series is a path into the topics above."""
    import foxglove.layouts as fl  # the SDK's own model of a layout: always what it accepts

    def plot(title: str, series: list[tuple[str, str]], ylabel: str) -> Any:
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(
                paths=[fl.PlotSeries(value=v, label=lbl) for v, lbl in series],
                y_axis_label=ylabel,
                show_legend=True,
                legend_display="top",
                is_synced=True,
            ),
        )

    def grid(panels: list[Any]) -> Any:
        half = (len(panels) + 1) // 2
        cols = [panels[:half], panels[half:]]
        return fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    content=fl.SplitContainer(
                        direction="column", items=[fl.SplitItem(content=p) for p in col]
                    )
                )
                for col in cols
                if col
            ],
        )

    units = {"x1": ("m", "m/s", "N"), "x2": ("m", "m/s", "N"), "x3": ("m", "m/s", "N"),
             "x4": ("rad", "rad/s", "N m")}  # fmt: skip
    tracking = [
        plot(
            f"{d}: reference and estimate",
            [(f"/rovd/reference.{d}.x_d", "x_d"), (f"/rovd/state.{d}.x", "x̂")],
            f"{d} [{units[d][0]}]",
        )
        for d in DOFS
    ]
    errors = [
        plot(
            f"{d}: tracking error",
            [(f"/rovd/error.{d}.dx", "Δx"), (f"/rovd/error.{d}.dv", "Δv")],
            f"Δx [{units[d][0]}], Δv [{units[d][1]}]",
        )
        for d in DOFS
    ]
    tau = [
        plot(
            f"{d}: control force by term",
            [
                (f"/rovd/tau.{d}.{k}", lbl)
                for k, lbl in (("tau", "τ"), ("tau_ff", "τ_ff"), ("tau_p", "τ_p"), ("tau_d", "τ_d"))
            ],
            f"τ [{units[d][2]}]",
        )
        for d in DOFS
    ]
    psi = [
        plot(
            f"{d}: adaptive estimates Ψ̂",
            [
                (f"/rovd/estimates.{d}.{k}", k.removesuffix("_hat") + "̂")
                for k in ("m_hat", "d_q_hat", "d_l_hat", "b_hat")
            ],
            "Ψ̂ (SI units, eq. 9)",
        )
        for d in DOFS
    ]
    currents = plot(
        "thruster currents",
        [(f"/rovd/currents.current_A.{n}", n) for n in names],
        "commanded current [A]",
    )
    timing = plot(
        "loop timing",
        [("/rovd/health.lateness_us", "lateness"), ("/rovd/health.compute_us", "compute")],
        "[µs]",
    )
    mode = fl.StateTransitionsPanel(
        title="mode",
        config=fl.StateTransitionsConfig(
            paths=[fl.StateTransitionsSeries(value="/rovd/health.mode", label="mode")],
            is_synced=True,
        ),
    )
    pose = fl.ThreeDeePanel(
        title="pose (NED)",
        config=fl.ThreeDeeConfig(
            follow_tf="ned",
            topics={"/rovd/pose": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow")},
        ),
    )
    events = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/rovd/events"))
    health = fl.RawMessagesPanel(
        title="health", config=fl.RawMessagesConfig(topic_path="/rovd/health")
    )
    tabs = fl.TabContainer(
        tabs=[
            fl.TabItem(title="tracking", content=grid(tracking)),
            fl.TabItem(title="errors", content=grid(errors)),
            fl.TabItem(title="τ", content=grid(tau)),
            fl.TabItem(title="Ψ̂", content=grid(psi)),
            fl.TabItem(title="currents, timing", content=grid([currents, timing])),
        ]
    )
    side = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(proportion=1, content=mode),
            fl.SplitItem(proportion=1, content=health),
            fl.SplitItem(proportion=2, content=pose),
            fl.SplitItem(proportion=1, content=events),
        ],
    )
    root = fl.SplitContainer(
        direction="row",
        items=[fl.SplitItem(proportion=3, content=tabs), fl.SplitItem(proportion=1, content=side)],
    )
    text = fl.Layout(content=root).to_json()
    return json.dumps(json.loads(text), indent=1, ensure_ascii=False) + "\n"
