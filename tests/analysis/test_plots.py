"""Figures fit for a paper: units on every axis, legends outside the axes, readable ticks; for
``rovd sim --out`` and ``rovd report`` alike."""

from __future__ import annotations

import numpy as np
import pytest

from rovd.analysis import plots
from rovd.cli import main
from tests.analysis.test_report import write_run


@pytest.fixture
def seen(monkeypatch):
    """Every figure saved: name -> its axes; nothing rendered at 300 dpi."""
    figs: dict[str, list] = {}

    def save(fig, path):
        figs[path.stem] = (list(fig.axes), list(fig.legends))
        return [path]

    monkeypatch.setattr(plots, "save", save)
    return figs


def _check(figs: dict) -> None:
    assert figs
    for name, (axes, legends) in figs.items():
        for ax in axes:
            assert ax.get_legend() is None, (name, "legend inside an axis, over the data")
            label = ax.get_ylabel()
            assert "[" in label and label.rstrip().endswith("]"), (name, label)
            if ax.get_xlabel():
                categorical = ax.get_xlabel() == "controller"  # the bar chart's names
                assert categorical or ax.get_xlabel().endswith("[s]"), (name, ax.get_xlabel())
        bottom = [ax for ax in axes if ax.get_xlabel()]
        assert bottom, (name, "no x label")
        for lg in legends:  # figure legends sit below the axes (constrained layout)
            assert lg._loc in (8, "lower center") or "lower" in str(lg._loc), name


def test_sim_figures_have_units_and_outside_legends(seen, tmp_path):
    argv = ["sim", "--dof", "x1,x4", "--controller", "PD,ANL", "--duration", "10"]
    assert main([*argv, "--out", str(tmp_path), "--quiet"]) == 0
    assert {"tracking_x1_PD", "estimates_x4_ANL", "errors_x4"} <= set(seen)
    _check(seen)
    axes, _ = seen["estimates_x4_ANL"]
    assert "kg m$^2$" in axes[0].get_ylabel() and "[rad/s]" in axes[4].get_ylabel()


def test_report_figures_have_units_and_outside_legends(seen, cfg, tmp_path):
    path = tmp_path / "run.csv"
    write_run(cfg, path, seconds=10.0, before=20)
    assert main(["report", str(path), "--out", str(tmp_path / "f"), "--quiet"]) == 0
    assert {"tracking_x1", "estimates_x3", "errors", "tau", "currents"} <= set(seen)
    _check(seen)


def test_a_value_that_only_wobbles_in_its_last_bits_gets_readable_ticks(tmp_path):
    # A held reference logged through float arithmetic: 0.002 ± 1e-15. Without a floor on the
    # span the ticks read 0.002000000000002, 0.0019999999999998.
    fig, ax = plots.figure(1, 1, (4.0, 3.0))
    t = np.linspace(0, 1, 50)
    ax.plot(t, 0.002 + 1e-15 * np.sin(40 * t))
    assert ax.get_ylim()[1] - ax.get_ylim()[0] < 1e-13
    plots.save(fig, tmp_path / "held.png")  # every figure goes through save
    lo, hi = ax.get_ylim()
    assert hi - lo == pytest.approx(0.0002) and lo < 0.002 < hi
    fig, ax = plots.figure(1, 1, (4.0, 3.0))
    ax.set_ylim(-1.0, 2.0)  # a real span is left alone
    plots.readable_limits(ax)
    assert ax.get_ylim() == (-1.0, 2.0)
    plots.plt.close(fig)
