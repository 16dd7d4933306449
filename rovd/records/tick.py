"""The record of one tick: the plain numbers a run log row and a live-view message are made of.

Taken on the loop's thread from the core's ``TickResult`` and the estimator's state (copies, as
Python floats, ints and bools: the arrays they come from change on the next tick), then handed
to whatever formats it (the CSV and MCAP run logs, :mod:`rovd.runtime`; the live view,
:mod:`rovd.ops.foxglove`) on another thread.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rovd import SENSORS


def _zeros() -> list[int]:
    return [0, 0, 0, 0]


def _falses() -> list[bool]:
    return [False] * len(SENSORS)


@dataclass(slots=True)
class TickRecord:
    """One logged tick as plain numbers, taken on the loop's thread (copies: the arrays it came
    from change on the next tick); formatted by the writer thread. Per-DOF lists are in
    ``DOFS`` order; ``psi`` rows are ``[m̂, d̂_Q, d̂_L, b̂]`` (paper eq. 9); currents [A] in
    ``thrusters.unit`` order; the estimator's beliefs (``rovd.estimation.beliefs.Belief``):
    ``heading_offset``, ``heading_correction`` [rad], ``refused`` and ``restarts`` per DOF,
    ``suspect`` per sensor of ``SENSORS``."""

    t: float
    mode: str
    reason: str
    lateness_us: float
    compute_us: float
    send_us: float
    sample_age_ms: float
    missed: int
    enabled: list[bool]
    tracking: list[bool]
    x_d: list[float]
    v_d: list[float]
    x: list[float]
    v: list[float]
    dx: list[float]
    dv: list[float]
    tau: list[float]
    tau_ff: list[float]
    tau_p: list[float]
    tau_d: list[float]
    saturated: list[bool]
    psi: list[list[float]]
    currents: list[float]
    t_utc: float | None = None
    heading_offset: float = 0.0
    heading_correction: float = 0.0
    refused: list[int] = field(default_factory=_zeros)
    restarts: list[int] = field(default_factory=_zeros)
    suspect: list[bool] = field(default_factory=_falses)

    @classmethod
    def of(
        cls,
        res: Any,
        state: Any,
        lateness_s: float,
        missed: int,
        compute_s: float,
        send_s: float,
        age_ms: float,
        belief: Any = None,
    ) -> TickRecord:
        """From a ``TickResult``, the estimator's state (``x``, ``v``) and its ``Belief``."""
        control = res.control
        # tolist(): one call per array for the same Python floats and bools as float()/bool()
        # per element; this is on the loop's thread.
        return cls(
            t=float(res.t),
            mode=res.mode.value,
            reason=str(res.reason),
            lateness_us=lateness_s * 1e6,
            compute_us=compute_s * 1e6,
            send_us=send_s * 1e6,
            sample_age_ms=float(age_ms),
            missed=int(missed),
            enabled=_list(res.enabled, bool),
            tracking=_list(res.tracking, bool),
            x_d=_list(res.x_d),
            v_d=_list(res.v_d),
            x=_list(state.x),
            v=_list(state.v),
            dx=_list(control.dx),
            dv=_list(control.dv),
            tau=_list(res.tau),
            tau_ff=_list(control.tau_ff),
            tau_p=_list(control.tau_p),
            tau_d=_list(control.tau_d),
            saturated=_list(res.saturated, bool),
            psi=[_list(row) for row in res.psi],
            currents=_list(res.currents),
            **({} if belief is None else _belief_fields(belief)),
        )


def _belief_fields(belief: Any) -> dict[str, Any]:
    """The record's fields from an estimator ``Belief`` (plain floats, ints, bools)."""
    return {
        "heading_offset": float(belief.heading_offset),
        "heading_correction": float(belief.heading_correction),
        "refused": list(belief.refused),
        "restarts": list(belief.restarts),
        "suspect": [n in belief.suspect for n in SENSORS],
    }


def _list(a: Any, kind: type = float) -> list:
    """``a`` as a list of Python ``kind`` (floats or bools)."""
    if isinstance(a, np.ndarray):
        return a.astype(kind, copy=False).tolist()
    return [kind(v) for v in a]
