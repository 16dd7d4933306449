"""Charts in the style of the paper's Figs. 13-22 (matplotlib, 300 dpi PNG).

Bar charts: X_err on top, V_err below, one bar pair per run: solid against the daemon's logged
estimate (the paper's norm), hatched against the bench's truth. A run that went unstable has
no bar, only the word "unstable" where its bar would be (Fig. 20 leaves a gap). Time series:
the true tracking error of each run, and the adaptive estimates where the paper plots them
(Figs. 19 and 21).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .runner import SERIES, Outcome

DPI = 300
PSI_NAMES = (r"$\hat m$", r"$\hat d_Q$", r"$\hat d_L$", r"$\hat b$")


def _bars(ax_x, ax_v, rows: list[dict], labels: list[str]) -> None:
    n = np.arange(len(rows))
    for ax, key, what in ((ax_x, "x_err", "X_err"), (ax_v, "v_err", "V_err")):
        est = [r[key] if r[key] is not None else 0.0 for r in rows]
        tru = [r[key + "_truth"] if r[key + "_truth"] is not None else 0.0 for r in rows]
        ax.bar(n - 0.2, est, 0.4, color="0.35", label="vs logged estimate (paper)")
        ax.bar(n + 0.2, tru, 0.4, color="white", edgecolor="0.2", hatch="//", label="vs truth")
        top = max([*est, *tru, 1e-9])
        for k, r in enumerate(rows):
            if not r["stable"]:
                ax.text(k, top * 0.05, "unstable", rotation=90, ha="center", color="red")
        units = rows[0]["units"][0 if key == "x_err" else 1]
        ax.set_ylabel(f"{what} [{units}]")
        ax.set_xticks(n, labels)
        ax.grid(axis="y", alpha=0.3)
    ax_x.legend(fontsize=7)


def bar_chart(rows: list[dict], labels: list[str], title: str, path: Path) -> None:
    fig, (ax_x, ax_v) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    _bars(ax_x, ax_v, rows, labels)
    ax_x.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _series(o: Outcome) -> dict[str, np.ndarray]:
    return {n: o.series[:, k] for k, n in enumerate(SERIES)}


def error_series(outs: list[Outcome], title: str, path: Path) -> None:
    """True position error x_d - x_p over time, one trace per run (Fig. 13's lower row)."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for o in outs:
        s = _series(o)
        on = s["tracking"] > 0
        if not on.any():
            continue
        dx = s["x_d"][on] - s["x_true"][on]
        if o.row["dof"] == "x4":
            dx = (dx + np.pi) % (2 * np.pi) - np.pi
        ax.plot(
            s["t"][on],
            dx,
            lw=0.7,
            label=o.row["label"] + ("" if o.row["stable"] else " (unstable)"),
        )
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"x_d - x_p (truth) [{outs[0].row['units'][0]}]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def estimates(outs: list[Outcome], names: list[str], title: str, path: Path) -> None:
    """Adaptive estimates over time, one column per run (Figs. 19 and 21)."""
    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    truth = outs[0].row["controller_model"]
    for o, name in zip(outs, names, strict=True):
        s = _series(o)
        for k, ax in enumerate(axes):
            ax.plot(s["t"], s[SERIES[SERIES.index("psi_m") + k]], lw=0.8, label=name)
    for k, ax in enumerate(axes):
        ax.axhline(truth[k], color="k", ls=":", lw=0.8, label="Table III")
        ax.set_ylabel(PSI_NAMES[k])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title(title, fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def write_charts(outcomes: list[Outcome], out: Path) -> list[Path]:
    """Every chart the outcomes allow, into ``out/<experiment>/``; returns the paths."""
    by: dict[str, list[Outcome]] = defaultdict(list)
    for o in outcomes:
        by[o.row["experiment"]].append(o)
    made: list[Path] = []

    def bars(outs: list[Outcome], labels: list[str], title: str, name: str) -> None:
        p = out / outs[0].row["experiment"] / name
        p.parent.mkdir(parents=True, exist_ok=True)
        bar_chart([o.row for o in outs], labels, title, p)
        made.append(p)

    def errors(outs: list[Outcome], title: str, name: str) -> None:
        p = out / outs[0].row["experiment"] / name
        error_series(outs, title, p)
        made.append(p)

    for dof in ("x1", "x2", "x3", "x4"):
        outs = [o for o in by["comparative"] if o.row["dof"] == dof]
        if outs:
            fig = 14 + int(dof[1]) - 1
            r = outs[0].row
            t = (
                f"Fig. {fig}: {dof}, {r['amplitude']:g} cos({r['omega']:g} t), "
                f"kp {r['kp']:g}, kd {r['kd']:g}"
            )
            bars(outs, [o.row["label"] for o in outs], t, f"fig{fig}_{dof}.png")
            errors(outs, t, f"fig{fig}_{dof}_errors.png")
    if by["trajectories"]:
        outs = [o for o in by["trajectories"] if o.row["case"] == "B"]
        if outs:
            t = "Fig. 18: x1, 0.25 cos(0.785 t), kp 500, kd 200"
            bars(outs, [o.row["label"] for o in outs], t, "fig18_x1_B.png")
            errors(outs, t, "fig18_x1_B_errors.png")
        anl = [o for o in by["trajectories"] if o.row["controller"] == "ANL"]
        if anl:
            p = out / "trajectories" / "fig19_anl_estimates.png"
            estimates(anl, [f"trajectory {o.row['case']}" for o in anl], "Fig. 19: ANL, x1", p)
            made.append(p)
    if by["bad-model"]:
        outs = by["bad-model"]
        t = "Table X: x4, 0.436 cos(0.785 t), kp 250, kd 100"
        bars(outs, [o.row["label"] for o in outs], t, "table10_x4.png")
        errors(outs, t, "table10_x4_errors.png")
    if by["gains"]:
        outs = by["gains"]
        ctls = list(dict.fromkeys(o.row["controller"] for o in outs))
        fig, axes = plt.subplots(2, len(ctls), figsize=(3 * len(ctls), 5), sharey="row")
        axes = np.atleast_2d(axes).reshape(2, len(ctls))
        for j, c in enumerate(ctls):
            sub = [o for o in outs if o.row["controller"] == c]
            _bars(axes[0, j], axes[1, j], [o.row for o in sub], [o.row["case"] for o in sub])
            axes[0, j].set_title(c, fontsize=9)
        fig.suptitle("Fig. 20: x1, 0.25 cos(0.785 t), gain sets of Table XI", fontsize=9)
        fig.tight_layout()
        p = out / "gains" / "fig20_gain_sets.png"
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=DPI)
        plt.close(fig)
        made.append(p)
        errors(outs, "Fig. 20 runs: true x1 error", "fig20_errors.png")
    if by["adaptation"]:
        outs = by["adaptation"]
        labels = [f"{o.row['case']} {o.row['label']}" for o in outs]
        t = "Table XII: x3, 0.2 cos(0.524 t), kp 600, kd 800"
        bars(outs, labels, t, "table12_x3.png")
        p = out / "adaptation" / "fig21_estimates.png"
        estimates(outs, labels, "Fig. 21: adaptive estimates, data sets of Table XII", p)
        made.append(p)
    if by["saturation"]:
        outs = by["saturation"]
        t = "Fig. 22: x3, 0.5 cos(0.785 t), kp 600, kd 800, thruster current limits"
        bars(outs, [o.row["label"] for o in outs], t, "fig22_x3_saturation.png")
        errors(outs, t, "fig22_x3_errors.png")
    if by["safeguards"]:
        outs = by["safeguards"]
        for case, name, title in (
            ("x3-sat", "safeguards_x3_saturation.png", "Safeguards on Fig. 22's case (x3)"),
            ("x2", "safeguards_x2_projection.png", "Projection, ANL on x2 (Table VI)"),
            ("x4", "safeguards_x4_projection.png", "Projection, ANL on x4 (Table VI)"),
        ):
            sub = [o for o in outs if o.row["case"] == case]
            if sub:
                bars(sub, [_short(o.row["label"]) for o in sub], title, name)
        enable = [o for o in outs if o.row["case"].startswith("enable-")]
        if enable:
            p = out / "safeguards" / "safeguards_enable_tau.png"
            enable_chart(enable, p)
            made.append(p)
    return made


def _short(label: str) -> str:
    """A safeguard run's label short enough for a bar: "ANL freeze off" -> "ANL\n-freeze"."""
    name, _, rest = label.partition(" ")
    rest = {
        "freeze off": "-freeze",
        "hold off": "-hold",
        "projection off": "-proj.",
        "both off": "-both",
    }.get(rest, rest)
    return f"{name}\n{rest}" if rest else name


def enable_chart(outs: list[Outcome], path: Path) -> None:
    """The tracked DOF's commanded force over the first seconds after the enable, bumpless
    against a step onto the sinusoid; one panel per enable case."""
    cases = list(dict.fromkeys(o.row["case"] for o in outs))
    fig, axes = plt.subplots(len(cases), 1, figsize=(7, 2.4 * len(cases)), squeeze=False)
    for ax, case in zip(axes[:, 0], cases, strict=True):
        for o in (o for o in outs if o.row["case"] == case):
            s = _series(o)
            on = np.flatnonzero(s["tau"] != 0.0)
            if not on.size:
                continue
            t0 = s["t"][on[0]]
            keep = (s["t"] >= t0 - 0.5) & (s["t"] <= t0 + 20.0)
            ax.plot(s["t"][keep] - t0, s["tau"][keep], lw=0.8, label=o.row["label"])
        unit = "N m" if case.endswith("x4") else "N"
        ax.set_ylabel(f"τ [{unit}]")
        ax.set_title(f"{case}: commanded force after the enable", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t after the enable [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
