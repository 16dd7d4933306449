"""Every vehicle-config key the documentation names is one the config accepts.

A key is a backquoted dotted name that starts with a section of ``RovdConfig``
(`` `daemon.envelope.max_saturated_s` ``, `` `[identify.profiles]` ``, `` `[[thrusters.unit]]` ``);
each part must be a field of the model it is in, or a key of a table (``control.dof.x1``);
``<dof>``, ``xN`` and ``*`` stand for any field or key. The check walks the pydantic models, so
a documented table the config refuses as unknown (it once named ``[identify.envelope]``) fails.
"""

from __future__ import annotations

import re
import types
import typing
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel

from rovd.config import RovdConfig

ROOT = Path(__file__).resolve().parents[2]
SECTIONS = tuple(RovdConfig.model_fields)
KEY = re.compile(rf"`\[{{0,2}}((?:{'|'.join(SECTIONS)})(?:\.[\w<>*]+)+)\]{{0,2}}`")
WILDCARD = re.compile(r"<\w+>|\*|xN")
NOT_CONFIG = {
    "daemon.estimation": "a key of `rovctl status --json`",
    "daemon.tick_stages": "a key of `rovctl status --json`",
}
"""Dotted names the documents use for something other than the vehicle config."""


def _members(tp: Any) -> list[Any]:
    """The types a field's annotation may hold: Annotated and unions unpacked, list items."""
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        return _members(typing.get_args(tp)[0])
    if origin in (typing.Union, types.UnionType, list):
        return [m for a in typing.get_args(tp) for m in _members(a)]
    return [tp]


def _step(tp: Any, part: str) -> list[Any]:
    """What ``part`` of a key leads to inside a value of type ``tp`` (nothing: not accepted)."""
    out = []
    for m in _members(tp):
        if isinstance(m, type) and issubclass(m, BaseModel):
            fields = m.model_fields
            if WILDCARD.fullmatch(part):
                out += [f.annotation for f in fields.values()]
            else:
                out += [f.annotation for n, f in fields.items() if part in (n, f.alias)]
        elif typing.get_origin(m) is dict:
            out.append(typing.get_args(m)[1])
    return out


def accepted(key: str) -> bool:
    """``key`` (dotted) names a field or table of ``RovdConfig``."""
    types_: list[Any] = [RovdConfig]
    for part in key.split("."):
        types_ = [t for tp in types_ for t in _step(tp, part)]
        if not types_:
            return False
    return True


def test_the_walk_accepts_what_the_config_accepts_and_no_more() -> None:
    for key in ("identify.max_excursion", "control.dof.x1.kp", "thrusters.unit", "sensors.*"):
        assert accepted(key), key
    for key in ("identify.envelope", "control.dof.x1.nope", "control.rate_hz.x"):
        assert not accepted(key), key


DOCUMENTS = [ROOT / "README.md", ROOT / "BENCHMARKS.md", *sorted((ROOT / "docs").rglob("*.md"))]


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda d: d.relative_to(ROOT).as_posix())
def test_every_config_key_a_document_names_is_accepted(doc: Path) -> None:
    lines = enumerate(doc.read_text().splitlines(), 1)
    named = [(n, m.group(1)) for n, line in lines for m in KEY.finditer(line)]
    bad = [f"line {n}: {k}" for n, k in named if k not in NOT_CONFIG and not accepted(k)]
    where = doc.relative_to(ROOT)
    assert not bad, f"{where} names config keys the vehicle config refuses: {bad}"
