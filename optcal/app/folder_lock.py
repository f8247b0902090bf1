"""The lock of an output folder: one optcal run writes into a folder at a time.

The lock is the file ``.optcal.lock`` in the folder, holding the writer's
process id (for the message only). Where the platform has ``flock``, the
lock is the kernel's lock on that file: it is held exactly as long as the
writing process lives, so a lock file left by a run that crashed, or whose
process id now belongs to an unrelated process, is taken over at once. Without
``flock`` (Windows) the process id decides: a lock whose process is gone is
taken over.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path

from optcal.errors import OutputError

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]  # no flock: the lock file alone

__all__ = ["LOCK_NAME", "folder_lock"]

LOCK_NAME = ".optcal.lock"


def _pid_in(path: Path) -> int:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 0


def _busy(out: Path, path: Path, pid: int) -> OutputError:
    who = f"process {pid}" if pid else "another process"
    return OutputError(
        f"{out}: another optcal run ({who}) is writing into this folder (lock {path}); "
        "wait for it, or choose another --out"
    )


@contextmanager
def folder_lock(out: Path):
    """Hold the lock of folder ``out`` (which must exist) while the block runs; :class:`OutputError` when
    another live run holds it."""
    path = out / LOCK_NAME
    if fcntl is None:  # pragma: no cover - Windows
        with _pid_lock(out, path):
            yield
        return
    for _ in range(3):
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _busy(out, path, _pid_in(path)) from None
        try:  # the file may have been removed and made anew by the run that just finished
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    else:  # pragma: no cover - a race lost three times
        raise OutputError(f"{out}: cannot take the lock {path}; choose another --out")
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        try:
            path.unlink(missing_ok=True)
        finally:
            os.close(fd)  # releases the kernel's lock


def _pid_alive(pid: int) -> bool:  # pragma: no cover - Windows
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


@contextmanager
def _pid_lock(out: Path, path: Path):  # pragma: no cover - Windows
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pid = _pid_in(path)
            if pid and pid != os.getpid() and _pid_alive(pid):
                raise _busy(out, path, pid) from None
            path.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{os.getpid()}\n")
        break
    else:
        raise OutputError(f"{out}: cannot take the lock {path}; choose another --out")
    try:
        yield
    finally:
        path.unlink(missing_ok=True)
