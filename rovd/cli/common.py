"""What every command line of rovd, rovctl and rov-hil shares: help with defaults and exit
codes, and configuration errors as ``prog: file: field: message``, one line per problem."""

from __future__ import annotations

import argparse
import sys
import textwrap
from typing import Any, NoReturn, TextIO

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def exit_help(**codes: str) -> str:
    """The ``--help`` epilog: ``exit status: 0 done, 2 bad config or option``; keys ``e0``,
    ``e1``, ... (argparse's %-formatting is left alone: ``%`` is doubled)."""
    order = sorted(codes.items(), key=lambda kv: int(kv[0][1:]))
    parts = [f"{k[1:]} {v}" for k, v in order]
    text = textwrap.fill("exit status: " + ", ".join(parts), width=78, break_on_hyphens=False)
    return text.replace("%", "%%")


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with a bad command line said in one line, ``prog: message (see prog
    --help)``, exit status 2 (argparse's own prints the whole usage first). Subcommands made
    with ``add_subparsers`` are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


class HelpFormatter(argparse.HelpFormatter):
    """Every option's default in its help, unless the
    help already says it (``default: ...``) or there is none worth saying (a flag that is off,
    an empty list, an option that is required)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or "%(default)" in text:
            return text
        d = action.default
        if d is None or d is argparse.SUPPRESS or d is False or d == [] or action.required:
            return text
        if isinstance(action, argparse._HelpAction | argparse._VersionAction):
            return text
        if not action.option_strings and action.nargs not in ("?", "*"):
            return text  # a required positional has no default
        return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"


class VersionAction(argparse.Action):
    """``--version``: the installed version, looked up only when asked (``importlib.metadata``
    takes some 20 ms, which every ``rovctl estop`` would otherwise wait for)."""

    def __init__(self, option_strings: list[str], prog: str, **kw: Any):
        kw.setdefault("help", "show program's version number and exit")
        kw.update(dest=argparse.SUPPRESS, default=argparse.SUPPRESS, nargs=0)
        super().__init__(option_strings, **kw)
        self.prog = prog

    def __call__(self, parser: argparse.ArgumentParser, *_: Any) -> None:
        from rovd.cli import version

        print(f"{self.prog} {version()}")
        parser.exit()


def parser_kwargs(text: str, epilog: str | None = None) -> dict[str, Any]:
    """Keyword arguments of ``add_parser`` / ``ArgumentParser`` for a (sub)command: its help
    line, description, epilog (the exit codes) and :class:`HelpFormatter`."""
    out: dict[str, Any] = {"help": text, "description": text, "formatter_class": HelpFormatter}
    if epilog:
        out["epilog"] = epilog
    return out


def config_error(prog: str, err: Exception, stream: TextIO | None = None) -> int:
    """Print a configuration error, one line per problem, each ``prog: file: field: message``
    (a pydantic error from the command line: ``prog: command line: field: message``); returns
    the exit status of a bad configuration (2)."""
    out = stream if stream is not None else sys.stderr
    # The error classes are looked up where they were imported, not imported here: an error of
    # a module never loaded cannot be raised, and rovctl's e-stop must not wait for pydantic.
    base, pyd = sys.modules.get("rovd.config.base"), sys.modules.get("pydantic")
    if base is not None and isinstance(err, base.ConfigError):
        lines = [f"{err.source}: {loc}: {msg}" if loc else f"{err.source}: {msg}"
                 for loc, msg in err.problems]  # fmt: skip
    elif pyd is not None and base is not None and isinstance(err, pyd.ValidationError):
        lines = [f"command line: {loc}: {msg}" for loc, msg in base.validation_problems(err)]
    else:
        lines = str(err).splitlines() or [type(err).__name__]
    for line in lines:
        print(f"{prog}: {line}", file=out)
    return EXIT_USAGE
