"""``rovd identify LOG...``: the plant model of eq. (3) per DOF from a vehicle's own trials (§II).

For each DOF the logs give the thrust τ (logged force, or the thrust the logged currents make
through ``k_t`` and the thruster geometry) and the body velocity v
(:mod:`rovd.analysis.segments`); the model

    τ = m v̇ + d_q v|v| + d_l v + b                      (eq. 3)
    v̇ = α τ + β v|v| + μ v + ν                          (eq. 5, Table II)

is fitted by one of two identifiers (:mod:`rovd.analysis.fitting`): ``lsq`` (default), least
squares with the paper's simulation error as its criterion and Newey-West intervals, or
``adaptive``, the stable adaptive identifier of §II.

Validation: the last ``holdout`` fraction of every segment is not used for fitting; the fitted
model is simulated on its logged thrust from its first logged velocity and ``e = mean|v_model −
v_p|`` is reported (Table III's error), alongside the same on the fitting part.

Bad logs are refused with :class:`IdentifyError` naming the problem: no rows for the DOF, NaN,
too short, a DOF that never moves, thrust that never changes, saturation throughout, data that
cannot separate the four parameters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS
from rovd.analysis.fitting import fit_adaptive, fit_lsq, physical_covariance, validation_error
from rovd.analysis.segments import (
    SMOOTH_S,
    IdentifyError,
    Segment,
    check_data,
    segments_from_log,
    thrust_from_currents,
)
from rovd.control.model import lumped_to_physical

UNITS = {
    "x1": {"m": "kg", "d_q": "kg/m", "d_l": "kg/s", "b": "N"},
    "x4": {"m": "kg m^2/rad", "d_q": "kg m^2", "d_l": "kg m^2/(rad s)", "b": "N m"},
}
UNITS["x2"] = UNITS["x3"] = UNITS["x1"]


def identify_dof(
    segs: Sequence[Segment],
    dof: str,
    method: str = "lsq",
    holdout: float = 0.25,
    sat_fraction: float | None = None,
) -> dict[str, Any]:
    """Identify one DOF; the result dict of ``--json`` (physical and lumped parameters, CIs,
    ``e`` on the fitting and the held-out data).

    Raises:
        IdentifyError: the data cannot give a model (the message says why).
    """
    check_data(segs, dof, sat_fraction)
    fit_part, held = [], []
    for s in segs:
        f, h = s.split(holdout)
        fit_part.append(f)
        if h is not None:
            held.append(h)
    check_data(fit_part, dof)
    if method == "lsq":
        fit = fit_lsq(fit_part)
    elif method == "adaptive":
        fit = fit_adaptive(fit_part)
    else:
        raise IdentifyError(f"unknown method {method!r} (lsq or adaptive)")
    if not (
        fit.phi[0] > 0 and fit.phi[1] <= 0 and fit.phi[2] <= 0 and np.all(np.isfinite(fit.phi))
    ):
        raise IdentifyError(f"{dof}: the {method} fit is not a model of eq. (3): Φ = {fit.phi}")
    phys = lumped_to_physical(*fit.phi)
    psi = np.array([phys.m, phys.d_q, phys.d_l, phys.b], dtype=float) + 0.0  # no -0.0
    params: dict[str, Any] = {}
    lumped: dict[str, Any] = {}
    pcov = physical_covariance(fit.phi, fit.cov) if fit.cov is not None else None
    for k, name in enumerate(("m", "d_q", "d_l", "b")):
        entry: dict[str, Any] = {"value": float(psi[k]), "unit": UNITS[dof][name]}
        if pcov is not None:
            sd = math.sqrt(max(pcov[k, k], 0.0))
            entry["std"] = sd
            entry["ci95"] = [float(psi[k] - 1.96 * sd), float(psi[k] + 1.96 * sd)]
        params[name] = entry
    for k, name in enumerate(("alpha", "beta", "mu", "nu")):
        entry = {"value": float(fit.phi[k])}
        if fit.cov is not None:
            sd = math.sqrt(max(fit.cov[k, k], 0.0))
            entry["std"] = sd
            entry["ci95"] = [float(fit.phi[k] - 1.96 * sd), float(fit.phi[k] + 1.96 * sd)]
        if fit.spread is not None:
            entry["spread"] = float(fit.spread[k])
        lumped[name] = entry
    model = fit.lumped
    return {
        "dof": dof,
        "method": method,
        "params": params,
        "lumped": lumped,
        "e_fit": validation_error(model, fit_part),
        "e_holdout": validation_error(model, held) if held else None,
        "samples": int(sum(s.t.size for s in segs)),
        "seconds": float(sum(s.seconds for s in segs)),
        "held_out_s": float(sum(s.seconds for s in held)),
        "segments": len(segs),
        "iterations": fit.iterations,
        "notes": fit.notes,
    }


def identify_logs(
    paths: Sequence[str | Path],
    dofs: Sequence[str] | None = None,
    method: str = "lsq",
    holdout: float = 0.25,
    allocator: Any = None,
    progress: Callable[[float, str], object] | None = None,
    velocity: str = "positions",
    window_s: float = SMOOTH_S,
) -> dict[str, dict[str, Any]]:
    """Identify every DOF in ``dofs`` (default: every DOF enabled somewhere in the logs) from
    the run logs ``paths``; each file is its own trial. ``allocator``: a
    :class:`rovd.control.allocation.Allocator` to take the thrust from the logged currents.
    ``progress``: told the number of DOFs fitted so far and the one being fitted;
    ``velocity``, ``window_s``: see :func:`segments_from_log`.

    Raises:
        IdentifyError: a log cannot be read, or a requested DOF cannot be identified.
    """
    from rovd.analysis.logread import read_log

    logs = []
    for p in paths:
        try:
            logs.append((str(p), read_log([p])))
        except (OSError, ValueError) as e:
            raise IdentifyError(f"{p}: {e}") from e
    if dofs is None:
        dofs = [
            d
            for d in DOFS
            if any(
                f"{d}_en" in lg and np.any(np.asarray(lg[f"{d}_en"], float) > 0) for _, lg in logs
            )
        ]
        if not dofs:
            raise IdentifyError("no DOF was enabled in these logs")
    out = {}
    for k, d in enumerate(dofs):
        if progress is not None:
            progress(k, f"fitting {d}")
        segs: list[Segment] = []
        sat_on, n_on = 0, 0
        for name, lg in logs:
            thrust = thrust_from_currents(lg, allocator) if allocator is not None else None
            segs += segments_from_log(lg, d, name, thrust, velocity, window_s)
            if f"{d}_en" in lg:
                on = np.asarray(lg[f"{d}_en"], float) > 0
                n_on += int(on.sum())
                if f"{d}_sat" in lg:
                    sat_on += int((on & (np.asarray(lg[f"{d}_sat"], float) > 0)).sum())
        out[d] = identify_dof(segs, d, method, holdout, sat_on / n_on if n_on else None)
        out[d]["velocity"] = velocity if velocity == "estimate" else f"positions, {window_s:g} s"
    return out


def fragment_toml(results: dict[str, dict[str, Any]], header: str = "") -> str:
    """A TOML overlay for the vehicle config: ``[vehicle.model.xN]`` with m, d_q, d_l, b (the
    physical form of eq. 3, as ``config/jhurov.toml`` writes it)."""
    lines = [f"# {ln}" for ln in header.splitlines()] if header else []
    for d, r in results.items():
        p = r["params"]
        e = r["e_holdout"] if r["e_holdout"] is not None else r["e_fit"]
        lines.append(f"\n[vehicle.model.{d}]   # {r['method']}, e = {e:.4g}")
        for name in ("m", "d_q", "d_l", "b"):
            lines.append(f"{name} = {p[name]['value']!r}")
    return "\n".join(lines).lstrip("\n") + "\n"


def format_table(results: dict[str, dict[str, Any]]) -> str:
    lines = [f"{'DOF':<4} {'m':>22} {'d_q':>22} {'d_l':>22} {'b':>20} {'e_fit':>9} {'e_held':>9}"]
    for d, r in results.items():
        cells = []
        for name in ("m", "d_q", "d_l", "b"):
            p = r["params"][name]
            sd = p.get("std")
            cells.append(
                f"{p['value']:.4g} ± {1.96 * sd:.2g}" if sd is not None else f"{p['value']:.4g}"
            )
        eh = r["e_holdout"]
        lines.append(
            f"{d:<4} {cells[0]:>22} {cells[1]:>22} {cells[2]:>22} {cells[3]:>20} "
            f"{r['e_fit']:9.4g} {(f'{eh:9.4g}' if eh is not None else '        -')}"
        )
        lu = r["lumped"]
        lines.append(
            "     Table II: "
            + ", ".join(f"{k} = {lu[k]['value']:.4g}" for k in ("alpha", "beta", "mu", "nu"))
        )
        for note in r["notes"]:
            lines.append(f"     note: {note}")
    lines.append("(± 95 % confidence; e = mean|v_model - v_p| [m/s | rad/s], §II)")
    return "\n".join(lines)
