"""``rovd run`` and ``rovd sim``: a bad option value is one clear line and exit status 2."""

from __future__ import annotations

import pytest

from rovd import cli


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["run", "--enable", "x9"], "--enable: unknown DOF x9"),
        (["run", "--enable", "x1,,x5"], "--enable: unknown DOF x5"),
        (["run", "--controller", "FOO"], "--controller: unknown controller 'FOO'"),
        (["run", "--run-for", "-1"], "--run-for"),
        (["sim", "--controller", "FOO"], "unknown controller"),
        (["sim", "--dof", "x9"], "unknown DOF"),
    ],
)
def test_bad_option_is_one_line(jhurov_path, capsys, argv, words):
    code = cli.main([*argv[:1], "--config", str(jhurov_path), *argv[1:]])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "pydantic" not in err


def test_controller_alias_accepted(jhurov_path):
    import argparse

    from rovd.cli.run import _cli_overrides, add_parser

    p = argparse.ArgumentParser()
    add_parser(p.add_subparsers())
    a = p.parse_args(["run", "--controller", "εANL", "--enable", "all"])
    over = _cli_overrides(a)
    assert over["control"]["dof"]["x1"]["controller"] == "EANL"
    assert over["daemon"]["enable_on_start"] == ["x1", "x2", "x3", "x4"]
