"""bench/sensitivity.py: one bench parameter at a time, in a shortened form, and its JSON."""

import json

import pytest
from rovd.hil.config import load_hil_config
from rovd.hil.experiments import specs

from bench import sensitivity


def test_every_perturbation_names_a_real_bench_parameter_and_changes_it():
    bench, _ = load_hil_config("config/hil.toml")
    for p in sensitivity.PERTURBATIONS:
        base = sensitivity._get(bench, p.path)
        assert isinstance(base, int | float), p
        assert p.setting(base) != base, f"{p.name} leaves {p.path} at {base}"
        merged, _ = load_hil_config("config/hil.toml", sensitivity._nest(p.path, p.setting(base)))
        assert sensitivity._get(merged, p.path) == p.setting(base)  # validated by the model
    assert len({p.name for p in sensitivity.PERTURBATIONS}) == len(sensitivity.PERTURBATIONS)


def test_sensitivity_short(tmp_path, capsys):
    argv = ["--experiment", "bad-model", "--duration", "1", "--jobs", "2", "--json"]
    argv += ["--only", "thrust lag 0.3 s,noise seed", "--out", str(tmp_path)]
    assert sensitivity.main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    assert res == json.loads((tmp_path / "sensitivity.json").read_text())
    n = len(specs.bad_model())
    assert len(res["baseline"]) == n and len(res["changes"]) == 2 * n
    assert [s["perturbation"] for s in res["settings"]] == [
        "baseline",
        "thrust lag 0.3 s",
        "noise seed",
    ]
    base = {r["label"]: r for r in res["baseline"]}
    for c in res["changes"]:
        assert set(c) >= {"perturbation", "case", "controller", "dof", "x_err_change"}
        b = base[c["controller"]]
        if c["stable"] and b["stable"]:
            assert c["x_err_change"] == pytest.approx(c["x_err"] / b["x_err"] - 1)
    lag = [c for c in res["changes"] if c["perturbation"] == "thrust lag 0.3 s"]
    assert any(abs(c["x_err_change"]) > 0.01 for c in lag if c["stable"])  # it does something
    table = (tmp_path / "sensitivity.md").read_text()
    assert "| thrust lag 0.3 s | actuators.lag_s: 0 → 0.3 (set) |" in table


def test_unknown_perturbation_is_refused(capsys):
    with pytest.raises(SystemExit):
        sensitivity.main(["--only", "no such thing"])
    assert "unknown perturbation" in capsys.readouterr().err
