"""``[identify]``: the daemon's identification trials (paper §II) and their envelope.

A trial applies one profile to one DOF (``rovctl identify x1 --profile NAME``) while the other
DOFs keep station; it runs only in identification mode, which the operator turns on
(``rovctl identify-mode on``). Profiles:

- ``kind = "thrust"``: open loop. The DOF's controller is set aside and its thrust follows the
  profile's ``segments`` in turn, repeated until ``duration_s``: a ``sine`` of ``amplitude``
  [N | N m] and ``frequency`` [Hz] for ``cycles`` whole cycles (it starts and ends at zero), or
  a ``step`` doublet, ``+amplitude`` for ``hold_s`` then ``-amplitude`` for ``hold_s`` (so the
  DOF heads back towards its start), each followed by ``rest_s`` at zero. ``offset`` [N | N m]
  is added throughout; none = the DOF's model buoyancy ``b`` (the thrust that holds it still),
  so a heave trial does not rise or sink on its own.
- ``kind = "chirp"``: closed loop. The DOF's own controller tracks ``x_d = x0 + A w(t)
  sin φ(t)`` about where its reference is at the start, the frequency swept linearly from
  ``f0`` to ``f1`` [Hz] over ``duration_s``; ``w`` fades the amplitude in and out over
  ``ramp_s`` (none = one period of ``f0``, at most a quarter of ``duration_s``), so x_d, v_d
  and a_d start and end at rest.

``dofs``: the DOFs a profile may run on (none = any); a thrust profile is sized for one DOF's
mass and drag, and a heave profile on yaw is a mistake worth refusing.

Envelope: a trial ends early, at zero thrust on its DOF (the DOF is disabled), when the DOF is
more than ``max_excursion`` [m, m, m, rad] from where the trial started or faster than
``max_speed`` [m/s, m/s, m/s, rad/s]. Both must lie inside ``daemon.envelope`` (checked by the
root config), so the trial ends before the vehicle's own failsafe faults it.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from rovd.config.base import Finite, NonNegative, Positive, StrictModel
from rovd.config.vehicle import DofName

Limit4 = tuple[Positive, Positive, Positive, Positive]
ProfileName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]


class SineSegment(StrictModel):
    """``amplitude sin(2π frequency t)`` for ``cycles`` whole cycles, then ``rest_s`` at zero.
    The amplitude's sign is the first half-cycle's direction: a sine from rest moves the DOF
    one way on average, so alternating signs keep a sequence about its start."""

    shape: Literal["sine"]
    amplitude: Finite  # [N | N m]
    frequency: Positive  # [Hz]
    cycles: Annotated[int, Field(ge=1)] = 2
    rest_s: NonNegative = 0.0

    @model_validator(mode="after")
    def _nonzero(self) -> SineSegment:
        if self.amplitude == 0:
            raise ValueError("amplitude: a sine of 0 excites nothing")
        return self


class StepSegment(StrictModel):
    """``+amplitude`` for ``hold_s``, ``-amplitude`` for ``hold_s``, then ``rest_s`` at zero."""

    shape: Literal["step"]
    amplitude: Finite  # [N | N m], either sign: the first half's thrust
    hold_s: Positive
    rest_s: NonNegative = 0.0

    @model_validator(mode="after")
    def _nonzero(self) -> StepSegment:
        if self.amplitude == 0:
            raise ValueError("amplitude: a step of 0 excites nothing")
        return self


Segment = Annotated[SineSegment | StepSegment, Field(discriminator="shape")]


class ThrustProfile(StrictModel):
    """Open-loop thrust on the DOF (see the module docstring)."""

    kind: Literal["thrust"]
    segments: Annotated[list[Segment], Field(min_length=1)]
    duration_s: Positive
    offset: Finite | None = None  # [N | N m]; none = the DOF's model b
    dofs: list[DofName] | None = None


class ChirpProfile(StrictModel):
    """Closed-loop tracking of a linear chirp about the start (see the module docstring)."""

    kind: Literal["chirp"]
    amplitude: Positive  # [m | rad]
    f0: Positive  # [Hz]
    f1: Positive  # [Hz]
    duration_s: Positive
    ramp_s: NonNegative | None = None
    dofs: list[DofName] | None = None

    @property
    def ramp(self) -> float:
        """The fade-in and fade-out time [s]."""
        if self.ramp_s is not None:
            return self.ramp_s
        return min(1.0 / self.f0, 0.25 * self.duration_s)

    @model_validator(mode="after")
    def _ramps_fit(self) -> ChirpProfile:
        ramp = self.ramp
        if 2.0 * ramp > self.duration_s:
            raise ValueError(
                f"ramp_s: fading in and out ({ramp:g} s each) takes longer than duration_s"
            )
        return self


Profile = Annotated[ThrustProfile | ChirpProfile, Field(discriminator="kind")]


class IdentifyConfig(StrictModel):
    """Identification trials: the profiles by name and the envelope that ends a trial."""

    max_excursion: Limit4 = (0.5, 0.5, 0.3, 0.5)
    max_speed: Limit4 = (0.4, 0.4, 0.3, 0.6)
    profiles: dict[ProfileName, Profile] = {}
