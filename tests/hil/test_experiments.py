"""``rov-hil experiment``: every experiment of §V end to end in a shortened form, its --json."""

import json

import numpy as np
import pytest
from rovd.hil.cli import main as hil_main
from rovd.hil.experiments import specs
from rovd.hil.experiments.runner import bench_for, load, run_case, vehicle_for
from rovd.hil.plant import plant_from_config

from rovd.control.model import PlantParams

SCHEMA = {
    "experiment": str,
    "case": str,
    "controller": str,
    "dof": str,
    "stable": bool,
    "seconds": float,
}
NORMS = ("x_err", "v_err", "x_err_truth", "v_err_truth")


def test_all_experiments_short(tmp_path, capsys):
    code = hil_main(
        [
            "experiment",
            "all",
            "--duration",
            "1",
            "--json",
            "--out",
            str(tmp_path),
            "--jobs",
            "2",
            "--no-charts",
        ]
    )
    assert code == 0
    rows = json.loads(capsys.readouterr().out)
    assert json.loads((tmp_path / "results.json").read_text()) == rows
    want = {c.experiment for c in specs.cases("all")}
    # every experiment but the second vehicle's, which runs on its own bench (second-vehicle)
    assert {r["experiment"] for r in rows} == want == set(specs.EXPERIMENTS) - {"second-vehicle"}
    assert len(rows) == len(specs.cases("all"))
    for r in rows:
        for k, t in SCHEMA.items():
            assert isinstance(r[k], t), (k, r)
        assert r["controller"] in specs.CONTROLLERS
        if r["stable"]:
            assert r["seconds"] == pytest.approx(1.0)
            for k in NORMS:
                assert isinstance(r[k], float) and np.isfinite(r[k]) and r[k] >= 0, (k, r)
        else:  # never averaged in
            assert all(r[k] is None for k in NORMS) and r["reason"]
    for e in want:  # a time series per run
        assert len(list((tmp_path / e).glob("*.csv"))) == len(specs.cases(e)), e
    # The comparative set is the paper's: six laws on each of x1-x4.
    comp = [(r["controller"], r["dof"]) for r in rows if r["experiment"] == "comparative"]
    assert sorted(comp) == sorted((c, d) for c in specs.CONTROLLERS for d in specs.TABLE_VI)


def test_bad_model_moves_the_controller_not_the_truth():
    bench, base = load("config/hil.toml")
    bad = next(c for c in specs.bad_model() if c.model is not None)
    vehicle = vehicle_for(bad, base)
    assert vehicle.vehicle.model["x4"].psi == specs.TABLE_X_BAD_X4
    plant = plant_from_config(bench_for(bench, base, None), vehicle)
    truth = PlantParams.from_rows([specs.TABLE_III[d] for d in ("x1", "x2", "x3", "x4")])
    for k in ("alpha", "beta", "mu", "nu"):
        np.testing.assert_allclose(getattr(plant.lp, k), getattr(truth.lumped(), k))


def test_unstable_run_is_stopped_at_zero_current_and_not_averaged():
    # kd far beyond what a 100 Hz loop can apply to 266 kg (kd dt / m = 3.8 > 2): it cannot
    # be stable, whatever stops it (the daemon's envelope or the bench's watch). Outside the
    # stability region on purpose: the config accepts it only as a probe (gain_region "warn").
    case = specs.Case(
        "test", "wild", "PD", "x1", 0.25, 0.785, kp=5.0e4, kd=1.0e5, probe_region=True
    )
    o = run_case(case, duration=30.0)
    r = o.row
    assert r["stable"] is False and r["reason"]
    assert r["stopped_at_zero_current"] is True
    assert all(r[k] is None for k in NORMS)
    assert r["seconds"] < 30.0


def test_charts_of_one_experiment(tmp_path, capsys):
    assert hil_main(["experiment", "bad-model", "--duration", "1", "--out", str(tmp_path)]) == 0
    assert "NL-bad" in capsys.readouterr().out  # the table
    pngs = sorted(p.name for p in (tmp_path / "bad-model").glob("*.png"))
    assert pngs == ["table10_x4.png", "table10_x4_errors.png"]
