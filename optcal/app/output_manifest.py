"""The manifest of an output folder: which files each command's last run wrote there.

``.optcal-manifest`` holds one block per command that wrote into the folder.
A command's run is known by its principal file, the first of its output set
(``calibration.json``, ``score.json``, ``compare.json``, ``plan.csv``, ...)::

    # calibration.json
    calibration.json
    offsets.csv

    # compare.json
    compare.json

When a command writes into the folder again, the files of its own earlier
run that it does not write now are stale (an ``add.csv`` of an earlier
``score --add``) and removed; another command's files are never touched
(``compare --out`` into a calibration's folder leaves the calibration whole).
A manifest without headers (written by an earlier optcal) is one block whose
principal file is its first line.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["MANIFEST_NAME", "manifest_text", "read_manifest", "stale_names"]

MANIFEST_NAME = ".optcal-manifest"


def read_manifest(out: Path) -> dict[str, list[str]]:
    """principal file -> the files of that run, in the order written (empty: no readable manifest)."""
    try:
        lines = (out / MANIFEST_NAME).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return {}
    blocks: dict[str, list[str]] = {}
    owner = None
    for line in lines:
        if line.startswith("# "):
            owner = line[2:].strip()
            blocks.setdefault(owner, [])
        elif line.strip():
            if owner is None:  # an earlier optcal's manifest: one run, its principal file first
                owner = line
                blocks[owner] = []
            blocks[owner].append(line)
    return blocks


def _safe(name: str) -> bool:
    return ".." not in Path(name).parts and not Path(name).is_absolute()


def stale_names(blocks: dict[str, list[str]], names: list[str]) -> list[str]:
    """The files the same command's earlier run wrote that this run (``names``, principal first) does not."""
    if not names:
        return []
    keep = set(names) | {MANIFEST_NAME}
    others = {n for owner, files in blocks.items() if owner != names[0] for n in files}
    return [n for n in blocks.get(names[0], []) if n not in keep and n not in others and _safe(n)]


def manifest_text(blocks: dict[str, list[str]], names: list[str]) -> str:
    """The manifest after this run: its block replaced, its files taken out of the other blocks."""
    written = set(names)
    out = []
    for owner, files in blocks.items():
        if names and owner == names[0]:
            continue
        kept = [n for n in files if n not in written]
        if kept:
            out += [f"# {owner}", *kept, ""]
    if names:
        out += [f"# {names[0]}", *names]
    return "\n".join(out) + "\n"
