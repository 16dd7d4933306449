"""The whole daemon configuration and its loader."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pydantic import ValidationError, model_validator

from ._base import ConfigError, StrictModel, deep_merge, read_toml, validation_problems
from .control import ControlConfig, DofControl
from .daemon import DaemonConfig
from .estimation import EstimationConfig
from .sensors import SensorsConfig
from .sim import SimConfig
from .thrusters import ThrustersConfig
from .trajectory import TrajectorySpec
from .vehicle import DofModel, DofName, VehicleConfig

_ALL = ("x1", "x2", "x3", "x4")


class RovdConfig(StrictModel):
    """Root of ``config/*.toml``: vehicle model, control, trajectories, simulation, daemon,
    sensors, estimation, thrusters."""

    vehicle: VehicleConfig
    control: ControlConfig
    trajectory: dict[DofName, TrajectorySpec] = {}
    sim: SimConfig = SimConfig()
    daemon: DaemonConfig = DaemonConfig()
    sensors: SensorsConfig = SensorsConfig()
    estimation: EstimationConfig = EstimationConfig()
    thrusters: ThrustersConfig = ThrustersConfig()

    @model_validator(mode="after")
    def _complete(self) -> RovdConfig:
        missing = [d for d in _ALL if d not in self.control.dof]
        if missing:
            raise ValueError(f"control.dof is missing DOF(s) {', '.join(missing)}")
        for dof, override in self.sim.control.items():
            try:
                self._merged_control(dof, override)
            except ValidationError as e:
                probs = validation_problems(e, prefix=f"sim.control.{dof}")
                raise ValueError("; ".join(f"{loc}: {msg}" for loc, msg in probs)) from None
        return self

    def _merged_control(self, dof: str, override: dict[str, Any]) -> DofControl:
        base = self.control.dof[dof].model_dump()  # type: ignore[index]
        return DofControl.model_validate({**base, **override})

    def sim_control(self, dof: str) -> DofControl:
        """The controller settings ``rovd sim`` uses for ``dof``: control.dof with sim overrides."""
        return self._merged_control(dof, self.sim.control.get(dof, {}))  # type: ignore[arg-type]

    def sim_plant(self, dof: str) -> DofModel:
        """The simulated plant's true parameters for ``dof`` (the vehicle model unless set)."""
        return self.sim.plant.get(dof, self.vehicle.model[dof])  # type: ignore[index]


def load_config(path: str | Path, overlays: Iterable[str | Path] = ()) -> RovdConfig:
    """Read, merge and validate a config file and any overlay files (later ones win).

    Raises:
        ConfigError: the file is missing or malformed, or a value is refused; the message names
            the file and the dotted path of each bad field.
    """
    paths = [Path(path), *map(Path, overlays)]
    raw: dict[str, Any] = {}
    for p in paths:
        raw = deep_merge(raw, read_toml(p))
    source = " + ".join(str(p) for p in paths)
    try:
        return RovdConfig.model_validate(raw)
    except ValidationError as e:
        raise ConfigError(source, validation_problems(e)) from None
