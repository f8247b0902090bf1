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
is more than its arrays). :class:`Started` computes remembered calls on another core (a forked
worker) while the caller goes on, and remembers their values here when they come back.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Concatenate, Generic, ParamSpec, TypeVar, cast

import numpy as np

from optcal.errors import ArgumentError
from optcal.planners.design import design_store

__all__ = ["MAX_ENTRIES", "Started", "clear", "frozen", "remembered", "remembered_per_setup"]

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
    do not keep it, and never make it writeable again. An array made by :func:`frozen` is returned as it is."""
    if _frozen_digest(a) is not None:
        return a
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


def _frozen_digest(a: np.ndarray) -> bytes | None:
    """The digest :func:`frozen` made of ``a``, None where ``a`` is not an array it made (or made writeable)."""
    ref, known = _DIGESTS.get(id(a), (None, None))
    return known if ref is not None and ref() is a and not a.flags.writeable else None


def _array_digest(a: np.ndarray) -> bytes:
    """The content digest of an array: of a :func:`frozen` one, as it was made (only arrays made by
    :func:`frozen` are remembered; any other is digested at every call)."""
    known = _frozen_digest(a)
    return _content_digest(a) if known is None else known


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


def _key(fn: Callable[..., object], args: tuple[object, ...], kwargs: Mapping[str, object]) -> tuple[object, ...]:
    return (fn.__module__, fn.__qualname__, _digest([*args, *sorted(kwargs.items())]))


def _stored_as(key: tuple[object, ...]) -> tuple[str, str]:
    """``(name, digest)`` of a call's key in the disk store (:func:`~.design_store.fetch`)."""
    return f"{key[0]}.{key[1]}", str(key[2])


def remembered(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """``fn`` with its calls remembered by the content of every argument (in the process, and on
    disk unless the call has a wall-clock limit ``time_limit_s``)."""
    signature = inspect.signature(fn)

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        key = _key(fn, args, kwargs)
        timed = signature.bind(*args, **kwargs).arguments.get("time_limit_s") is not None

        def compute() -> _R:
            return design_store.fetch(*_stored_as(key), lambda: fn(*args, **kwargs), storable=not timed)

        return _lookup(key, compute)

    _REMEMBERED.add(wrapper)
    return wrapper


_REMEMBERED: weakref.WeakSet[Callable[..., object]] = weakref.WeakSet()  # the functions remembered() made


def _as_computed(value: _R) -> _R:
    """A value back from a worker (pickled) as the computed one is: a dataclass's arrays read-only
    (a :class:`~.design_bound.Bound`'s weights), as the disk store reads them back too."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            a = getattr(value, f.name)
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
    return value


_Call = tuple[Callable[..., _R], tuple[object, ...], dict[str, object]]
"""A call of a :func:`remembered` function: ``(fn, args, kwargs)``."""


class Started(Generic[_R]):
    """Calls of :func:`remembered` functions started on another core, their values taken by :meth:`value`.

    ``Started({"bound": (d_optimal_bound, (blocks, k), {"F0": F0})})`` forks a worker
    (:class:`optcal.forked_calls.ForkedCalls`) for the calls this process has not remembered;
    the caller goes on meanwhile (:meth:`add` starts more: they run after the first ones, on the
    same other core). :meth:`value` waits for them all and returns the value the call here
    gives, bit for bit (the same code on the same data in a copy of this process, pickled back,
    its arrays read-only as a computed value's), and remembers each here as a call here would
    (later calls, e.g. a score after a plan, find them). On one core, where forking is not
    available, or inside a forked call, the calls run here in :meth:`value`. Whichever process runs a
    call stores its value on disk as a call here would (the store writes atomically, one file per
    key, so a value stored twice is the same file). Use as a context manager: a worker never collected
    is stopped.
    """

    def __init__(self, calls: Mapping[str, _Call[_R]] | None = None) -> None:
        self._keys: dict[str, tuple[object, ...]] = {}
        self._values: dict[str, _R] = {}
        self._batch: Any = None  # a ForkedCalls once a call is started
        self._here: dict[str, Callable[[], _R]] = {}  # named, run here when asked for
        self._collected = False
        self.add(calls or {})

    def add(self, calls: Mapping[str, _Call[_R]], in_process: bool = False) -> None:
        """Start ``calls`` (name -> ``(fn, args, kwargs)``), those not remembered here yet; with
        ``in_process``, only name them: each runs here when its value is asked for (code that must
        not run in a forked child, e.g. a solver with its own thread pool). A call stored on disk
        is read here too, when asked for (reading a file costs less than forking a worker)."""
        if self._collected:
            raise RuntimeError("Started.add after Started.value: start every call before taking a value")
        todo = {}
        for name, (fn, args, kwargs) in calls.items():
            if fn not in _REMEMBERED or name in self._keys:
                raise ArgumentError("calls", f"{name!r}: not a remembered() function, or a name started already")
            self._keys[name] = key = _key(fn.__wrapped__, args, kwargs)  # type: ignore[attr-defined]
            if key in _STORE:  # remembered here already: nothing to start
                self._values[name] = _lookup(key, _no_value)
            elif in_process or design_store.stored(*_stored_as(key)):  # (a timed call is never stored)
                self._here[name] = functools.partial(fn, *args, **kwargs)
            else:
                todo[name] = functools.partial(fn, *args, **kwargs)
        if todo:
            if self._batch is None:
                from optcal.forked_calls import ForkedCalls  # lazily: multiprocessing (15 ms) only where used

                self._batch = ForkedCalls()
            self._batch.add(todo)

    def value(self, name: str) -> _R:
        """The value of the call ``name`` (waits for the started calls the first time)."""
        if name not in self._keys:
            raise ArgumentError("name", f"{name!r} was not started (started: {', '.join(self._keys) or 'none'})")
        if not self._collected:
            self._collected = True
            if self._batch is not None:
                for got, v in self._batch.results().items():
                    self._values[got] = _lookup(self._keys[got], functools.partial(_as_computed, v))
        if name in self._here:
            self._values[name] = self._here.pop(name)()  # the remembered call itself
        return _fresh(self._values[name])

    def close(self) -> None:
        """Stop a worker never collected (the caller gave up: an error before :meth:`value`)."""
        if self._batch is not None:
            self._batch.close()

    def __enter__(self) -> Started[_R]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _no_value() -> Any:
    raise AssertionError("called only for a key in the memo")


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
