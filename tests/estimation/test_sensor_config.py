"""The ``[sensors.*]`` and ``[estimation]`` config sections."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rovd.config import ConfigError, RovdConfig, load_config, read_toml

ROOT = Path(__file__).resolve().parents[2]
JHUROV = ROOT / "config" / "jhurov.toml"


def test_shipped_sections() -> None:
    cfg = load_config(JHUROV)
    assert cfg.sensors.paro.water_density == 998.0
    assert cfg.sensors.sharps.stale_after_s == 0.5
    assert cfg.estimation.depth_filter.cutoff_hz == 1.0
    assert cfg.estimation.gyro_reset.interval_s == 60.0
    assert cfg.sensors.kvh.driver_kwargs()["sentences"] == ("HDT", "HDM")
    assert set(cfg.estimation.kalman) == {"x1", "x2", "x3", "x4"}


def test_sections_are_optional() -> None:
    raw = read_toml(JHUROV)
    raw.pop("sensors")
    raw.pop("estimation")
    cfg = RovdConfig.model_validate(raw)
    assert cfg.sensors.ln200.baudrate == 115200
    assert cfg.estimation.heading_source == "ln200"
    assert cfg.estimation.kalman["x4"].meas_sigma == pytest.approx(math.radians(0.01), rel=0.01)


@pytest.mark.parametrize(
    ("overlay", "path"),
    [
        ({"estimation": {"depth_filter": {"cutoff_hz": 4.0}}}, "estimation.depth_filter"),
        ({"sensors": {"paro": {"unit": 0}}}, "sensors.paro.unit"),
        ({"sensors": {"sharps": {"baud": 9600}}}, "sensors.sharps.baud"),
        ({"sensors": {"kvh": {"sentences": ["GGA"]}}}, "sensors.kvh.sentences"),
        ({"estimation": {"kalman": {"x1": {"jerk_psd": -1.0, "meas_sigma": 0.1}}}}, "x1.jerk_psd"),
    ],
)
def test_bad_values_named(tmp_path: Path, overlay: dict, path: str) -> None:
    lines: list[str] = []

    def emit(prefix: str, table: dict) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml(v)}")
        for k, v in table.items():
            if isinstance(v, dict):
                emit(f"{prefix}.{k}" if prefix else k, v)

    emit("", overlay)
    f = tmp_path / "overlay.toml"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as e:
        load_config(JHUROV, [f])
    assert path in str(e.value)
    assert "overlay.toml" in str(e.value)


def _toml(v: object) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)
