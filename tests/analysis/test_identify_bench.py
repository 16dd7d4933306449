"""The bench check of ``rovd identify`` on one DOF: trial log -> model -> NL as good as truth."""

from __future__ import annotations

import json

from rovd.hil.identify_bench import main


def test_heading_model_from_a_bench_trial_tracks_like_the_truth(tmp_path, capsys):
    code = main(["--dofs", "x4", "--out", str(tmp_path), "--nl-duration", "20", "--json"])
    report = json.loads(capsys.readouterr().out)
    r = report["dofs"]["x4"]
    assert code == 0 and report["pass"], r
    # Heading is measured to 0.01 deg (Table V): mass and quadratic drag within a few per cent.
    assert abs(r["relative_error"]["m"]) < 0.05
    assert abs(r["relative_error"]["d_q"]) < 0.05
    assert r["nl_ratio"]["x_err"] <= 1.25
    assert (tmp_path / "identified.toml").read_text().count("[vehicle.model.x4]") == 1
    assert (tmp_path / "trial_x4.csv").stat().st_size > 0
