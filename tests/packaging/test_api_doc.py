"""docs/API.md's examples run as written, from a folder outside the checkout, and print what
they say: the core's tick from a vehicle at rest, the §V-A norms of a simulated run."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "API.md"
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.S | re.M)
NORM = re.compile(r"^(x[1-4]) X_err (\S+) (m|rad)  V_err (\S+) (m/s|rad/s)$", re.M)


def _blocks() -> list[str]:
    return BLOCK.findall(API.read_text())


def _run(code: str, tmp_path: Path) -> str:
    script = tmp_path / "example.py"
    script.write_text(code)
    # Not the caller's configuration: the examples load the packaged one by name.
    env = {k: v for k, v in os.environ.items() if k not in ("ROVD_CONFIG", "ROV_HIL_CONFIG")}
    done = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, f"docs/API.md example failed:\n{done.stderr}"
    return done.stdout


def _block_with(word: str) -> str:
    found = [b for b in _blocks() if word in b]
    assert len(found) == 1, f"docs/API.md: {len(found)} python blocks use {word}, expected 1"
    return found[0]


def test_the_examples_are_there() -> None:
    assert len(_blocks()) == 2


def test_the_sim_example_prints_finite_paper_norms(tmp_path: Path) -> None:
    out = _run(_block_with("simulate("), tmp_path)
    rows = NORM.findall(out)
    assert [r[0] for r in rows] == ["x1", "x2", "x3", "x4"], out
    for dof, x_err, _, v_err, _ in rows:
        x, v = float(x_err), float(v_err)
        assert math.isfinite(x) and math.isfinite(v), (dof, out)
        # NL tracks: from rest at the origin the error starts at the amplitude (0.2-0.79) and
        # decays; a mean below 0.1 is tracking, 0 would be no simulation at all.
        assert 0.0 < x < 0.1 and 0.0 < v < 0.1, (dof, out)


def test_the_core_example_ticks_active_with_finite_currents(tmp_path: Path) -> None:
    out = _run(_block_with("ControlCore("), tmp_path).splitlines()
    assert out[0] == "active enabled x1,x2,x3,x4", out
    assert out[1].startswith("valid [True, True, True, True]"), out
    currents = re.fullmatch(r"currents \[A\] \[(.*)\]", out[3])
    assert currents is not None, out
    values = [float(c) for c in currents.group(1).split(",")]
    assert len(values) == 5 and all(math.isfinite(c) for c in values), out
    # Holding still: the heave thrusters carry the buoyancy (b = -31 N), nothing saturates.
    assert 0 < max(abs(c) for c in values) < 10, out


def test_the_readme_links_the_api() -> None:
    assert "](docs/API.md)" in (ROOT / "README.md").read_text()
