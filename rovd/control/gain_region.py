"""A config's gains against their stability region (:mod:`rovd.control.stability`): each DOF's
loop from the config, its trajectory's phases, and the refusal of a config outside the region.

``ControlCore`` runs ``require_inside`` on every config it is built with (nothing flies one
outside the region unless the DOF says ``gain_region = "warn"``); ``set_gains`` asks
``dof_gains_problem`` of every new set and ramp; the operator's ``limits`` are
``config_limits``. A DOF's degraded gains (``control.dof.<dof>.degraded``) are checked in the
loop of its degraded mode (``degraded_loop_config``: the fixes it is left with) and in its
normal loop, with the ramp between the two sets.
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


def degraded_loop_config(cfg: RovdConfig, dof: str) -> RovdConfig:
    """``cfg`` as the region sees ``dof`` in its degraded mode: its Kalman filter fed at
    ``degraded.fix_rate_hz`` with fixes of σ ``degraded.meas_sigma`` (none: the ``dvl_usbl``
    suite's USBL σ for x1, x2, else the DOF's own)."""
    g = cfg.control.dof[dof].degraded  # type: ignore[index]
    assert g is not None, f"{dof} has no degraded gains"
    sigma = g.meas_sigma
    if sigma is None:
        est = cfg.estimation
        usbl = est.suite == "dvl_usbl" and dof in ("x1", "x2")
        sigma = est.dvl_usbl.usbl_sigma_m if usbl else est.kalman[dof].meas_sigma  # type: ignore[index]
    over = {"estimation": {"kalman": {dof: {"fix_rate_hz": g.fix_rate_hz, "meas_sigma": sigma}}}}
    return cfg.merged(over, f"{dof}'s degraded mode")


def degraded_gains_problem(cfg: RovdConfig, dof: str) -> tuple[str, Bound] | None:
    """Where ``dof``'s degraded gains break the region, or None: ``("degraded mode", bound)``
    in the degraded mode's loop, ``("normal loop", bound)`` for them or a quarter point of the
    ramp from the normal gains to them in the DOF's normal loop. None without degraded gains."""
    c = cfg.control.dof[dof]  # type: ignore[index]
    g = c.degraded
    if g is None:
        return None
    gamma, eps = adaptation_of(c)
    bound = config_problem(degraded_loop_config(cfg, dof), dof, g.kp, g.kd, gamma, eps)
    if bound is not None:
        return "degraded mode", bound
    for f in (1.0, 0.25, 0.5, 0.75):  # the region need not be convex: the ramp's points
        kp, kd = (1 - f) * c.kp + f * g.kp, (1 - f) * c.kd + f * g.kd
        bound = config_problem(cfg, dof, kp, kd, gamma, eps)
        if bound is not None:
            return "normal loop", bound
    return None


def require_inside(cfg: RovdConfig) -> None:
    """Refuse ``cfg`` if a DOF's gains leave its stability region, unless that DOF says
    ``gain_region = "warn"`` (a probe of the region, run knowingly); its degraded gains too
    (``degraded_gains_problem``).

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
        degraded = degraded_gains_problem(cfg, dof)
        if degraded is not None:
            where, bound = degraded
            problems.append(
                (
                    f"control.dof.{dof}.degraded",
                    f"degraded gains outside the stability region of the {where} "
                    f"({bound.name}): {bound.message}; lower them",
                )
            )
    if problems:
        raise ConfigError(cfg.source, problems)
