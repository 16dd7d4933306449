"""Reference trajectories per DOF (paper Tables IV, VI, VIII)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from rovd.config.base import Finite, NonNegative, Positive, StrictModel


class SinusoidSpec(StrictModel):
    """``x_d = offset + amplitude*cos(omega*t + phase)``: amplitude [m | rad], omega [rad/s].

    offset [m | rad]: the centre; none (default) = the DOF's position when the trajectory starts,
    so a depth or heading sinusoid runs about where the vehicle is.
    """

    kind: Literal["sinusoid"]
    amplitude: NonNegative
    omega: Positive
    offset: Finite | None = None
    phase: Finite = 0.0


class HoldSpec(StrictModel):
    """Hold a setpoint [m | rad]; without one, hold the position the DOF has when it starts."""

    kind: Literal["hold"]
    setpoint: Finite | None = None


class MoveSpec(StrictModel):
    """Smooth move from the current state to ``target`` [m | rad], then hold.

    v_max [m/s | rad/s] and a_max [m/s^2 | rad/s^2] bound the reference's speed and acceleration.
    """

    kind: Literal["move"]
    target: Finite
    v_max: Positive
    a_max: Positive


TrajectorySpec = Annotated[SinusoidSpec | HoldSpec | MoveSpec, Field(discriminator="kind")]
