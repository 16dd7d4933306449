"""Fixtures of the operations tests: a real ControlCore behind a daemon-like fake."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from rovd.config import load_config
from rovd.config.base import deep_merge
from rovd.control.allocation import Allocator
from rovd.control.core import ControlCore
from rovd.ops.handler import CommandHandler


@dataclass
class FakeState:
    # At 2 m: inside the shipped depth band (daemon.envelope.min_depth = 0.5 m).
    x: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 2.0, 0.0]))
    v: np.ndarray = field(default_factory=lambda: np.zeros(4))
    valid: np.ndarray = field(default_factory=lambda: np.ones(4, dtype=bool))
    x_dot: np.ndarray = field(default_factory=lambda: np.zeros(4))
    age: np.ndarray = field(default_factory=lambda: np.zeros(4))


class FakeDaemon:
    """What the handler and Operations use of ``rovd.runtime.daemon.Daemon``."""

    def __init__(self, cfg: Any):
        self.cfg = cfg
        self.core = ControlCore(cfg, Allocator(cfg.thrusters))

    def status(self) -> dict[str, Any]:
        return {"mode": self.core.mode.value, "ticks": 0}


def make_cfg(jhurov_path, **ops: Any):
    base = load_config(jhurov_path)
    # The fake state stands still while references move: no envelope (errors, saturation).
    far = {
        "max_position_error": [1e3] * 4,
        "max_velocity_error": [1e3] * 4,
        "max_saturated_s": None,
    }
    over = {"ops": ops, "daemon": {"envelope": far}}
    return type(base).model_validate(deep_merge(base.model_dump(), over))


@pytest.fixture
def cfg(jhurov_path):
    return make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None)


@pytest.fixture
def daemon(cfg) -> FakeDaemon:
    return FakeDaemon(cfg)


@pytest.fixture
def handler(daemon, cfg) -> CommandHandler:
    return CommandHandler(daemon, cfg.ops)


@pytest.fixture
def state() -> FakeState:
    return FakeState()
