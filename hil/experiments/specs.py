"""The experiments of the paper's §V as data: one ``Case`` per (case, controller, DOF) run.

Every number below is the paper's (Smallwood & Whitcomb 2004), cited by table or figure; the
vehicle's own defaults (``config/jhurov.toml``) already hold Tables III, VI and VII, and are
repeated here only where an experiment sets them apart, so a case reads on its own.
"""

from __future__ import annotations

from dataclasses import replace

from .case import ADAPTIVE, CONTROLLERS, Case

__all__ = ["ADAPTIVE", "CONTROLLERS", "EXPERIMENTS", "Case", "cases"]

# Table VI: trajectory (amplitude [m | rad], omega [rad/s]) and PD gains (kp, kd) per DOF.
TABLE_VI = {
    "x1": (0.5, 0.3925, 500.0, 200.0),
    "x2": (0.25, 0.3925, 500.0, 200.0),
    "x3": (0.2, 0.524, 600.0, 800.0),
    "x4": (0.7853981633974483, 0.3925, 250.0, 100.0),  # 45 degrees
}
# Table VII: diag(Γ) = [γ_m, γ_dQ, γ_dL, γ_b] per DOF, the same for AEL, ANL and εANL.
TABLE_VII = {
    "x1": (5000.0, 1.0e5, 0.0, 0.01),
    "x2": (5000.0, 1.0e5, 0.0, 0.01),
    "x3": (5.0e4, 5.0e6, 0.0, 1.0),
    "x4": (500.0, 5.0e4, 0.0, 1.0),
}
EPS = 1.0  # ε of eq. (32) for εANL: Table XII prints ε = 1

# Table III, physical form: [m, d_q, d_l, b] per DOF (the bench's truth in every experiment).
TABLE_III = {
    "x1": (266.3, 1173.4, 0.0, -1.96),
    "x2": (424.6, 2120.9, 0.0, 1.73),
    "x3": (1603.3, 1766.84, 0.0, -31.01),
    "x4": (98.04, 187.1, 0.0, 0.1197),
}
TABLE_X_BAD_X4 = (200.0, 100.0, 0.0, 0.0)  # Table X: NL (Bad)
# Table XI: gain sets on x1 at a constant ζ = kd / (2 sqrt(m kp)).
TABLE_XI = {"A": (250.0, 141.4), "B": (500.0, 200.0), "C": (1000.0, 282.8), "D": (2000.0, 400.0)}
# Table XII: data sets on x3 (controller, Γ, ε).
TABLE_XII = {
    "A": ("ANL", (5.0e4, 5.0e6, 0.0, 1.0), 0.0),
    "B": ("ANL", (5.0e4, 5.0e5, 0.0, 50.0), 0.0),
    "C": ("EANL", (5.0e4, 5.0e6, 0.0, 1.0), 1.0),
    "D": ("EANL", (5.0e4, 5.0e5, 0.0, 50.0), 1.0),
}
# Trajectory B of §V-B: 0.25 m at 0.785 rad/s. Table VIII prints 0.3925 rad/s and 16 s, but the
# captions of Figs. 18 and 19 and the text of §V-B give 1/8 Hz = 0.785 rad/s; we follow those.
TRAJ_B = (0.25, 0.785)
TABLE_IX_X1 = (5000.0, 1.0e5, 0.0, 10.0)  # εANL on trajectory B: only γ_b differs


def _table_vi(experiment: str, case: str, dof: str, ctl: str, **kw) -> Case:
    a, w, kp, kd = TABLE_VI[dof]
    gamma = TABLE_VII[dof] if ctl in ADAPTIVE else (0.0, 0.0, 0.0, 0.0)
    eps = EPS if ctl == "EANL" else 0.0
    args = {"amplitude": a, "omega": w, "kp": kp, "kd": kd, "gamma": gamma, "eps": eps, **kw}
    return Case(experiment, case, ctl, dof, **args)


def comparative() -> list[Case]:
    """§V-A, Figs. 14-17: the six controllers on each of x1-x4 (Tables VI, VII)."""
    return [_table_vi("comparative", d, d, c) for d in TABLE_VI for c in CONTROLLERS]


def trajectories() -> list[Case]:
    """§V-B: the six on trajectory B in x1 (Fig. 18; εANL with Table IX's γ_b), and ANL on
    trajectories A and B for the estimates' convergence (Fig. 19)."""
    a, w = TRAJ_B
    out = []
    for c in CONTROLLERS:
        kw = {"amplitude": a, "omega": w}
        if c == "EANL":
            kw["gamma"] = TABLE_IX_X1
        out.append(_table_vi("trajectories", "B", "x1", c, **kw))
    out.append(_table_vi("trajectories", "A", "x1", "ANL"))
    return out


