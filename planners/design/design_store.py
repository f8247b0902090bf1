"""Designs stored on disk across processes, keyed by the content of every input and the code that computes them.

``optcal plan`` and a later ``optcal score`` of its poses (or a re-run of either) ask for
the same selection, certified bound and roundings of the same pool: the outer layer of
:func:`~optcal.planners.design.design_memo.remembered` reads what an earlier process
computed instead of computing it again (about 1.5 s of a plan or a score of 30 poses).
It is safe by construction:

- the key digests the function's name, every argument's content (arrays by dtype, shape and
  bytes, as the in-process memo does), the source of every module that computes a design
  (``planners/design/*.py`` and the core's information matrix) and the versions of Python,
  numpy, scipy, cvxpy and clarabel, on which the floating-point results depend: a changed
  input or code is another key, never a stale value;
- a value is written atomically (a temporary file in the folder, then renamed) as ``.npz``
  without pickles (arrays, and a JSON header for a :class:`~.design_bound.Bound`'s other
  fields) and read back bit for bit; a file that cannot be read is a miss;
- calls given a wall-clock limit (an argument ``time_limit_s`` other than None) are not
  stored: their value depends on the machine's load;
- ``OPTCAL_CACHE=off`` (or ``0``, ``no``, ``false``) turns it off (the tests run with it
  off); ``OPTCAL_CACHE_DIR`` names the folder (default ``$XDG_CACHE_HOME/optcal/designs``,
  else ``~/.cache/optcal/designs``). Entries are a few kB to 100 kB (a pool of 1e5: ~1 MB);
  the newest :data:`MAX_FILES` are kept, and deleting the folder is always safe.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import importlib.util
import json
import os
import sys
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

__all__ = ["MAX_FILES", "blas_kernels", "code_version", "enabled", "fetch", "folder", "source_digest", "stored"]

MAX_FILES = 256  # stored designs kept (the oldest removed beyond)

_R = TypeVar("_R")
_OFF = ("off", "0", "no", "false")
# dataclass results a stored file may name (nothing else is ever constructed from a file)
_CLASSES = {"Bound": "optcal.planners.design.design_bound"}


def enabled() -> bool:
    """Whether designs are stored (``OPTCAL_CACHE`` not off)."""
    return os.environ.get("OPTCAL_CACHE", "on").strip().lower() not in _OFF


def folder() -> Path:
    """Where designs are stored (``OPTCAL_CACHE_DIR``, else the user's cache folder)."""
    named = os.environ.get("OPTCAL_CACHE_DIR")
    if named:
        return Path(named)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "optcal" / "designs"


def source_digest(design_folder: Path) -> str:
    """Digest of the design modules' source (``design_folder/*.py`` and the core's information
    matrix) and of the numerical libraries' versions."""
    h = hashlib.blake2b(digest_size=16)
    sources = sorted(design_folder.glob("*.py"))
    core = importlib.util.find_spec("optcal.identification.design_information")
    if core is not None and core.origin:
        sources.append(Path(core.origin))
    for path in sources:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    from importlib import metadata  # lazily: 15 ms, and only a stored design's key needs it

    versions = [sys.version]
    for package in ("numpy", "scipy", "cvxpy", "clarabel"):
        try:
            versions.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{package} absent")
    versions += blas_kernels()
    h.update("\n".join(versions).encode())
    return h.hexdigest()


def blas_kernels() -> list[str]:
    """The loaded BLAS libraries' kind, kernel (the CPU architecture they chose) and thread count, once each
    (numpy's and scipy's OpenBLAS alike: the same whether scipy's is loaded yet or not)."""
    import threadpoolctl  # lazily: 3 ms, and the libraries' query 6 ms, only where a key is made

    found = {(i.get("internal_api"), i.get("architecture"), i.get("num_threads"))
             for i in threadpoolctl.threadpool_info() if i.get("user_api") == "blas"}
    return sorted(f"blas {api} {kernel} threads {threads}" for api, kernel, threads in found)


@functools.cache
def code_version() -> str:
    """:func:`source_digest` of this package's design modules (read once a process); "" when
    they cannot be read (then nothing is stored)."""
    try:
        return source_digest(Path(__file__).resolve().parent)
    except OSError:
        return ""


def _path(name: str, digest: str) -> Path:
    key = hashlib.blake2b(f"{name}|{digest}|{code_version()}".encode(), digest_size=20).hexdigest()
    return folder() / f"{key}.npz"


def stored(name: str, digest: str) -> bool:
    """Whether :func:`fetch` of ``name`` with arguments of ``digest`` would find a file (read or not)."""
    return enabled() and bool(code_version()) and _path(name, digest).is_file()


def fetch(name: str, digest: str, compute: Callable[[], _R], storable: bool = True) -> _R:
    """The stored value of ``name`` called with arguments of ``digest``, else ``compute()`` (then stored)."""
    if not (storable and enabled() and code_version()):
        return compute()
    path = _path(name, digest)
    value = _read(path)
    if value is None:
        value = compute()
        _write(path, value)
    return value


def _read(path: Path) -> Any:
    try:
        with np.load(path, allow_pickle=False) as f:
            header = json.loads(str(f["header"]))
            arrays = {k: f[k] for k in f.files if k != "header"}
        if header.get("kind") == "array":
            return arrays["value"]
        module = _CLASSES.get(header.get("class", ""))
        if module is None:
            return None
        for a in arrays.values():
            a.flags.writeable = False  # as the computed value's arrays (a Bound's weights) are
        return getattr(importlib.import_module(module), header["class"])(**header["fields"], **arrays)
    except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
        return None  # absent, partial or foreign: computed again


def _write(path: Path, value: object) -> None:
    if isinstance(value, np.ndarray):
        header: dict[str, Any] = {"kind": "array"}
        arrays = {"value": value}
    elif dataclasses.is_dataclass(value) and type(value).__name__ in _CLASSES:
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
        arrays = {k: v for k, v in fields.items() if isinstance(v, np.ndarray)}
        header = {"class": type(value).__name__, "fields": {k: v for k, v in fields.items() if k not in arrays}}
    else:
        return  # not a kind of value stored
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=".npz")
    except OSError:  # a read-only or full disk: the value is still returned, only not stored
        return
    try:
        with os.fdopen(fd, "wb") as f:
            payload: dict[str, Any] = {"header": np.array(json.dumps(header)), **arrays}
            np.savez(f, **payload)
        os.replace(tmp, path)
    except (OSError, TypeError, ValueError):  # a full disk, or a field json or npz cannot hold: not stored
        Path(tmp).unlink(missing_ok=True)
        return
    _prune(path.parent)


def _prune(where: Path) -> None:
    """Remove the oldest stored designs beyond :data:`MAX_FILES`."""
    try:
        stored = sorted(where.glob("*.npz"), key=lambda p: p.stat().st_mtime)
        for old in stored[: max(0, len(stored) - MAX_FILES)]:
            old.unlink(missing_ok=True)
    except OSError:  # another process removed one first
        pass
