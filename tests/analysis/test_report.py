"""Run log round trip: the daemon's row format -> RunLog -> ``rovd report``."""

from __future__ import annotations

import inspect
import json
import types

import matplotlib.pyplot as plt
import numpy as np
import pytest

from rovd.analysis.logread import read_log
from rovd.analysis.report import norms
from rovd.cli import main
from rovd.config.base import deep_merge
from rovd.estimation import Estimator
from rovd.runtime.clock import Tick
from rovd.runtime.daemon import Daemon
from rovd.runtime.runlogs import open_run_logs
from tests.ops.conftest import FakeDaemon, FakeState

DX, DV = 0.01, 0.002  # the offsets the fake vehicle keeps from its reference


def log_row(fake, res, state, tick) -> None:
    """``Daemon._log_row`` (the real row format), with 0 for any timing argument it takes."""
    params = list(inspect.signature(Daemon._log_row).parameters)[4:]  # after self, res, state, tick
    Daemon._log_row(fake, res, state, tick, *([0.0] * len(params)))


def write_run(
    cfg, path, seconds: float = 40.0, rate: float = 50.0, fmt: str = "csv", before: int = 0
) -> None:
    """x1 and x3 enabled (heading 0, so body = world); the 'vehicle' sits DX behind its
    reference and DV slower. ``before``: ticks logged before enabling, the vehicle at 2 m.
    The logs are the daemon's own (``open_run_logs``), ``fmt`` as in ``daemon.log.format``."""
    over = {"daemon": {"log": {"path": str(path), "format": fmt, "flush_interval_s": 0.5}}}
    cfg = type(cfg).model_validate(deep_merge(cfg.model_dump(), over))
    d = FakeDaemon(cfg)
    st = FakeState()
    log = open_run_logs(cfg)
    fake = types.SimpleNamespace(runlog=log, period=1 / rate, estimator=Estimator())
    for k in range(-before, 0):
        st.x[:] = [2.0, 0.0, 2.0, 0.0]
        res = d.core.step(k / rate, 1 / rate, st)
        log_row(fake, res, st, Tick(k, k / rate, k / rate, 0))
    d.core.enable(["x1", "x3"], st, 0.0)
    n = int(seconds * rate)
    for k in range(1, n + 1):
        t = k / rate
        for i in (0, 2):
            r = d.core.refs[i].sample(t)
            st.x[i], st.v[i] = float(r.x) - DX, float(r.v) - DV
        res = d.core.step(t, 1 / rate, st)
        log_row(fake, res, st, Tick(k, t, t, 0))
    log.close()