def bad_model() -> list[Case]:
    """§V-C, Table X: x4 at kp 250, kd 100, 0.436 rad at 0.785 rad/s; PD, EL, NL with Table III,
    NL with the inaccurate parameters (the truth stays Table III)."""
    base = {"amplitude": 0.436, "omega": 0.785, "kp": 250.0, "kd": 100.0}
    out = [Case("bad-model", "good", c, "x4", **base, label=c) for c in ("PD", "EL", "NL")]
    out.append(Case("bad-model", "bad", "NL", "x4", **base, model=TABLE_X_BAD_X4, label="NL-bad"))
    return out


def gains() -> list[Case]:
    """§V-D, Table XI, Fig. 20: gain sets A-D on x1 with PD, EL, NL; 0.25 m at 0.785 rad/s."""
    a, w = TRAJ_B
    return [
        Case("gains", s, c, "x1", a, w, kp, kd, probe_region=True)
        for s, (kp, kd) in TABLE_XI.items()
        for c in ("PD", "EL", "NL")
    ]


def adaptation() -> list[Case]:
    """§V-E, Table XII, Fig. 21: the four data sets on x3, kp 600, kd 800, 0.2 m at 0.524 rad/s."""
    return [
        Case("adaptation", s, c, "x3", 0.2, 0.524, 600.0, 800.0, gamma=g, eps=e)
        for s, (c, g, e) in TABLE_XII.items()
    ]


def saturation() -> list[Case]:
    """§V-F, Fig. 22: x3, 0.5 m at 0.785 rad/s, kp 600, kd 800, Γ = diag(5e4, 5e6, 0, 1), the
    thrusters' own current limits; PD, EL, NL, AEL, ANL (εANL was not run)."""
    g = (5.0e4, 5.0e6, 0.0, 1.0)
    return [
        Case(
            "saturation",
            "x3-sat",
            c,
            "x3",
            0.5,
            0.785,
            600.0,
            800.0,
            gamma=g if c in ADAPTIVE else (0.0, 0.0, 0.0, 0.0),
        )
        for c in ("PD", "EL", "NL", "AEL", "ANL")
    ]


def safeguards() -> list[Case]:
    """Beyond the paper: rovd's safeguards on and off, one at a time, on the paper's own cases.

    - ``x3-sat`` (Fig. 22's saturation case, AEL and ANL): adaptation frozen on saturation
      (``freeze``) and the projection of the estimates (``project``) on, each off, both off,
      and the freeze without its hold (the saturated tick's update taken back, no more);
    - ``x2``, ``x4`` (Table VI, ANL, where the projection holds d_Q at 0): projection off;
    - ``enable-x1``, ``-x3``, ``-x4`` (Table VI, from rest): the bumpless enable (the reference
      starts at the vehicle and approaches the sinusoid) against an enable straight onto the
      sinusoid, a step of its amplitude.
    """
    sat = {c.controller: c for c in saturation()}
    out: list[Case] = []
    for c in ("AEL", "ANL"):
        base = sat[c]
        out.append(replace(base, experiment="safeguards", label=c))
        for label, kw in (
            ("freeze off", {"freeze": False}),
            ("hold off", {"adapt_hold_s": 0.0}),
            ("projection off", {"project": False}),
            ("both off", {"freeze": False, "project": False}),
        ):
            out.append(replace(base, experiment="safeguards", label=f"{c} {label}", **kw))
    for d in ("x2", "x4"):
        base = _table_vi("safeguards", d, d, "ANL", label="ANL")
        out += [base, replace(base, project=False, label="ANL projection off")]
    for d, ctls in (("x1", ("PD", "NL")), ("x3", ("NL",)), ("x4", ("NL",))):
        for c in ctls:
            base = _table_vi("safeguards", f"enable-{d}", d, c, label=c)
            out += [base, replace(base, bumpless=False, label=f"{c} step")]
    return out


def second_vehicle() -> list[Case]:
    """The BlueROV2 Heavy on its own bench (``second_vehicle``): the six laws on x1-x4, station
    keeping, a USBL outlier burst and a bottom-lock loss."""
    from .second_vehicle import cases as second_vehicle_cases

    return second_vehicle_cases()


# Default tracked seconds per experiment: whole periods of the reference where the paper's
# figures show steady tracking, longer where they show the estimates converging.
EXPERIMENTS = {
    "comparative": (comparative, 48.0),
    "trajectories": (trajectories, 96.0),
    "bad-model": (bad_model, 48.0),
    "gains": (gains, 48.0),
    "adaptation": (adaptation, 96.0),
    "saturation": (saturation, 48.0),
    "safeguards": (safeguards, 48.0),
    "second-vehicle": (second_vehicle, 48.0),
}


def cases(name: str) -> list[Case]:
    """The cases of experiment ``name`` (``all``: every experiment on the JHUROV, in the
    paper's order; the second vehicle's is its own).

    Raises:
        KeyError: an unknown name.
    """
    if name == "all":
        return [c for k, (f, _) in EXPERIMENTS.items() if k != "second-vehicle" for c in f()]
    if name not in EXPERIMENTS:
        raise KeyError(name)
    return EXPERIMENTS[name][0]()
