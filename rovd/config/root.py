"""The whole daemon configuration and its loader."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import PrivateAttr, ValidationError, model_validator

from rovd.config.base import ConfigError, StrictModel, deep_merge, read_toml, validation_problems
from rovd.config.control import ControlConfig, DofControl
from rovd.config.daemon import DaemonConfig
from rovd.config.estimation import EstimationConfig
from rovd.config.identify import IdentifyConfig
from rovd.config.locate import VEHICLE, find_config
from rovd.config.ops import OpsConfig
from rovd.config.sensors import SensorsConfig
from rovd.config.sim import SimConfig
from rovd.config.thrusters import ThrustersConfig, configuration_column
from rovd.config.trajectory import TrajectorySpec
from rovd.config.vehicle import DofModel, DofName, VehicleConfig

_ALL = ("x1", "x2", "x3", "x4")
_PARAMS = ("m", "d_q", "d_l", "b")
_BOUND_FACTOR = 10.0  # default upper bound of m, d_q, d_l: this many times the model's value


class RovdConfig(StrictModel):
    """Root of ``config/*.toml``: vehicle model, control, trajectories, simulation, daemon,
    sensors, estimation, thrusters, operations.

    What a config means for the closed loop (the gains' stability region) is the control
    layer's to judge (``rovd.control.gain_region.require_inside``, run by ``ControlCore``): the
    config describes, it does not analyse. ``source`` names where it was read from, so that a
    refusal from there still names the file.
    """

    _source: str = PrivateAttr(default="config")

    vehicle: VehicleConfig
    control: ControlConfig
    trajectory: dict[DofName, TrajectorySpec] = {}
    sim: SimConfig = SimConfig()
    daemon: DaemonConfig = DaemonConfig()
    sensors: SensorsConfig = SensorsConfig()
    estimation: EstimationConfig = EstimationConfig()
    thrusters: ThrustersConfig = ThrustersConfig()
    ops: OpsConfig = OpsConfig()
    identify: IdentifyConfig = IdentifyConfig()

    @model_validator(mode="after")
    def _complete(self) -> RovdConfig:
        missing = [d for d in _ALL if d not in self.control.dof]
        if missing:
            raise ValueError(f"control.dof is missing DOF(s) {', '.join(missing)}")
        for dof in _ALL:
            self._check_bounds(dof)
        self._check_identify_envelope()
        self._check_failsafe()
        curved = [t.name for t in self.thrusters.unit if t.curve is not None]
        if curved and self.daemon.commission.command is None:
            raise ValueError(
                f"daemon.commission.command is required: thrusters {', '.join(curved)} have "
                "thrust curves, whose command is not a current (current_a would be clipped to "
                "the full command)"
            )
        period = 1.0 / self.control.rate_hz
        if not self.daemon.realtime.wake_early(period) < period / 2:
            raise ValueError(
                f"daemon.realtime.wake_early_s ({self.daemon.realtime.wake_early_s:g} s) must be "
                f"below half the control period ({period / 2:g} s at control.rate_hz)"
            )
        for dof, override in self.sim.control.items():
            try:
                self._merged_control(dof, override)
            except ValidationError as e:
                probs = validation_problems(e, prefix=f"sim.control.{dof}")
                raise ValueError("; ".join(f"{loc}: {msg}" for loc, msg in probs)) from None
        return self

    def _check_bounds(self, dof: str) -> None:
        """The model and psi0 lie in the bounds, and an adapting estimate has room to move."""
        lo, hi = self.psi_bounds(dof)
        ctl = self.control.dof[dof]  # type: ignore[index]
        for what, psi in (("vehicle.model", self.vehicle.model[dof].psi), ("psi0", ctl.psi0)):  # type: ignore[index]
            bad = self.psi_problem(dof, psi)
            if bad:
                raise ValueError(f"{what} of {dof} outside vehicle.bounds.{dof}: {bad}")
        for k, name in enumerate(_PARAMS):
            if ctl.gamma[k] > 0 and not lo[k] < hi[k]:
                raise ValueError(
                    f"control.dof.{dof}.gamma adapts {name} but its range is "
                    f"[{lo[k]:g}, {hi[k]:g}]: set vehicle.bounds.{dof}.{name}"
                )

    def _check_identify_envelope(self) -> None:
        """A trial must end (zero thrust on its DOF) before the vehicle's failsafe faults it."""
        env, ident = self.daemon.envelope, self.identify
        for k, dof in enumerate(_ALL):
            for mine, theirs, a, b in (
                (ident.max_excursion, env.max_position_error, "max_excursion", "position"),
                (ident.max_speed, env.max_velocity_error, "max_speed", "velocity"),
            ):
                if not mine[k] < theirs[k]:
                    raise ValueError(
                        f"identify.{a} of {dof} ({mine[k]:g}) must be below "
                        f"daemon.envelope.max_{b}_error ({theirs[k]:g})"
                    )

    def _check_failsafe(self) -> None:
        """A soft fault must not leave a heavy vehicle sinking; an ascent ends in the band."""
        fs, env = self.daemon.failsafe, self.daemon.envelope
        b3 = self.vehicle.model["x3"].b  # type: ignore[index]
        stops = fs.stops()
        if b3 < 0 and stops and not fs.allow_sinking:
            raise ValueError(
                f'daemon.failsafe.{stops[0]} = "stop" cuts every thruster on a soft fault, and '
                f"this vehicle is heavy (vehicle.model.x3.b = {b3:g} N: it sinks at zero "
                "thrust): choose another action or set daemon.failsafe.allow_sinking = true"
            )
        lo, hi = env.bounds(2)
        depth = fs.safe_depth_in(env)
        if not lo <= depth <= hi:
            raise ValueError(
                f"daemon.failsafe.safe_depth ({depth:g} m) must lie in the depth band "
                f"[{lo:g}, {hi:g}] m (daemon.envelope.min_depth, max_depth)"
            )

    def psi_bounds(self, dof: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(low, high)`` of ``[m, d_q, d_l, b]`` for ``dof``: ``vehicle.bounds`` where set,
        else derived from the model (see ``DofBounds``). The one rule for the adaptation's
        projection and for accepting saved or operator-set estimates."""
        model = self.vehicle.model[dof].psi  # type: ignore[index]
        given = self.vehicle.bounds.get(dof)  # type: ignore[call-overload]
        thrust = self.thrust_capability(dof)
        # Drag: the model's drag force at unit speed (1 m/s | 1 rad/s), D1 = d_q + d_l, bounds
        # each drag term: a model without linear drag still lets d_l adapt.
        drag1 = _BOUND_FACTOR * (model[1] + model[2])
        default = [(0.0, _BOUND_FACTOR * model[0]), (0.0, drag1), (0.0, drag1), (-thrust, thrust)]
        ranges = [
            default[k] if given is None or getattr(given, n) is None else getattr(given, n)
            for k, n in enumerate(_PARAMS)
        ]
        return tuple(r[0] for r in ranges), tuple(r[1] for r in ranges)

    def thrust_capability(self, dof: str) -> float:
        """The most force (moment) the thrusters can put on ``dof`` [N | N m], each at its
        larger limit (an upper bound: it ignores the other DOFs' share); inf without thrusters."""
        k = _ALL.index(dof)
        units = self.thrusters.unit
        if not units:
            return float("inf")
        col = np.array([configuration_column(t)[k] for t in units])
        push = np.array([max(t.f_max, -t.f_min) for t in units])
        return float(np.sum(np.abs(col) * push))

    def psi_problem(self, dof: str, psi: Iterable[float]) -> str | None:
        """Why ``psi = [m, d_q, d_l, b]`` is not a physical estimate for ``dof`` (the first
        entry outside ``psi_bounds`` or not finite, named with its value), or None."""
        lo, hi = self.psi_bounds(dof)
        values = [float(v) for v in psi]
        if len(values) != 4:
            return f"needs 4 values [m, d_q, d_l, b], got {len(values)}"
        for k, (name, v) in enumerate(zip(_PARAMS, values, strict=True)):
            if not (lo[k] <= v <= hi[k]):  # NaN fails too
                return f"{name} = {v:g} outside [{lo[k]:g}, {hi[k]:g}]"
        return None

    def _merged_control(self, dof: str, override: dict[str, Any]) -> DofControl:
        base = self.control.dof[dof].model_dump()  # type: ignore[index]
        return DofControl.model_validate({**base, **override})

    def sim_control(self, dof: str) -> DofControl:
        """The controller settings ``rovd sim`` uses for ``dof``: control.dof with sim overrides."""
        return self._merged_control(dof, self.sim.control.get(dof, {}))  # type: ignore[arg-type]

    @property
    def source(self) -> str:
        """The file(s) this config was read from (``load_config``), else "config"."""
        return self._source

    def merged(self, over: dict[str, Any], why: str = "overrides") -> RovdConfig:
        """This config with ``over`` merged in (a TOML overlay's shape), validated again; its
        source says so (``why``).

        Raises:
            pydantic.ValidationError: the result is refused.
        """
        cfg = type(self).model_validate(deep_merge(self.model_dump(), over))
        cfg._source = f"{self._source} + {why}"
        return cfg

    def sim_plant(self, dof: str) -> DofModel:
        """The simulated plant's true parameters for ``dof`` (the vehicle model unless set)."""
        return self.sim.plant.get(dof, self.vehicle.model[dof])  # type: ignore[index]


def load_config(path: str | Path | None, overlays: Iterable[str | Path] = ()) -> RovdConfig:
    """Read, merge and validate a config file and any overlay files (later ones win). With no
    ``path``, the file ``rovd.config.locate.find_config`` finds ($ROVD_CONFIG, /etc/rovd/rovd.toml,
    the packaged JHUROV example).

    Raises:
        ConfigError: the file is missing or malformed, or a value is refused; the message names
            the file and the dotted path of each bad field.
    """
    paths = [find_config(path, VEHICLE), *map(Path, overlays)]
    raw: dict[str, Any] = {}
    for p in paths:
        raw = deep_merge(raw, read_toml(p))
    source = " + ".join(str(p) for p in paths)
    try:
        cfg = RovdConfig.model_validate(raw)
    except ValidationError as e:
        raise ConfigError(source, validation_problems(e)) from None
    cfg._source = source
    return cfg