def test_report_round_trip(cfg, tmp_path, capsys):
    path = tmp_path / "run.csv"
    write_run(cfg, path)
    log = read_log([path])
    r = norms(log)
    assert set(r) == {"x1", "x3"}  # only DOFs that tracked
    for d in ("x1", "x3"):
        assert r[d]["x_err"] == pytest.approx(DX, rel=1e-3)
        assert r[d]["v_err"] == pytest.approx(DV, rel=1e-3)
    assert r["x1"]["samples"] > 1000
    out_dir = tmp_path / "report"
    assert main(["report", str(path), "--out", str(out_dir), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["dofs"]["x3"]["units"] == ["m", "m/s"]
    assert printed["loop"]["ticks"] == 2000
    figs = ["currents", "errors", "estimates_x1", "estimates_x3", "tau"]
    figs += ["tracking_x1", "tracking_x3"]
    assert sorted(p.name for p in out_dir.glob("*.png")) == [f"{f}.png" for f in figs]
    assert sorted(p.name for p in out_dir.glob("*.pdf")) == [f"{f}.pdf" for f in figs]
    for f in figs:
        png = plt.imread(out_dir / f"{f}.png")
        assert png.shape[1] >= 1500  # 300 dpi: 5 in or more across
        assert (out_dir / f"{f}.pdf").read_bytes()[:5] == b"%PDF-"


def test_report_reads_rotated_parts_and_a_cut_last_line(cfg, tmp_path, capsys):
    a, b = tmp_path / "run.csv", tmp_path / "run.1.csv"
    write_run(cfg, a, seconds=20.0)
    write_run(cfg, b, seconds=20.0)
    with open(b, "a") as f:
        f.write("12.3,active,1")  # a crash mid-row
    both = read_log([a, b])
    assert len(both["t"]) == 2000
    assert main(["report", str(a), str(b), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split()[:3] == ["DOF", "X_err", "V_err"]
    assert out.splitlines()[1].startswith("x1 ")


def test_report_refuses_what_is_not_a_run_log(tmp_path, capsys):
    p = tmp_path / "other.csv"
    p.write_text("a,b\n1,2\n")
    assert main(["report", str(p)]) == 2
    assert "not a run log" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing.csv")]) == 2


def test_x4_error_is_wrapped(cfg, tmp_path):
    log = {
        "t": np.array([0.0, 1.0]),
        "mode": np.array(["active", "active"]),
        **{f"{d}_{k}": np.zeros(2) for d in ("x1", "x2", "x3", "x4") for k in
           ("en", "trk", "x_d", "x", "dv", "sat", "tau")},
    }  # fmt: skip
    log["x4_trk"] = np.ones(2)
    log["x4_x_d"] = np.array([3.1, -3.1])
    log["x4_x"] = np.array([-3.1, 3.1])
    assert norms(log)["x4"]["x_err"] == pytest.approx(2 * np.pi - 6.2)


def test_mcap_and_csv_of_one_run_give_the_same_norms(cfg, tmp_path, capsys):
    # format "both": the daemon's two logs of the same ticks; rovd report reads either.
    path = tmp_path / "run.csv"
    write_run(cfg, path, seconds=20.0, fmt="both")
    mcap = tmp_path / "run.mcap"
    from_csv, from_mcap = read_log([path]), read_log([mcap])
    assert set(from_csv) == set(from_mcap)
    assert np.array_equal(from_csv["mode"], from_mcap["mode"])
    assert np.array_equal(from_csv["t"], from_mcap["t"])
    np.testing.assert_allclose(from_csv["t_utc"], from_mcap["t_utc"], rtol=0, atol=1e-6)
    a, b = norms(from_csv), norms(from_mcap)
    assert set(a) == set(b) == {"x1", "x3"}
    for d in a:
        for k in ("x_err", "v_err", "dx_max", "saturated", "tau_mean_abs", "samples"):
            # the CSV keeps 6 significant digits, MCAP the doubles
            assert a[d][k] == pytest.approx(b[d][k], rel=1e-5, abs=2e-5), (d, k)
    assert main(["report", str(mcap), "--no-plots", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["dofs"]["x1"]["x_err"] == pytest.approx(DX, rel=1e-3)
    assert printed["loop"]["ticks"] == 1000


def test_log_convert_csv_to_mcap_and_back_is_lossless(cfg, tmp_path, capsys):
    path = tmp_path / "run.csv"
    write_run(cfg, path, seconds=4.0)
    assert main(["log", "convert", str(path), str(tmp_path / "c.mcap")]) == 0
    assert main(["log", "convert", str(tmp_path / "c.mcap"), str(tmp_path / "back.csv")]) == 0
    assert (tmp_path / "back.csv").read_text() == path.read_text()
    assert main(["log", "convert", str(path), str(tmp_path / "x.txt")]) == 2
    assert main(["log", "convert", str(tmp_path / "nope.csv"), str(tmp_path / "y.mcap")]) == 2


def test_figures_leave_out_the_samples_before_enabling(cfg, tmp_path, monkeypatch):
    # Before enabling, x_d is logged as 0 while the vehicle sits at 2 m: a Δx of -2 m that
    # would set the scale of every error axis. The figures start at enabling.
    from rovd.analysis import plots, report

    path = tmp_path / "run.csv"
    write_run(cfg, path, seconds=10.0, before=50)
    log = read_log([path])
    off = log["x1_en"] == 0
    assert off.sum() == 50 and np.all(log["x1_x"][off] == 2.0)
    for d in ("x1", "x3"):  # what a bench log shows before enabling: no reference yet
        log[f"{d}_x_d"][log[f"{d}_en"] == 0] = 0.0
        log[f"{d}_dx"][log[f"{d}_en"] == 0] = -2.0
    seen: dict[str, list] = {}
    legends: dict[str, list[str]] = {}
    real_save = plots.save

    def spy(fig, p):
        seen[p.stem] = [(a.get_ylabel(), a.get_ylim(), a.get_xlim()) for a in fig.axes]
        legends[p.stem] = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
        return real_save(fig, p)

    monkeypatch.setattr(plots, "save", spy)
    report.write_plots(log, tmp_path / "fig", "run", ["a", "b", "c", "d", "e"])
    for label, (lo, hi), (x0, _) in seen["tracking_x1"] + seen["errors"]:
        if "Delta x" in label:
            assert lo > -0.5 and hi < 0.5, (label, lo, hi)
        assert x0 > -0.5  # time counts from enabling, nothing before it
    # The estimate is labelled as one (a log has no truth); thrusters by their names.
    assert any("estimate" in t for t in legends["tracking_x1"])
    assert legends["currents"] == ["a", "b", "c", "d", "e"]
