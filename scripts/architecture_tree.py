"""Rewrite the tree of ``docs/architecture.md`` from the source: each folder and module with its
first docstring line (``.venv/bin/python scripts/architecture_tree.py``; tests/test_docs.py checks
that the page names every module)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "architecture.md"
WIDTH = 118


def _first_line(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) if path.exists() else None
    return doc.splitlines()[0] if doc else ""


def tree() -> str:
    lines = []
    for top in ("optcal", "planners", "reports"):
        for folder in sorted({p.parent for p in (ROOT / top).rglob("*.py")}):
            rel = folder.relative_to(ROOT).as_posix() + "/"
            lines.append(f"{rel:<28} {_first_line(folder / '__init__.py')}".rstrip())
            for f in sorted(folder.glob("*.py")):
                if f.name != "__init__.py":
                    lines.append(f"  {f.name:<26} {_first_line(f)}"[:WIDTH].rstrip())
    return "\n".join(lines)


def main() -> None:
    text = PAGE.read_text(encoding="utf-8")
    block = re.compile(r"(## The tree\n.*?```\n)(.*?)(\nbenchmarks/)", re.S)
    new, n = block.subn(lambda m: m.group(1) + tree() + m.group(3), text)
    if n != 1:
        raise SystemExit("docs/architecture.md: the tree block was not found")
    PAGE.write_text(new, encoding="utf-8")


if __name__ == "__main__":
    main()
