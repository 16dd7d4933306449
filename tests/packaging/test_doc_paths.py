"""Every repository path and every ``rovd.…`` module or name the documentation names exists,
and every ``/etc/rovd`` file it names is one that something reads.

Scanned: README.md, BENCHMARKS.md, docs/**/*.md, systemd/** and the comments of config/*.toml.
A path is a token starting with one of the repository's folders (``rovd/control/core.py``,
``docs/operations.md``, ``tests/e2e/vcan/``, ``.ci/run``), an upper-case ``NAME.md``, or a
Markdown link's target; it may be relative to the repository or to the document's folder, and
may be a glob.
A path after a ``/`` (``/etc/rovd/rovd.toml``, ``/opt/rovd/.venv``) is the installed system's,
not the repository's: the ``/etc/rovd`` ones are checked against ``SYSTEM_FILES``. A dotted
``rovd.a.b`` (``python -m rovd.hil.lockstep``, ``rovd.frames.world_to_body``) must import, the
longest importable module first and the rest as its attributes.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

from rovd.config.locate import BENCH, VEHICLE

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = ("rovd", "drivers", "hil", "bench", "docs", "config", "tests", "systemd", r"\.ci")
# Not preceded by a path or word character: "/etc/rovd/x", "$ROVD_CONFIG", "a.rovd/" are not
# repository paths.
PATH = re.compile(rf"(?<![\w./~$-])((?:{'|'.join(FOLDERS)})/[\w./*-]*|[A-Z][A-Z0-9_]+\.md)")
LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")
ETC = re.compile(r"/etc/rovd/([\w.-]+)")
DOTTED = re.compile(r"(?<![\w./-])rovd(?:\.[A-Za-z_]\w*)+")
FILE_NAMES = {"rovd.dbc", "rovd.log", "rovd.service", "rovd.toml"}  # files, not modules

SYSTEM_FILES = {
    VEHICLE.etc_name: "every rovd command's config lookup (rovd.config.locate)",
    BENCH.etc_name: "the bench's config lookup (rovd.config.locate)",
    "can.env": "$ROVD_CAN for systemd/rovd-canlink.service (EnvironmentFile)",
    "keys": "the CURVE key files of ops.curve (docs/operations.md)",
}
"""The files under /etc/rovd that documents may name, each with what reads it."""


def _documents() -> list[Path]:
    docs = [ROOT / "README.md", ROOT / "BENCHMARKS.md", *sorted((ROOT / "docs").rglob("*.md"))]
    docs += sorted(p for p in (ROOT / "systemd").rglob("*") if p.is_file())
    return docs + sorted((ROOT / "config").glob("*.toml"))


def _text(doc: Path) -> list[tuple[int, str]]:
    """(line number, text) of what ``doc`` says: a TOML file's comments only."""
    lines = list(enumerate(doc.read_text().splitlines(), 1))
    if doc.suffix == ".toml":
        lines = [(n, line.partition("#")[2]) for n, line in lines if "#" in line]
    return lines


def _paths(lines: list[tuple[int, str]], markdown: bool) -> list[tuple[int, str]]:
    """(line number, path) of every path named in ``lines``."""
    found = []
    for n, line in lines:
        found += [(n, m.group(1).rstrip(".,:;")) for m in PATH.finditer(line)]
        if markdown:
            found += [(n, t) for t in LINK.findall(line) if "://" not in t]
    return found


def _exists(path: str, doc: Path) -> bool:
    return any((base / path).exists() or any(base.glob(path)) for base in (ROOT, doc.parent))


DOCUMENTS = _documents()


def test_the_scan_sees_the_documents_and_their_paths() -> None:
    names = {d.relative_to(ROOT).as_posix() for d in DOCUMENTS}
    assert {"README.md", "BENCHMARKS.md", "docs/operations.md", "systemd/rovd.service"} <= names
    text = "see `rovd/control/core.py`, .ci/run, [the guide](operations.md#x) and NOTES.md."
    assert _paths([(3, text)], markdown=True) == [
        (3, "rovd/control/core.py"),
        (3, ".ci/run"),
        (3, "NOTES.md"),
        (3, "operations.md"),
    ]
    system = "--config /etc/rovd/rovd.toml, https://github.com/rovd/rovd, $ROVD_CONFIG/x"
    assert _paths([(1, system)], markdown=True) == []


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda d: d.relative_to(ROOT).as_posix())
def test_every_path_a_document_names_exists(doc: Path) -> None:
    named = _paths(_text(doc), markdown=doc.suffix == ".md")
    missing = [f"line {n}: {p}" for n, p in named if not _exists(p, doc)]
    where = doc.relative_to(ROOT)
    assert not missing, f"{where} names paths that are not in the repository: {missing}"


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda d: d.relative_to(ROOT).as_posix())
def test_every_etc_rovd_file_a_document_names_is_read(doc: Path) -> None:
    named = [(n, m.group(1).rstrip(".")) for n, line in _text(doc) for m in ETC.finditer(line)]
    unknown = [f"line {n}: /etc/rovd/{f}" for n, f in named if f not in SYSTEM_FILES]
    where = doc.relative_to(ROOT)
    assert not unknown, f"{where} names /etc/rovd files nothing reads: {unknown}"


def _resolves(dotted: str) -> bool:
    """``dotted`` is a module, or a module's attribute (chain)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


def test_a_dotted_name_resolves_or_not() -> None:
    assert _resolves("rovd.frames.world_to_body") and _resolves("rovd.hil.lockstep")
    assert not _resolves("rovd.frames.no_such_function") and not _resolves("rovd.no_such")


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda d: d.relative_to(ROOT).as_posix())
def test_every_rovd_module_a_document_names_imports(doc: Path) -> None:
    named = [(n, m.group(0).rstrip(".")) for n, line in _text(doc) for m in DOTTED.finditer(line)]
    missing = [f"line {n}: {d}" for n, d in named if d not in FILE_NAMES and not _resolves(d)]
    where = doc.relative_to(ROOT)
    assert not missing, f"{where} names modules or names that do not import: {missing}"
