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


@pytest.fixture(scope="session", autouse=True)
def _emulated_drives_answer_sdo_on_a_loaded_host():
    """canopen waits 0.3 s for an SDO answer, ample for a real drive; the tests' drives are
    emulated by a Python thread beside the test, which a loaded two-core host can keep from
    answering that fast (a start-up once failed so in CI). No test here measures SDO timing:
    give the emulators the time a slow host needs, as the VM's guest does
    (tests/e2e/vcan/guest/sitecustomize.py)."""
    from canopen.sdo.client import SdoClient

    before = SdoClient.RESPONSE_TIMEOUT
    SdoClient.RESPONSE_TIMEOUT = max(before, 1.0)
    yield
    SdoClient.RESPONSE_TIMEOUT = before
