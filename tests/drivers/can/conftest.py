"""The repository root for the CAN tests (the thruster config fixture is the root conftest's)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
