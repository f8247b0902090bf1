"""Designs remembered within a process by the content of their inputs: a plan and the score of its poses against the same pool compute the comparison design once.

``optcal demo`` (and a Python session) plans a session and then scores it against
the same seeded pool: the score's optimised plan of the same size is the plan's own
greedy selection, certified bound and roundings, from bit-identical blocks.
:func:`remembered` keys a call by its function and a digest of its arguments
(arrays by dtype, shape and bytes; other values by ``repr``) and returns the stored
value of a repeated call (arrays copied, so a caller cannot change what is stored);
:func:`remembered_per_setup` keys by the setup object itself (alive, the same object:
a :class:`~optcal.files.setup_file.Setup` is immutable) and the other arguments. Only
the last :data:`MAX_ENTRIES` calls are kept. Nothing is stored across processes.
"""

from __future__ import annotations

import functools
import hashlib
import weakref
from collections import OrderedDict

import numpy as np

__all__ = ["MAX_ENTRIES", "clear", "remembered", "remembered_per_setup"]

MAX_ENTRIES = 16
_STORE: OrderedDict = OrderedDict()


def clear() -> None:
    """Forget every remembered call."""
    _STORE.clear()


def _digest(values) -> str:
    h = hashlib.blake2b(digest_size=16)
    for v in values:
        if isinstance(v, np.ndarray):
            a = np.ascontiguousarray(v)
            h.update(f"array {a.dtype} {a.shape}".encode())
            h.update(a.view(np.uint8).reshape(-1).data)
        else:
            h.update(repr(v).encode())
        h.update(b"|")
    return h.hexdigest()


def _fresh(value):
    return value.copy() if isinstance(value, np.ndarray) else value


def _lookup(key, compute):
    if key in _STORE:
        _STORE.move_to_end(key)
        return _fresh(_STORE[key][1])
    value = compute()
    _STORE[key] = (None, value)
    while len(_STORE) > MAX_ENTRIES:
        _STORE.popitem(last=False)
    return _fresh(value)


def remembered(fn):
    """``fn`` with its calls remembered by the content of every argument."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        key = (fn.__module__, fn.__qualname__, _digest([*args, *sorted(kwargs.items())]))
        return _lookup(key, lambda: fn(*args, **kwargs))

    return wrapper


def remembered_per_setup(*ignored: str):
    """``fn(setup, ...)`` with its calls remembered per setup object and the other arguments' content,
    the keyword arguments named in ``ignored`` (e.g. a progress callback) left out of the key."""

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(setup, *args, **kwargs):
            kept = sorted((k, v) for k, v in kwargs.items() if k not in ignored)
            key = (fn.__module__, fn.__qualname__, id(setup), _digest([*args, *kept]))
            entry = _STORE.get(key)
            if entry is not None and entry[0]() is not setup:  # another object at a freed one's address
                del _STORE[key]
            if key not in _STORE:
                value = fn(setup, *args, **kwargs)
                _STORE[key] = (weakref.ref(setup), value)
                while len(_STORE) > MAX_ENTRIES:
                    _STORE.popitem(last=False)
            _STORE.move_to_end(key)
            return _fresh(_STORE[key][1])

        return wrapper

    return decorate
