"""Identification excitations (paper §II) and one trial's rules; pure, no clock and no I/O.

``rovd.control.identification.Identification`` (``core.identification``; ``ControlCore``'s
``start_trial`` and ``stop_trial`` go to it) owns the trial and asks this module, once per
tick, what the trial wants: the open-loop thrust of a ``thrust`` profile (``Trial.thrust``),
the chirp reference of a ``chirp`` profile (``Trial.reference``), whether the DOF has left the
trial's envelope (``Trial.envelope_problem``) and whether the time is up (``Trial.over``).
The profiles are ``rovd.config.identify``'s.

Why these signals: eq. (3) has four parameters, and a trial separates them when it holds the
DOF at several speed-to-acceleration ratios (m against the drags) and several speeds (d_q
against d_l), both signs (b against the drags' odd terms). Sines of several amplitudes and
frequencies, doublets of several levels and a chirp all do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rovd import DOFS
from rovd.config import RovdConfig
from rovd.config.identify import ChirpProfile, SineSegment, StepSegment, ThrustProfile
from rovd.control.trajectory import Ref
from rovd.frames import wrap_angle

TWO_PI = 2.0 * math.pi


# ---- open-loop thrust -----------------------------------------------------------------------


def segment_seconds(seg: SineSegment | StepSegment) -> float:
    """How long one segment lasts, its rest included [s]."""
    if isinstance(seg, SineSegment):
        return seg.cycles / seg.frequency + seg.rest_s
    return 2.0 * seg.hold_s + seg.rest_s


def sequence_seconds(profile: ThrustProfile) -> float:
    """One pass through the profile's segments [s]; the sequence repeats until ``duration_s``."""
    return sum(segment_seconds(s) for s in profile.segments)


def peak_thrust(profile: ThrustProfile) -> float:
    """The largest |thrust| a profile asks for, its offset excluded [N | N m]."""
    return max(abs(s.amplitude) for s in profile.segments)


def thrust_at(profile: ThrustProfile, s: float) -> float:
    """The profile's thrust ``s`` seconds into the trial, its offset excluded [N | N m]; 0 once
    ``duration_s`` is over (and before the start)."""
    if not 0.0 <= s < profile.duration_s:
        return 0.0
    s = s % sequence_seconds(profile)
    for seg in profile.segments:
        length = segment_seconds(seg)
        if s < length:
            return _segment_thrust(seg, s)
        s -= length
    return 0.0  # rounding at the very end of a pass


def _segment_thrust(seg: SineSegment | StepSegment, s: float) -> float:
    if isinstance(seg, SineSegment):
        active = seg.cycles / seg.frequency
        return seg.amplitude * math.sin(TWO_PI * seg.frequency * s) if s < active else 0.0
    if s < seg.hold_s:
        return seg.amplitude
    if s < 2.0 * seg.hold_s:
        return -seg.amplitude
    return 0.0


# ---- closed-loop chirp ----------------------------------------------------------------------


