"""rovctl's tables: the estimator's beliefs (suspect sensors, heading offset, gate counts)."""

from __future__ import annotations

import json

from rovd.cli.rovctl import render, render_tick


def send(handler, state, now, **body):
    return handler.handle(json.dumps(body), state, now)


def test_rovctl_status_and_watch_show_suspect_sensors_and_the_heading_offset(
    handler, state, daemon
):
    why = "compass - gyro +30.1 deg from the heading, beyond the 1.6 deg the gyro drift allows"
    sensor = {"age_s": 0.01, "accepted": 10, "rejected": {}}
    daemon.status = lambda: {  # what Daemon.status() gives, in part
        "ticks": 5,
        "sensors": {"kvh": {**sensor, "suspect": why}, "sharps": {**sensor, "suspect": ""}},
        "estimation": {
            "heading_offset": 0.5,
            "heading_correction": -0.002,
            "gyro_resets": 1,
            "gyro_resets_refused": 2,
            "gate_refused": {"x1": 7, "x2": 0, "x3": 0, "x4": 0},
            "filter_restarts": {"x1": 1, "x2": 0, "x3": 0, "x4": 0},
        },
    }
    text = render(send(handler, state, 0.0, cmd="status"))
    assert f"SUSPECT: {why}" in text
    assert "heading offset +28.65 deg (last correction -0.11 deg; resets 1, refused 2)" in text
    assert "gate refused [7, 0, 0, 0], filter restarts [1, 0, 0, 0]" in text
    tick = {
        "t": 1.0, "mode": "active", "reason": "", "lateness_us": 1.0, "compute_us": 2.0,
        "missed": 0, "enabled": [True] * 4, "x_d": [0.0] * 4, "x": [0.0] * 4,
        "dx": [0.0] * 4, "dv": [0.0] * 4, "tau": [0.0] * 4, "saturated": [False] * 4,
        "valid": [True] * 4, "currents": [0.0] * 5, "stale": [], "suspect": {"kvh": why},
    }  # fmt: skip
    assert f"suspect sensors: kvh ({why})" in render_tick(tick)
