"""Every entry point as a user meets it: run from an empty folder (no checkout around, no config
path in the environment), ``--help`` exits 0 with the exit codes, and a bad argument or a
missing config file is one line on stderr naming the program, exit 2, no traceback."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
PY = [sys.executable, "-m"]

# (the command, its name in the messages)
COMMANDS = {
    "rovd": ([str(BIN / "rovd")], "rovd"),
    "rovctl": ([str(BIN / "rovctl")], "rovctl"),
    "rov-hil": ([str(BIN / "rov-hil")], "rov-hil"),
    "python -m rovd.cli": ([*PY, "rovd.cli"], "rovd"),
    "lockstep": ([*PY, "rovd.hil.lockstep"], "python -m rovd.hil.lockstep"),
    "trial": ([*PY, "rovd.hil.experiments.trial"], "python -m rovd.hil.experiments.trial"),
    "demo": ([*PY, "rovd.hil.demo"], "python -m rovd.hil.demo"),
    "experiments": ([*PY, "rovd.hil.experiments.cli"], "rov-hil experiment"),
    "campaign": ([*PY, "rovd.hil.faults.campaign"], "rov-hil faults"),
    "benchproc": ([*PY, "rovd.hil.faults.benchproc"], "python -m rovd.hil.faults.benchproc"),
}

HELP = [
    ("rovd", []),
    ("rovd", ["sim"]),
    ("rovd", ["run"]),
    ("rovd", ["probe"]),
    ("rovd", ["report"]),
    ("rovd", ["identify"]),
    ("rovd", ["log", "convert"]),
    ("rovd", ["foxglove"]),
    ("rovd", ["commission"]),
    ("rovctl", []),
    ("rovctl", ["status"]),
    ("rov-hil", []),
    ("rov-hil", ["run"]),
    ("rov-hil", ["faults"]),
    ("rov-hil", ["experiment"]),
    ("rov-hil", ["experiment", "identify"]),
    ("python -m rovd.cli", []),
    ("lockstep", []),
    ("trial", []),
    ("demo", []),
    ("experiments", []),
    ("campaign", []),
    ("benchproc", []),
]

MISSING = "missing.toml"  # relative to the empty working folder: it is not there

# (command, arguments, the program the message names (None: the command's), what it must say)
BAD = [
    ("rovd", ["probe", "sharps", "--duration", "-1"], "rovd probe", "--duration"),
    ("rovd", ["sim", "--config", MISSING], "rovd sim", "file not found"),
    ("rovd", ["run", "--controller", "XX"], "rovd run", "unknown controller"),
    ("rovd", ["commission", "--timeout", "0"], "rovd commission", "--timeout"),
    ("rovd", ["nosuch"], None, "invalid choice"),
    ("rovctl", ["--timeout", "-1", "status"], None, "--timeout"),
    ("rovctl", ["heartbeat", "--every", "0"], "rovctl heartbeat", "--every"),
    ("rov-hil", ["run", "--duration", "-5"], "rov-hil run", "--duration"),
    ("rov-hil", ["run", "--config", MISSING], "rov-hil run", "file not found"),
    ("rov-hil", ["faults", "--soak-minutes", "-1"], "rov-hil faults", "--soak-minutes"),
    ("rov-hil", ["faults", "--config", MISSING], "rov-hil faults", "file not found"),
    ("rov-hil", ["experiment", "comparative", "--duration", "-1"], "rov-hil experiment", "-1"),
    ("rov-hil", ["experiment", "identify", "--dofs", "x9"], "rov-hil experiment identify", "x9"),
    (
        "rov-hil",
        ["experiment", "identify", "--config", MISSING],
        "rov-hil experiment identify",
        "file not found",
    ),
    ("python -m rovd.cli", ["probe", "sharps", "--duration", "0"], "rovd probe", "--duration"),
    ("lockstep", ["--duration", "-5"], None, "--duration"),
    ("lockstep", ["--config", MISSING], None, "file not found"),
    ("lockstep", ["--controller", "XX"], None, "unknown controller 'XX'"),
    ("lockstep", ["--traj", "x9"], None, "unknown DOF x9"),
    ("trial", ["--traj", "x9"], None, "unknown DOF x9"),
    ("trial", ["--fault", "nonsense"], None, "bad --fault"),
    ("trial", ["--hil-config", MISSING], None, "file not found"),
    ("demo", ["--controllers", "PD,XX"], None, "unknown controller 'XX'"),
    ("demo", ["--duration", "0"], None, "--duration"),
    ("demo", ["--hil-config", MISSING], None, "file not found"),
    ("experiments", ["comparative", "--jobs", "0"], None, "--jobs"),
    ("campaign", ["--config", MISSING], None, "file not found"),
    ("benchproc", ["--config", MISSING], None, "--control"),  # the required options first
]


def _run(tmp_path: Path, name: str, argv: list[str]) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("ROVD_CONFIG", "ROV_HIL_CONFIG")}
    cmd, _ = COMMANDS[name]
    return subprocess.run(
        [*cmd, *argv], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize(("name", "argv"), HELP, ids=[" ".join([n, *a]) for n, a in HELP])
def test_help_exits_0_with_the_exit_codes(tmp_path, name, argv):
    r = _run(tmp_path, name, [*argv, "--help"])
    assert r.returncode == 0, r.stderr
    assert "exit status: 0 " in r.stdout, r.stdout
    assert r.stderr == ""


@pytest.mark.parametrize(
    ("name", "argv", "prog", "says"), BAD, ids=[" ".join([n, *a]) for n, a, _, _ in BAD]
)
def test_a_bad_argument_is_one_line_and_exit_2(tmp_path, name, argv, prog, says):
    r = _run(tmp_path, name, argv)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"{prog or COMMANDS[name][1]}: "), lines[0]
    assert says in lines[0], lines[0]
    assert r.stdout == ""
    assert not list(tmp_path.iterdir()), "a refused command line must leave nothing behind"


def test_lockstep_prints_a_table_with_units_and_json_on_request(capsys):
    from rovd.hil import lockstep

    assert lockstep.main(["--traj", "x1,x4", "--duration", "3"]) == 0
    head, columns, *rows = capsys.readouterr().out.splitlines()
    assert head.startswith("NL on x1,x4: 3 s simulated in ") and "x real time" in head
    assert columns.split() == ["DOF", "X_err", "V_err", "tracked"]
    by_dof = {r.split()[0]: r.split() for r in rows}
    assert by_dof["x2"][2:6:2] == ["m", "m/s"] and by_dof["x2"][-1] == "s"
    assert by_dof["x3"][2:6:2] == ["m", "m/s"]
    assert lockstep.main(["--traj", "x1,x4", "--duration", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"] == "NL" and out["simulated_s"] == 3.0
    assert set(out["norms"]) == {r.split()[0] for r in rows}
