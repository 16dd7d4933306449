"""Run log round trip: the daemon's row format -> RunLog -> ``rovd report``."""

from __future__ import annotations

import inspect
import json
import types

import numpy as np
import pytest

from rovd.analysis.report import norms, read_log
from rovd.cli import main
from rovd.runtime.clock import Tick
from rovd.runtime.daemon import Daemon
from rovd.runtime.runlog import RunLog

from .conftest import FakeDaemon, FakeState

DX, DV = 0.01, 0.002  # the offsets the fake vehicle keeps from its reference


def log_row(fake, res, state, tick) -> None:
    """``Daemon._log_row`` (the real row format), with 0 for any timing argument it takes."""
    params = list(inspect.signature(Daemon._log_row).parameters)[4:]  # after self, res, state, tick
    Daemon._log_row(fake, res, state, tick, *([0.0] * len(params)))


def write_run(cfg, path, seconds: float = 40.0, rate: float = 50.0) -> None:
    """x1 and x3 enabled (heading 0, so body = world); the 'vehicle' sits DX behind its
    reference and DV slower."""
    d = FakeDaemon(cfg)
    st = FakeState()
    log = RunLog(path, d.core.allocator.n, flush_interval_s=0.5)
    fake = types.SimpleNamespace(runlog=log, period=1 / rate)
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
    pngs = sorted(p.name for p in out_dir.glob("*.png"))
    assert pngs == [
        "currents.png",
        "errors.png",
        "estimates_x1.png",
        "estimates_x3.png",
        "tau.png",
        "tracking_x1.png",
        "tracking_x3.png",
    ]
    assert all((out_dir / p).stat().st_size > 5000 for p in pngs)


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
