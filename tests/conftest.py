"""Shared fixtures: the repository root and the shipped JHUROV configuration."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def jhurov_path() -> Path:
    return ROOT / "config" / "jhurov.toml"


@pytest.fixture(scope="session")
def thr_cfg():
    """The shipped JHUROV thruster configuration."""
    from rovd.config import load_config

    return load_config(ROOT / "config" / "jhurov.toml").thrusters
