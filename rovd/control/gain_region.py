"""A config's gains against their stability region (:mod:`rovd.control.stability`): each DOF's
loop from the config, its trajectory's phases, and the refusal of a config outside the region.

``ControlCore`` runs ``require_inside`` on every config it is built with (nothing flies one
outside the region unless the DOF says ``gain_region = "warn"``); ``set_gains`` asks
``dof_gains_problem`` of every new set and ramp; the operator's ``limits`` are
``config_limits``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.control.stability import Bound, dof_loop, gain_limits, gains_problem, regressor_phases

if TYPE_CHECKING:
    from rovd.config import DofControl, RovdConfig


def config_problem(cfg: RovdConfig, dof: str, kp: float, kd: float, gamma, eps) -> Bound | None:
    """``gains_problem`` for ``dof`` of ``cfg`` on its configured trajectory (a hold if none)
    and the daemon's bumpless approach."""
    i = ("x1", "x2", "x3", "x4").index(dof)
    d = cfg.daemon
    spec = cfg.trajectory.get(dof)  # type: ignore[call-overload]
    phases = regressor_phases(spec, (d.move_v_max[i], d.move_a_max[i]))
    return gains_problem(dof_loop(cfg, dof), kp, kd, gamma, eps, phases)


def config_limits(cfg: RovdConfig, dof: str) -> dict[str, float | None]:
    """``gain_limits`` of ``dof`` at its configured gains and trajectory (Γ, ε as its law
    uses them)."""
    i = ("x1", "x2", "x3", "x4").index(dof)
    c, d = cfg.control.dof[dof], cfg.daemon  # type: ignore[index]
    spec = cfg.trajectory.get(dof)  # type: ignore[call-overload]
    phases = regressor_phases(spec, (d.move_v_max[i], d.move_a_max[i]))
    return gain_limits(dof_loop(cfg, dof), c.kp, c.kd, *adaptation_of(c), phases)


def adaptation_of(ctl: DofControl) -> tuple[tuple[float, ...], float]:
    """``(gamma, eps)`` as ``ctl``'s law uses them: Γ in the adaptive laws, ε in εANL only,
    zeros otherwise (a fixed law's are inert)."""
    gamma = ctl.gamma if ctl.controller in ("AEL", "ANL", "EANL") else (0.0, 0.0, 0.0, 0.0)
    return gamma, ctl.eps if ctl.controller == "EANL" else 0.0


def dof_gains_problem(cfg: RovdConfig, dof: str, ctl: DofControl | None = None) -> Bound | None:
    """The bound that ``ctl`` (default ``control.dof.<dof>``) breaks on this vehicle and its
    trajectory for ``dof``, or None. Γ and ε count in the adaptive laws only."""
    c = cfg.control.dof[dof] if ctl is None else ctl  # type: ignore[index]
    return config_problem(cfg, dof, c.kp, c.kd, *adaptation_of(c))


def require_inside(cfg: RovdConfig) -> None:
    """Refuse ``cfg`` if a DOF's gains leave its stability region, unless that DOF says
    ``gain_region = "warn"`` (a probe of the region, run knowingly).

    Raises:
        ConfigError: naming the config's file and, per DOF, the field and the bound broken.
    """
    from rovd.config.base import ConfigError

    problems = []
    for dof in ("x1", "x2", "x3", "x4"):
        if cfg.control.dof[dof].gain_region == "warn":  # type: ignore[index]
            continue
        bound = dof_gains_problem(cfg, dof)
        if bound is not None:
            problems.append(
                (
                    f"control.dof.{dof}",
                    f"gains outside the stability region ({bound.name}): {bound.message}; "
                    "lower them, or see docs/operations.md (gain limits)",
                )
            )
    if problems:
        raise ConfigError(cfg.source, problems)
