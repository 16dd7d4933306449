"""What gets installed: one import root (``rovd``; no generic ``drivers`` or ``hil`` in
site-packages), the example configs inside it, and commands that run with no config path from
any folder. The wheel is built and unpacked outside the checkout and run from there."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, Path]:
    """(the unpacked wheel, an empty working folder outside the checkout)."""
    tmp = tmp_path_factory.mktemp("install")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(tmp)],
        check=True,
        timeout=300,
        capture_output=True,
    )
    (wheel,) = tmp.glob("rovd-*.whl")
    target = tmp / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(target)
    work = tmp / "elsewhere"
    work.mkdir()
    return target, work


def _run(installed: tuple[Path, Path], *argv: str) -> subprocess.CompletedProcess[str]:
    site, work = installed
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.pop("ROVD_CONFIG", None)
    env.pop("ROV_HIL_CONFIG", None)
    return subprocess.run(
        [sys.executable, *argv], cwd=work, env=env, capture_output=True, text=True, timeout=300
    )


def test_one_import_root_with_the_examples(installed) -> None:
    site, _ = installed
    tops = {p.name for p in site.iterdir() if not p.name.endswith(".dist-info")}
    assert tops == {"rovd"}
    for name in ("jhurov.toml", "hil.toml", "jhurov.dbc"):
        assert (site / "rovd" / "examples" / name).is_file(), name
    assert (site / "rovd" / "drivers" / "can" / "cia402.py").is_file()
    assert (site / "rovd" / "hil" / "lockstep.py").is_file()


def test_the_ci_tools_stay_out_of_the_wheel(installed) -> None:
    """The qemu VM runner and its overlay are the checkout's CI (``.ci/``), not the package's."""
    site, _ = installed
    names = {p.name for p in (site / "rovd").rglob("*")}
    assert not names & {"vm.py", "vcan-vm.toml"}, names & {"vm.py", "vcan-vm.toml"}


def test_generic_names_are_not_importable(installed) -> None:
    for name in ("drivers", "hil"):
        r = _run(installed, "-c", f"import {name}")
        assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr, name
    r = _run(installed, "-c", "import rovd.hil.lockstep, rovd.drivers; print(rovd.__file__)")
    assert r.returncode == 0 and r.stdout.startswith(str(installed[0])), r.stderr


def test_commands_run_with_no_config_path(installed) -> None:
    r = _run(installed, "-m", "rovd.cli", "--version")
    assert r.returncode == 0 and r.stdout.startswith("rovd "), r.stderr
    r = _run(installed, "-m", "rovd.cli", "sim", "--dof", "x1", "--duration", "5", "--json")
    assert r.returncode == 0 and '"x_err"' in r.stdout, r.stderr[-2000:]
    r = _run(installed, "-m", "rovd.hil.lockstep", "--traj", "x1", "--duration", "5", "--json")
    assert r.returncode == 0 and '"norms"' in r.stdout, r.stderr[-2000:]
