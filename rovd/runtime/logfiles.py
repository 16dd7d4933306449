"""The run log's file names: a run's parts, the previous runs set aside, and the disk bound.

A run log configured as ``run.csv`` is always written under that name (``run.csv``,
``run.001.csv``, ... as it rotates), so ``tail -f run.csv``, ``rovd report run.csv run.*.csv``
and a reader that follows the parts find the current run where the configuration says.

A daemon that starts never truncates what is there: the previous run's files (its parts and its
summaries ``run.<name>.json``) are first renamed, whole, to the next run number,
``run-0001.csv``, ``run-0001.001.csv``, ``run-0001.stages.json``, ... (the highest number is the
most recent run), so the run a crash ended (SIGKILL, a power cut, a restart by systemd) stays
intact and is read with ``rovd report run-0001.csv run-0001.*.csv``. The name's stem changes
rather than gaining a dot so that ``run.*.csv`` still names the current run alone. The formats
of one run (``run.csv`` and ``run.mcap``) take the same number.

Disk bound: at most ``keep_parts`` parts of one format are on disk, over the current run and
every run set aside. When a part more would exceed it, the oldest part goes first: the oldest
run's, from its first part on, and once no earlier run is left the current run's oldest after
its first (the start-up, kept as long as the run lasts). Only regular files are renamed or
deleted: a FIFO or a device (``/dev/null``) as the path is opened as it is.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Sequence
from pathlib import Path

log = logging.getLogger("rovd.runlog")


def part_path(path: Path, index: int) -> Path:
    """Part ``index`` of a rotated log: ``run.csv``, ``run.001.csv``, ``run.002.csv``, ..."""
    return path if index == 0 else path.with_name(f"{path.stem}.{index:03d}{path.suffix}")


def run_path(path: Path, run: int) -> Path:
    """Where the files of the earlier run number ``run`` of ``path`` are: ``run-0001.csv``."""
    return path.with_name(f"{path.stem}-{run:04d}{path.suffix}")


def _summary_re(stem: str) -> re.Pattern[str]:
    # run.<name>.json beside the log, the name not a number (those are parts)
    return re.compile(rf"{re.escape(stem)}\.([A-Za-z_][\w-]*)\.json")


def _files(path: Path) -> tuple[dict[int, Path], dict[int, dict[int, Path]]]:
    """``(current, earlier)`` regular files of ``path``'s log: part index -> file, and run
    number -> (part index -> file)."""
    stem, suffix = re.escape(path.stem), re.escape(path.suffix)
    cur_re = re.compile(rf"{stem}(?:\.(\d{{3,}}))?{suffix}")
    old_re = re.compile(rf"{stem}-(\d+)(?:\.(\d{{3,}}))?{suffix}")
    current: dict[int, Path] = {}
    earlier: dict[int, dict[int, Path]] = {}
    try:
        names = os.listdir(path.parent)
    except FileNotFoundError:
        return current, earlier
    for name in names:
        m = cur_re.fullmatch(name)
        if m is not None:
            p = path.with_name(name)
            if p.is_file():
                current[int(m[1] or 0)] = p
            continue
        m = old_re.fullmatch(name)
        if m is not None:
            p = path.with_name(name)
            if p.is_file():
                earlier.setdefault(int(m[1]), {})[int(m[2] or 0)] = p
    return current, earlier


def earlier_runs(path: str | Path) -> dict[int, list[Path]]:
    """The runs of ``path`` set aside: run number -> its parts in order (oldest run first)."""
    _, earlier = _files(Path(path))
    return {n: [parts[i] for i in sorted(parts)] for n, parts in sorted(earlier.items())}


def set_aside(paths: Sequence[str | Path], keep_parts: int) -> int | None:
    """Rename the run found at ``paths`` (one per format) to the next run number, so a new run
    starts with no file of its own yet; then prune each format to ``keep_parts - 1`` parts,
    leaving room for the new run's first. Returns the number given, None when there was no run.

    Raises:
        OSError: a rename failed (the files stay where they were; nothing is truncated).
    """
    bases = [Path(p) for p in paths]
    found = {b: _files(b) for b in bases}
    if not any(cur for cur, _ in found.values()):
        for b in bases:
            prune(b, keep_parts - 1)
        return None
    run = 1 + max((n for _, earlier in found.values() for n in earlier), default=0)
    for b in bases:
        current, _ = found[b]
        dest = run_path(b, run)
        for i in sorted(current):
            os.rename(current[i], part_path(dest, i))
        summary = _summary_re(b.stem)
        for name in os.listdir(b.parent) if current else ():
            m = summary.fullmatch(name)
            if m is not None and b.with_name(name).is_file():
                os.rename(b.with_name(name), dest.with_name(f"{dest.stem}.{m[1]}.json"))
        if current:
            log.info(
                "run log: the previous run's %d part(s) of %s kept as %s", len(current), b, dest
            )
        prune(b, keep_parts - 1)
    return run


def prune(path: str | Path, keep: int) -> list[Path]:
    """Delete the oldest parts of ``path``'s log until at most ``keep`` remain (the order in
    the module's docstring; the current run's first and newest parts are never deleted).
    Returns what was deleted; a file that cannot be deleted is left (logged)."""
    base = Path(path)
    current, earlier = _files(base)
    order = [earlier[n][i] for n in sorted(earlier) for i in sorted(earlier[n])]
    newest = max(current, default=0)
    order += [current[i] for i in sorted(current) if 0 < i < newest]
    excess = len(current) + sum(map(len, earlier.values())) - max(keep, 0)
    gone: list[Path] = []
    for p in order[: max(excess, 0)]:
        try:
            p.unlink()
        except FileNotFoundError:
            pass
        except OSError as e:
            log.warning("run log: cannot delete %s to bound the disk: %s", p, e)
            continue
        gone.append(p)
    for n, parts in earlier.items():  # a run with no part left takes its summaries along
        if all(p in gone for p in parts.values()):
            stem = run_path(base, n).stem
            names = os.listdir(base.parent)
            summary = _summary_re(stem)
            if any(m.startswith(stem + ".") and not summary.fullmatch(m) for m in names):
                continue  # its other format (MCAP beside CSV) still has parts
            for name in filter(summary.fullmatch, names):
                base.with_name(name).unlink(missing_ok=True)
    return gone
