"""The costliest fixture values kept between runs in pytest's cache, under a key of everything they read.

A plan with its session costs 4-8 s of CPU; the modules that test one build it once per run. Here a
fixture's value is kept (a pickle under ``.pytest_cache/d/optcal-fixtures/``) by a key that holds:

- the fixture's name and arguments (``name``: whatever tells two values apart);
- the bytes of every file under ``optcal/``, ``planners/``, ``reports/``, ``examples/`` and ``tests/``
  (the code that computes it, the inputs it reads, the fixture's own module);
- the checkout's path, the Python version and every installed distribution's name and version.

Any change to any of them is a new key: the value is computed again. Only deterministic values are kept
(fixed seeds, no timing in the result); ``tests/test_fixture_cache.py`` holds a kept plan against one
computed afresh. A fresh clone computes everything (``.ci/run``); ``OPTCAL_TEST_CACHE=off``,
``pytest --cache-clear`` or ``-p no:cacheprovider`` computes everything too. The newest 64 are kept.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pickle
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from optcal.files.atomic_write import write_bytes_atomic

T = TypeVar("T")

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("optcal", "planners", "reports", "examples", "tests")
KEEP = 64
"""The values kept; older ones are removed."""


@functools.cache
def source_key() -> str:
    """The digest of this checkout's sources and inputs, its path, Python and the installed distributions."""
    return tree_digest(ROOT)


@functools.cache
def installed() -> str:
    """Every installed distribution's name and version, one a line."""
    return "\n".join(sorted(f"{d.metadata['Name']}=={d.version}" for d in importlib.metadata.distributions()))


def tree_digest(root: Path) -> str:
    """The digest of ``root``'s path and of every file of its folders (``__pycache__`` aside), with the
    Python version and every installed distribution's name and version."""
    h = hashlib.sha256()
    h.update(f"{root}\0{sys.version}\0{installed()}\0".encode())
    for folder in FOLDERS:
        for path in sorted((root / folder).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _store(config) -> Path | None:
    cache = getattr(config, "cache", None)
    if cache is None or os.environ.get("OPTCAL_TEST_CACHE", "").lower() == "off":
        return None
    return Path(cache.mkdir("optcal-fixtures"))


def cached(config, name: str, compute: Callable[[], T]) -> T:
    """``compute()``, or the value it gave under the same key (``name`` and :func:`source_key`)."""
    store = _store(config)
    if store is None:
        return compute()
    key = hashlib.sha256(f"{source_key()}\0{name}".encode()).hexdigest()[:32]
    path = store / f"{key}.pickle"
    try:
        return pickle.loads(path.read_bytes())
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, TypeError):
        pass  # not kept yet, or unreadable: computed
    value = compute()
    write_bytes_atomic(path, pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))  # the other worker reads all or none
    _prune(store)
    return value


def cached_folder(config, name: str, build: Callable[[Path], None], folder: Path) -> Path:
    """``folder`` as ``build(folder)`` fills it: built, or its files (paths and bytes) written back
    from the last build under the same key. What it writes must not name ``folder`` itself."""

    folder.mkdir(parents=True, exist_ok=True)

    def built() -> dict[str, bytes]:
        build(folder)
        return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}

    for rel, data in cached(config, name, built).items():
        path = folder / rel
        if not path.exists():  # (built here: already there)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
    return folder


def _prune(store: Path) -> None:
    """The newest :data:`KEEP` values kept (the other worker may be removing some at the same time)."""
    dated = []
    for p in store.glob("*.pickle"):
        try:
            dated.append((p.stat().st_mtime_ns, p))
        except FileNotFoundError:
            continue
    for _, old in sorted(dated)[:-KEEP]:
        old.unlink(missing_ok=True)
