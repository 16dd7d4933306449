"""Shared fixtures: the shipped JHUROV thruster config."""

from __future__ import annotations

from pathlib import Path

import pytest

from rovd.config import ThrustersConfig, load_config

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def thr_cfg() -> ThrustersConfig:
    return load_config(ROOT / "config" / "jhurov.toml").thrusters
