"""The command lines of rovd, rovctl and rov-hil: help on every command and option with its
default and the exit codes; configuration errors one line per problem, ``prog: file: field:
message``, exit 2."""

from __future__ import annotations

import argparse

import pytest
from rovd.hil import demo, identify_bench, lockstep
from rovd.hil.cli import build_parser as hil_parser
from rovd.hil.experiments import trial

from rovd.cli.app import build_parser as rovd_parser
from rovd.cli.common import HelpFormatter
from rovd.cli.rovctl import build_parser as rovctl_parser

FLAGS = (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse._CountAction)
SKIP = (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)


def _parsers(p: argparse.ArgumentParser, path: str):
    yield path, p
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield from _parsers(sub, f"{path} {name}")


ALL = [
    *_parsers(rovd_parser(), "rovd"),
    *_parsers(rovctl_parser(), "rovctl"),
    *_parsers(hil_parser(), "rov-hil"),
    ("rov-hil experiment identify", identify_bench.build_parser()),
    ("python -m rovd.hil.lockstep", lockstep.build_parser()),
    ("python -m rovd.hil.experiments.trial", trial.build_parser()),
    ("python -m rovd.hil.demo", demo.build_parser()),
]


def test_every_command_is_covered():
    names = {path for path, _ in ALL}
    for cmd in ("rovd sim", "rovd run", "rovd report", "rovd identify", "rovd log convert",
                "rovd probe", "rovd foxglove", "rovd commission", "rovctl status",
                "rovctl traj sinusoid", "rov-hil run", "rov-hil faults",
                "rov-hil experiment"):  # fmt: skip
        assert cmd in names


@pytest.mark.parametrize(("path", "parser"), ALL, ids=[path for path, _ in ALL])
def test_help_says_what_every_option_does_its_default_and_the_exit_codes(path, parser):
    assert parser.formatter_class is HelpFormatter, path
    assert parser.description, f"{path}: no description"
    assert "exit status: 0 " in (parser.epilog or ""), f"{path}: no exit codes in --help"
    text = parser.format_help()
    assert "exit status: 0" in text
    fmt = parser._get_formatter()
    for a in parser._actions:
        if isinstance(a, SKIP):
            continue
        name = "/".join(a.option_strings) or a.dest
        assert a.help and a.help != argparse.SUPPRESS, f"{path} {name}: no help"
        shown = fmt._expand_help(a)
        exempt = (
            isinstance(a, (*FLAGS, argparse._AppendAction))  # off / nothing unless given
            or a.required
            or (not a.option_strings and a.nargs not in ("?", "*"))  # a required positional
            or a.default is argparse.SUPPRESS  # the global options repeated after a command
        )
        if not exempt:
            assert "default" in shown, f"{path} {name}: the default is not said: {shown!r}"
        if a.default not in (None, False, [], argparse.SUPPRESS) and not exempt:
            assert str(a.default) in shown, f"{path} {name}: default {a.default!r} not shown"


# ---- configuration errors ----------------------------------------------------------------


def _bad_vehicle(root, tmp_path):
    """The JHUROV config with two bad values: two problems, two lines."""
    text = (root / "config" / "jhurov.toml").read_text()
    text = text.replace("kp = 500.0", "kp = -1.0", 1).replace("rate_hz = ", "rate_hz = -", 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def _one_line_per_problem(err: str, prog: str, path, n: int) -> list[str]:
    lines = err.strip().splitlines()
    assert len(lines) == n, err
    for line in lines:
        assert line.startswith(f"{prog}: {path}: "), line
        assert line.count(": ") >= 3, line  # prog: file: field: message
    return lines


@pytest.mark.parametrize("command", ["run", "sim"])
def test_rovd_prints_each_config_problem_on_one_line(command, root, tmp_path, capsys):
    from rovd.cli import main

    bad = _bad_vehicle(root, tmp_path)
    assert main([command, "--config", str(bad)]) == 2
    captured = capsys.readouterr()
    lines = _one_line_per_problem(captured.err, f"rovd {command}", bad, 2)
    assert any(": control.dof.x1.kp: Input should be greater than 0 (got -1.0)" in ln
               for ln in lines)  # fmt: skip
    assert captured.out == ""


def test_rovd_run_command_line_value_refused_by_the_config_is_one_line(capsys):
    from rovd.cli import main

    assert main(["run", "--enable", "x9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rovd run: --enable: unknown DOF x9; use x1,x2,x3,x4 or all"]


def _bad_bench(root, tmp_path):
    text = (root / "config" / "hil.toml").read_text()
    text = text.replace('vehicle_config = "jhurov.toml"',
                        f'vehicle_config = "{root / "config" / "jhurov.toml"}"')  # fmt: skip
    text = text.replace("rate_hz = 200.0", "rate_hz = -200.0", 1)
    path = tmp_path / "badhil.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("argv", [["run"], ["experiment", "comparative"]])
def test_rov_hil_prints_a_config_problem_on_one_line(argv, root, tmp_path, capsys):
    from rovd.hil.cli import main

    bad = _bad_bench(root, tmp_path)
    assert main([*argv, "--config", str(bad), "--quiet"]) == 2
    captured = capsys.readouterr()
    [line] = _one_line_per_problem(captured.err, f"rov-hil {argv[0]}", bad, 1)
    assert line.endswith("rate_hz: Input should be greater than 0 (got -200.0)"), line
    assert captured.out == ""


def test_rov_hil_experiment_with_a_missing_config_is_one_line(tmp_path, capsys):
    from rovd.hil.cli import main

    missing = tmp_path / "nope.toml"
    assert main(["experiment", "comparative", "--config", str(missing)]) == 2
    assert capsys.readouterr().err.strip() == f"rov-hil experiment: {missing}: file not found"
