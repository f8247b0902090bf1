"""Designs remembered within a process by the content of their inputs: a plan and the score of its poses against the same pool compute the comparison design once.

``optcal demo`` (and a Python session) plans a session and then scores it against
the same seeded pool: the score's optimised plan of the same size is the plan's own
greedy selection, certified bound and roundings, from bit-identical blocks.
:func:`remembered` keys a call by its function and a digest of its arguments
(arrays by dtype, shape and bytes; other values by ``repr``) and returns the stored
value of a repeated call (arrays copied, so a caller cannot change what is stored);
:func:`remembered_per_setup` keys by the setup object itself (alive, the same object:
a :class:`~optcal.files.setup_file.Setup` is immutable) and the other arguments. Only
the last :data:`MAX_ENTRIES` calls are kept. Across processes, :func:`remembered` calls are
also stored on disk (:mod:`~optcal.planners.design.design_store`: keyed by every input and the
code, ``OPTCAL_CACHE=off`` turns it off); :func:`remembered_per_setup` calls are not (a setup
is more than its arrays).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterable
from typing import Any, Concatenate, ParamSpec, TypeVar, cast

import numpy as np

from optcal.planners.design import design_store

__all__ = ["MAX_ENTRIES", "clear", "frozen", "remembered", "remembered_per_setup"]

MAX_ENTRIES = 16
_STORE: OrderedDict[tuple[object, ...], tuple[weakref.ref[Any] | None, object]] = OrderedDict()
# digests of frozen arrays by id (with a reference that says whether it is still that array)
_DIGESTS: dict[int, tuple[weakref.ref[np.ndarray], bytes]] = {}
_P = ParamSpec("_P")
_R = TypeVar("_R")
_S = TypeVar("_S")


def clear() -> None:
    """Forget every remembered call."""
    _STORE.clear()


def frozen(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a`` that owns its memory: the memo digests its content once (the
    selection's four calls on one pool's 7 MB of blocks: 10 ms each). Hand it only to calls that
    do not keep it, and never make it writeable again."""
    out = np.array(a, copy=True)
    out.flags.writeable = False
    _DIGESTS[id(out)] = (weakref.ref(out), _content_digest(out))
    while len(_DIGESTS) > MAX_ENTRIES:
        _DIGESTS.pop(next(iter(_DIGESTS)))
    return out


def _content_digest(a: np.ndarray) -> bytes:
    c = np.ascontiguousarray(a)
    h = hashlib.blake2b(f"array {c.dtype} {c.shape}".encode(), digest_size=16)
    h.update(c.view(np.uint8).reshape(-1).data)
    return h.digest()


def _array_digest(a: np.ndarray) -> bytes:
    """The content digest of an array: of a :func:`frozen` one, as it was made (only arrays made by
    :func:`frozen` are remembered; any other is digested at every call)."""
    if id(a) in _DIGESTS:
        ref, known = _DIGESTS[id(a)]
        if ref() is a and not a.flags.writeable:
            return known
    return _content_digest(a)


def _digest(values: Iterable[object]) -> str:
    h = hashlib.blake2b(digest_size=16)
    for v in values:
        h.update(_array_digest(v) if isinstance(v, np.ndarray) else repr(v).encode())
        h.update(b"|")
    return h.hexdigest()


def _fresh(value: _R) -> _R:
    return cast(_R, value.copy()) if isinstance(value, np.ndarray) else value


def _lookup(key: tuple[object, ...], compute: Callable[[], _R]) -> _R:
    if key in _STORE:
        _STORE.move_to_end(key)
        return _fresh(cast(_R, _STORE[key][1]))
    value = compute()
    _STORE[key] = (None, value)
    while len(_STORE) > MAX_ENTRIES:
        _STORE.popitem(last=False)
    return _fresh(value)


def remembered(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """``fn`` with its calls remembered by the content of every argument (in the process, and on
    disk unless the call has a wall-clock limit ``time_limit_s``)."""
    signature = inspect.signature(fn)
    name = f"{fn.__module__}.{fn.__qualname__}"

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        digest = _digest([*args, *sorted(kwargs.items())])
        timed = signature.bind(*args, **kwargs).arguments.get("time_limit_s") is not None

        def compute() -> _R:
            return design_store.fetch(name, digest, lambda: fn(*args, **kwargs), storable=not timed)

        return _lookup((fn.__module__, fn.__qualname__, digest), compute)

    return wrapper


def remembered_per_setup(
    *ignored: str,
) -> Callable[[Callable[Concatenate[_S, _P], _R]], Callable[Concatenate[_S, _P], _R]]:
    """``fn(setup, ...)`` with its calls remembered per setup object and the other arguments' content,
    the keyword arguments named in ``ignored`` (e.g. a progress callback) left out of the key."""

    def decorate(fn: Callable[Concatenate[_S, _P], _R]) -> Callable[Concatenate[_S, _P], _R]:
        @functools.wraps(fn)
        def wrapper(setup: _S, /, *args: _P.args, **kwargs: _P.kwargs) -> _R:
            kept = sorted((k, v) for k, v in kwargs.items() if k not in ignored)
            key = (fn.__module__, fn.__qualname__, id(setup), _digest([*args, *kept]))
            entry = _STORE.get(key)
            if entry is not None and (entry[0] is None or entry[0]() is not setup):  # another object at a freed one's address
                del _STORE[key]
            if key not in _STORE:
                value = fn(setup, *args, **kwargs)
                _STORE[key] = (weakref.ref(setup), value)
                while len(_STORE) > MAX_ENTRIES:
                    _STORE.popitem(last=False)
            _STORE.move_to_end(key)
            return _fresh(cast(_R, _STORE[key][1]))

        return wrapper

    return decorate
