"""One experiment run as data (``Case``) and the laws the experiments compare."""

from __future__ import annotations

from dataclasses import dataclass

CONTROLLERS = ("PD", "EL", "NL", "AEL", "ANL", "EANL")
ADAPTIVE = ("AEL", "ANL", "EANL")


@dataclass(frozen=True)
class Case:
    """One run: ``controller`` on ``dof`` following ``amplitude cos(omega t)``; every other DOF
    holds station under the vehicle config's own controller.

    model: the controller's [m, d_q, d_l, b] for ``dof`` when it differs from Table III (the
    bench's truth stays Table III); label: the case's name in tables and charts; freeze,
    project, bumpless: rovd's safeguards on ``dof`` (adaptation frozen on saturation, estimates
    projected onto their physical ranges, bumpless enable), all on unless a case measures one;
    adapt_hold_s: the freeze's hold after a saturated tick (none: the config's, 2 m/kd);
    bench: the bench config the case runs on (none: the command's; the second vehicle's cases
    name theirs, ``config/hil-bluerov2-heavy.toml``); scenario: not a sinusoid but one of the
    second vehicle's station-keeping runs (``second_vehicle.SCENARIOS``, every DOF holding);
    probe_region: the gains may lie outside the DOF's stability region
    (``control.dof.<dof>.gain_region = "warn"``): §V-D probes the edge on purpose (the paper's
    EL went unstable at sets C and D), and the bench's ``StabilityWatch`` stops a diverging run.
    """

    experiment: str
    case: str
    controller: str
    dof: str
    amplitude: float
    omega: float
    kp: float
    kd: float
    gamma: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    eps: float = 0.0
    model: tuple[float, float, float, float] | None = None
    label: str = ""
    freeze: bool = True
    adapt_hold_s: float | None = None
    project: bool = True
    bumpless: bool = True
    probe_region: bool = False
    bench: str | None = None
    scenario: str | None = None

    @property
    def key(self) -> str:
        """A file-name-safe id, unique within an experiment."""
        return f"{self.case}_{self.label or self.controller}_{self.dof}".replace(" ", "-")
