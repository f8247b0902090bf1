"""Calls run in forked worker processes, their values returned here in order: independent work on every core.

A :class:`ForkedCalls` takes calls as soon as their inputs are known (:meth:`ForkedCalls.add`)
and forks workers for them at once, one core fewer than there are: this process goes on
computing meanwhile. :meth:`ForkedCalls.results` then runs calls here too, alongside the
workers, and returns the values in order. A value is the one a call in this process gives (the
same code on the same data, in a copy of this process); it travels back pickled.

The calls are shared one at a time, in the order they were added, through a counter in shared
memory: each worker takes the next call it knows (those added before it was forked), a newer
worker waits for a core until an older one has none left. Nothing runs in threads. Everything
runs here instead where forking is not available (Windows, macOS' default), on one core, or
inside a call itself (no nested forks). Reports draw their figures so
(:mod:`optcal.reports.figure_workers`); the planners share independent computations so.
"""

from __future__ import annotations

import os
import pickle
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Generic, TypeVar

__all__ = ["ForkedCalls", "available_cores", "busy_elsewhere", "call_all", "call_named", "idle_cores", "will_fork"]

K = TypeVar("K")
T = TypeVar("T")

_STOP = 1 << 30  # the counter after a failed call: nobody takes another
_in_call = False  # True while this process runs a call (in a worker, or here in results()): no nested forks