def _fade(u: float) -> tuple[float, float, float]:
    """The quintic smoothstep ``w(u) = 10u³ − 15u⁴ + 6u⁵`` on [0, 1] and its first two
    derivatives in u: 0 → 1 with zero slope and curvature at both ends, so the chirp's x_d, v_d
    and a_d start and end continuous (the controller's τ does not jump)."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (
        u * u * u * (10.0 + u * (-15.0 + 6.0 * u)),
        30.0 * u * u * (1.0 - u) ** 2,
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    )


@dataclass(frozen=True, slots=True)
class Chirp:
    """``x_d = x0 + A w(s) sin φ(s)``, ``s = t − t0``, ``φ = 2π (f0 s + (f1 − f0) s² / 2T)``
    (a linear sweep f0 → f1 over T), ``w`` fading in over ``ramp`` and out over the last
    ``ramp``; exact v_d and a_d; x0 held outside [t0, t0 + T]."""

    x0: float
    amplitude: float
    f0: float
    f1: float
    t0: float
    duration: float
    ramp: float

    def sample(self, t: float) -> Ref:
        s = t - self.t0
        T = self.duration
        if not 0.0 < s < T:
            return Ref(self.x0, 0.0, 0.0)  # type: ignore[arg-type]
        k = (self.f1 - self.f0) / T
        phi = TWO_PI * (self.f0 * s + 0.5 * k * s * s)
        dphi = TWO_PI * (self.f0 + k * s)
        ddphi = TWO_PI * k
        w, dw, ddw = 1.0, 0.0, 0.0
        if self.ramp > 0.0:
            if s < self.ramp:
                w, dw, ddw = _fade(s / self.ramp)
            elif s > T - self.ramp:
                w, dw, ddw = _fade((T - s) / self.ramp)
                dw = -dw
            dw /= self.ramp
            ddw /= self.ramp * self.ramp
        sn, cs = math.sin(phi), math.cos(phi)
        a = self.amplitude
        x = self.x0 + a * w * sn
        v = a * (dw * sn + w * dphi * cs)
        acc = a * (ddw * sn + 2.0 * dw * dphi * cs + w * (ddphi * cs - dphi * dphi * sn))
        return Ref(x, v, acc)  # type: ignore[arg-type]


# ---- one trial ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Trial:
    """One identification trial of one DOF: what to apply when, and when to stop.

    ``x0`` [m | rad]: the DOF's position when it started (the envelope's centre); ``offset``
    [N | N m]: added to a thrust profile's thrust.
    """

    dof: str
    name: str
    profile: ThrustProfile | ChirpProfile
    t0: float
    x0: float
    offset: float
    max_excursion: float
    max_speed: float
    reference: Chirp | None = None  # the chirp a closed-loop trial tracks

    @property
    def index(self) -> int:
        return DOFS.index(self.dof)

    @property
    def open_loop(self) -> bool:
        return isinstance(self.profile, ThrustProfile)

    @property
    def end_t(self) -> float:
        return self.t0 + self.profile.duration_s

    def over(self, now: float) -> bool:
        return now >= self.end_t

    def thrust(self, now: float) -> float:
        """The open-loop thrust at ``now`` [N | N m] (offset included)."""
        assert isinstance(self.profile, ThrustProfile)
        return self.offset + thrust_at(self.profile, now - self.t0)

    def envelope_problem(self, x: float, v: float) -> str | None:
        """Why the DOF at position ``x`` and body velocity ``v`` must stop now, or None.
        A non-finite state is outside every envelope."""
        dx = wrap_angle(x - self.x0) if self.dof == "x4" else x - self.x0
        ux, uv = ("rad", "rad/s") if self.dof == "x4" else ("m", "m/s")
        if not abs(dx) <= self.max_excursion:
            return f"{self.dof} {abs(dx):.3g} {ux} from the start > {self.max_excursion:g} {ux}"
        if not abs(v) <= self.max_speed:
            return f"{self.dof} speed {abs(v):.3g} {uv} > {self.max_speed:g} {uv}"
        return None

    def describe(self) -> dict[str, Any]:
        """The trial for status replies (times on the daemon's clock [s])."""
        return {
            "dof": self.dof,
            "profile": self.name,
            "kind": self.profile.kind,
            "started_t": self.t0,
            "ends_t": self.end_t,
            "x0": self.x0,
        }


def plan_trial(cfg: RovdConfig, dof: str, name: str, x0: float, x_ref: float, now: float) -> Trial:
    """The trial of profile ``name`` on ``dof``, starting ``now`` with the DOF at ``x0`` and
    its reference at ``x_ref`` (a chirp runs about the reference, so it starts bumpless).

    Raises:
        ValueError: no such profile, one not meant for ``dof``, or a thrust profile asking for
            more than the thrusters can give the DOF; the message says which.
    """
    profiles = cfg.identify.profiles
    profile = profiles.get(name)
    if profile is None:
        known = ", ".join(sorted(profiles)) or "none configured ([identify.profiles.NAME])"
        raise ValueError(f"no identification profile {name!r}; profiles: {known}")
    if profile.dofs is not None and dof not in profile.dofs:
        raise ValueError(f"profile {name!r} is for {', '.join(profile.dofs)}, not {dof}")
    i = DOFS.index(dof)
    offset = 0.0
    reference = None
    if isinstance(profile, ThrustProfile):
        offset = cfg.vehicle.model[dof].b if profile.offset is None else profile.offset  # type: ignore[index]
        peak = abs(offset) + peak_thrust(profile)
        cap = cfg.thrust_capability(dof)
        if peak > cap:
            raise ValueError(
                f"profile {name!r} asks {dof} for up to {peak:.4g} (offset + amplitude); "
                f"the thrusters give it at most {cap:.4g}"
            )
    else:
        ex, sp = cfg.identify.max_excursion[i], cfg.identify.max_speed[i]
        speed = TWO_PI * max(profile.f0, profile.f1) * profile.amplitude
        if profile.amplitude >= ex or speed >= sp:
            raise ValueError(
                f"profile {name!r} (amplitude {profile.amplitude:g}, peak speed {speed:.3g}) "
                f"would leave {dof}'s envelope (identify.max_excursion {ex:g}, "
                f"max_speed {sp:g})"
            )
        reference = Chirp(
            x_ref, profile.amplitude, profile.f0, profile.f1, now, profile.duration_s, profile.ramp
        )
    return Trial(
        dof,
        name,
        profile,
        now,
        x0,
        float(offset),
        cfg.identify.max_excursion[i],
        cfg.identify.max_speed[i],
        reference,
    )
