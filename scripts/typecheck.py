"""Type-check the installed package ``optcal`` from the source tree with mypy.

    .venv/bin/python scripts/typecheck.py [MYPY_ARGS...]

``planners/`` and ``reports/`` install as ``optcal.planners`` and ``optcal.reports`` (setuptools
``package-dir``), which mypy cannot follow from the repository's folders. This builds the package
as it installs, as a tree of symlinks under ``.mypy_cache/tree/``: ``optcal/<every entry of
optcal/>``, ``optcal/planners -> planners/``, ``optcal/reports -> reports/``; runs mypy on it with
the ``[tool.mypy]`` configuration of ``pyproject.toml`` (strict for the core and the planner,
basic elsewhere); and prints every path mapped back to the repository (``optcal/planners/x.py``
-> ``planners/x.py``). The tree sits at a fixed place so mypy's incremental cache
(``.mypy_cache/``) serves the next run. Exit status: mypy's (0 when no error).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / ".mypy_cache"
TREE = CACHE / "tree"
FOLDERS = {"planners": "planners", "reports": "reports"}
"""Subpackage of ``optcal`` -> the repository folder it installs from."""


def build_tree(root: Path = ROOT, tree: Path = TREE) -> Path:
    """The installed layout of ``optcal`` as symlinks into ``root``; returns the package folder."""
    package = tree / "optcal"
    if tree.exists():
        shutil.rmtree(tree)
    package.mkdir(parents=True)
    for entry in sorted((root / "optcal").iterdir()):
        if entry.name != "__pycache__":
            (package / entry.name).symlink_to(entry)
    for name, folder in FOLDERS.items():
        (package / name).symlink_to(root / folder, target_is_directory=True)
    return package


def repository_path(line: str) -> str:
    """A mypy output line with its tree path (``optcal/reports/verdict.py``) mapped back to the
    repository (``reports/verdict.py``)."""
    for name, folder in FOLDERS.items():
        line = re.sub(rf"(^|\s)optcal/{name}/", rf"\g<1>{folder}/", line)
    return line


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    build_tree()
    command = [
        sys.executable, "-m", "mypy",
        "--config-file", str(ROOT / "pyproject.toml"),
        "--cache-dir", str(CACHE),
        "optcal", *args,
    ]  # fmt: skip
    env = {**os.environ, "MYPYPATH": ""}
    done = subprocess.run(command, cwd=TREE, env=env, capture_output=True, text=True)
    for line in (done.stdout + done.stderr).splitlines():
        print(repository_path(line))
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