def available_cores() -> int:
    """The cores this process may run on, at most ``OPTCAL_CORES`` where that is set (a whole number >= 1:
    ``OPTCAL_CORES=1`` runs every call here, e.g. beside a robot's controller or parallel test workers)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        cores = os.cpu_count() or 1
    limit = os.environ.get("OPTCAL_CORES", "").strip()
    if not limit:
        return cores
    if not limit.isdigit() or int(limit) < 1:
        from optcal.errors import ArgumentError  # lazily: this module imports nothing of optcal otherwise

        raise ArgumentError("OPTCAL_CORES", f"must be a whole number >= 1 (or unset: every core), got {limit!r}")
    return min(cores, int(limit))


def idle_cores() -> int:
    """The available cores less those other work keeps busy now (:func:`busy_elsewhere`), at least 1:
    the processes a short batch of calls can keep busy without waiting for each other's core.
    A short batch split between more processes than there are idle cores costs more than it saves
    (the forks, the copies of the pages written while they run, the values sent back); long calls
    (the chaining's, the bounds, the figures) fork onto every available core, since a worker gains
    a share of a busy core too (:class:`ForkedCalls`' default)."""
    cores = available_cores()
    busy = busy_elsewhere()
    if busy is None:  # no instantaneous count here: the 1-minute load average, rounded
        try:
            busy = round(os.getloadavg()[0])
        except (AttributeError, OSError):  # not available either: every core counts as idle
            return cores
    return max(1, min(cores, cores - busy))


_LOADAVG = "/proc/loadavg"
_READS = 5  # reads of the runnable count: its smallest is the work that stays on a core


def busy_elsewhere() -> int | None:
    """The tasks running now besides this one: the smallest of a few reads of the kernel's count of
    runnable tasks (``/proc/loadavg``'s fourth field), this process's reading thread taken off; None
    where there is no such count (not Linux). Unlike the load average it does not lag: a benchmark's
    or a plan's own processes of the last minute, ended, do not count."""
    try:
        reads = []
        for _ in range(_READS):
            with open(_LOADAVG, "rb") as f:
                reads.append(int(f.read().split()[3].split(b"/")[0]))
    except (OSError, ValueError, IndexError):
        return None
    return max(0, min(reads) - 1)


def _forkable() -> bool:
    import multiprocessing  # here: a batch run in this process alone imports none of it (~10 ms)

    return "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon


def will_fork(workers: int | None = None) -> bool:
    """Whether a batch of ``workers`` processes (default: every available core) forks any: more than one,
    forking available, and not inside a call already. Callers that prepare work for other cores ask this."""
    return (available_cores() if workers is None else workers) > 1 and _forkable() and not _in_call


def _sendable(exc: BaseException) -> BaseException:
    """``exc``, or where it does not travel (pickle there and back) a RuntimeError with its text and traceback."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # anything unpicklable travels as text
        text = "".join(traceback.format_exception(exc))
        return RuntimeError(f"a forked worker failed: {type(exc).__name__}: {exc}\n{text}")


def _take(counter, known: int) -> int | None:
    """The next call's index, claimed, or None when it is not one of the ``known`` first (or a call failed)."""
    with counter.get_lock():
        i = int(counter.value)
        if i >= known:
            return None
        counter.value = i + 1
        return i


def _run_calls(calls: Sequence[Callable[[], Any]], counter, done: list) -> None:
    """Claim and run calls until none is left that this process knows; ``done`` gets ``(i, ok, value)``."""
    global _in_call
    _in_call = True
    try:
        while (i := _take(counter, len(calls))) is not None:
            try:
                done.append((i, True, calls[i]()))
            except Exception as exc:  # raised where the values are collected
                done.append((i, False, exc))
                with counter.get_lock():
                    counter.value = _STOP
    finally:
        _in_call = False


def _worker(calls: Sequence[Callable[[], Any]], counter, slots, conn) -> None:
    """A forked worker: wait for a core, run calls, send every value (blocking until it is collected)."""
    done: list = []
    with slots:
        _run_calls(calls, counter, done)
    conn.send([(i, ok, v if ok else _sendable(v)) for i, ok, v in done])
    conn.close()


def _received(process, receive, others: Sequence[Any]) -> list:
    """What a worker computed, once it has sent it. A worker that died first (killed, out of memory) is an
    error, this one or any of ``others`` (the batch's other processes: one may have died holding the
    core this one waits for)."""
    import multiprocessing.connection

    watched = {p.sentinel: p for p in others if p is not process}
    while True:
        ready = multiprocessing.connection.wait([receive, *watched])
        if receive in ready:
            break
        for sentinel in ready:
            dead = watched.pop(sentinel)
            if dead.exitcode:  # 0: it sent what it drew and ended
                raise RuntimeError(f"a forked worker ended (exit code {dead.exitcode}) before sending its values")
    try:
        done = receive.recv()
    except EOFError:
        process.join()
        raise RuntimeError(f"a forked worker ended (exit code {process.exitcode}) before sending its values") from None
    process.join()
    return done


class ForkedCalls(Generic[K, T]):
    """Calls started in forked workers as they are added, their values collected by :meth:`results`.

    ``workers``: the processes running calls at once (default: one per available core); while the
    caller computes, one fewer runs them in the background. Use as a context manager (or call :meth:`close`): the
    workers of a batch never collected are stopped.
    """

    def __init__(self, workers: int | None = None) -> None:
        self._cores = available_cores() if workers is None else max(1, workers)
        self._keys: list[K] = []
        self._calls: list[Callable[[], T]] = []
        self._forks = will_fork(self._cores)
        self._workers: list[tuple[Any, Any]] = []  # (process, receiving end)
        if self._forks:
            import multiprocessing

            ctx = multiprocessing.get_context("fork")
            self._ctx = ctx
            self._counter = ctx.Value("q", 0)
            self._slots = ctx.BoundedSemaphore(self._cores - 1)  # this process runs calls too, in results()

    def add(self, calls: Mapping[K, Callable[[], T]]) -> None:
        """Queue ``calls`` (key -> a call whose value pickles) and fork workers that know
        them: one a core but this process's, at most one a call (they share the calls through the counter)."""
        if not calls:
            return
        self._keys += list(calls)
        self._calls += list(calls.values())
        if self._forks:
            known = list(self._calls)
            for _ in range(min(self._cores - 1, len(calls))):
                receive, send = self._ctx.Pipe(duplex=False)
                process = self._ctx.Process(target=_worker, args=(known, self._counter, self._slots, send), daemon=True)
                process.start()
                send.close()
                self._workers.append((process, receive))

    def results(self) -> dict[K, T]:
        """Every call's value by its key, in the order added; the first failed call's error raised here."""
        done: list = []
        try:
            if self._forks:
                _run_calls(self._calls, self._counter, done)
                processes = [process for process, _ in self._workers]
                for process, receive in self._workers:
                    done += _received(process, receive, processes)
                    receive.close()
                self._workers = []
            else:
                done = [(i, True, call()) for i, call in enumerate(self._calls)]
        finally:
            self.close()
        values: dict[int, T] = {}
        for i, ok, value in sorted(done, key=lambda d: d[0]):
            if not ok:
                raise value
            values[i] = value
        return {self._keys[i]: values[i] for i in range(len(self._calls))}

    def close(self) -> None:
        """Stop the workers not yet collected (a batch given up: an error before :meth:`results`)."""
        for process, receive in self._workers:
            process.terminate()
            process.join()
            receive.close()
        self._workers = []

    def __enter__(self) -> ForkedCalls[K, T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def call_all(calls: Sequence[Callable[[], T]], workers: int | None = None) -> list[T]:
    """``[call() for call in calls]``, the calls shared between this process and forked workers, ``workers``
    processes in all (default: one per available core); each value must pickle (bytes do)."""
    return list(call_named(dict(enumerate(calls)), workers).values())


def call_named(calls: Mapping[K, Callable[[], T]], workers: int | None = None) -> dict[K, T]:
    """``{name: call() for name, call in calls.items()}``, run as :func:`call_all` runs them (in order).

    The processes share the calls one at a time, so many calls keep every core busy to their end.
    """
    batch: ForkedCalls[K, T] = ForkedCalls(min(len(calls), available_cores() if workers is None else workers) or 1)
    batch.add(calls)
    return batch.results()
