"""A command's output files as one transaction: all produced, staged, moved into place, or nothing.

1. every file is produced in memory first (an error while producing leaves nothing);
2. the output folder is checked: it must be a folder (or not exist yet), every
   target a regular file (or absent) and none of them one of the command's
   inputs (a FIFO, a device or the measurements themselves are never replaced);
3. a lock file in the output folder (``.optcal.lock``, holding the process id)
   keeps a second run out while this one writes; a lock whose process is gone
   is taken over;
4. the files are written into a staging folder beside the output folder
   (created with the permissions the umask allows) and moved into place: the
   whole folder with one rename when the output folder is new, else one rename
   per file; a failure or a signal (SIGINT, SIGTERM) before the moves leaves
   the output folder as it was, and the staging folder is removed;
5. files an earlier optcal run wrote into the folder that this run does not
   write (``add.csv`` of an earlier score, say) are removed, so a folder never
   mixes two runs: the folder's manifest ``.optcal-manifest`` lists what the
   last run wrote. Other files in the folder are left alone.

Every OS error is raised as :class:`~optcal.errors.OutputError` naming the
path and the fix.
"""

from __future__ import annotations

import errno
import os
import shutil
import signal
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

from optcal.errors import OutputError

__all__ = ["LOCK_NAME", "MANIFEST_NAME", "OutputSet", "write_output_set"]

OutputSet = dict  # file name (relative; may hold one sub-folder) -> str (UTF-8 text) or bytes
LOCK_NAME = ".optcal.lock"
MANIFEST_NAME = ".optcal-manifest"


def _as_bytes(content) -> bytes:
    return content.encode("utf-8") if isinstance(content, str) else bytes(content)


def os_error_words(err: OSError, path) -> str:
    """One line for an OS error on ``path``: what happened and what to do."""
    fixes = {
        errno.ENOSPC: "free some space or write elsewhere",
        errno.EDQUOT: "free some space or write elsewhere",
        errno.EACCES: "check the permissions or write elsewhere",
        errno.EPERM: "check the permissions or write elsewhere",
        errno.EROFS: "the file system is read-only: write elsewhere",
        errno.ENAMETOOLONG: "use a shorter name",
        errno.ELOOP: "the path is a loop of symbolic links: fix the link",
        errno.ENOTDIR: "a part of the path is a file, not a folder",
        errno.EISDIR: "it is a folder: give a file",
    }
    what = err.strerror or type(err).__name__
    return f"{path}: {what}; {fixes.get(err.errno or 0, 'check the path')}"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextmanager
def _lock(out: Path):
    path = out / LOCK_NAME
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or "0")
            except (OSError, ValueError):
                pid = 0
            if pid and pid != os.getpid() and _pid_alive(pid):
                raise OutputError(
                    f"{out}: another optcal run (process {pid}) is writing into this folder (lock {path}); "
                    "wait for it, or choose another --out"
                ) from None
            path.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{os.getpid()}\n")
        break
    else:  # pragma: no cover - a race lost twice
        raise OutputError(f"{out}: cannot take the lock {path}; choose another --out")
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


@contextmanager
def _signals_raise():
    """SIGTERM raises (like SIGINT's KeyboardInterrupt) so that ``finally`` blocks clean up."""

    def stop(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        old = signal.signal(signal.SIGTERM, stop)
    except ValueError:  # not the main thread: no handler to install
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _check_targets(out: Path, names, inputs) -> None:
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder; --out must be a folder (new or existing)")
    for name in names:
        rel = Path(name)
        if rel.is_absolute() or ".." in rel.parts or not rel.parts:
            raise OutputError(f"{name!r}: an output file must lie inside the output folder")
        target = out / rel
        if target.is_symlink() or (target.exists() and not stat.S_ISREG(target.stat().st_mode)):
            raise OutputError(
                f"{target}: exists and is not a regular file (a link, a FIFO, a device or a folder); "
                "remove it or choose another --out"
            )
        for source in inputs:
            if source is not None and (_same_file(target, Path(source)) or target.resolve() == Path(source).resolve()):
                raise OutputError(
                    f"{target}: is one of this command's inputs ({source}) and would be overwritten; "
                    "choose another --out"
                )


def _stale(out: Path, names, inputs) -> list[Path]:
    """Files the folder's last optcal run wrote that this one does not (never an input)."""
    manifest = out / MANIFEST_NAME
    try:
        earlier = [line for line in manifest.read_text(encoding="utf-8").splitlines() if line]
    except (OSError, UnicodeDecodeError):
        return []
    keep = set(names) | {MANIFEST_NAME}
    stale = [out / n for n in earlier if n not in keep and ".." not in Path(n).parts and not Path(n).is_absolute()]
    return [p for p in stale if not any(s is not None and _same_file(p, Path(s)) for s in inputs)]


def write_output_set(out_dir, files: OutputSet, inputs=(), owned: bool = True) -> list[Path]:
    """Write ``files`` into ``out_dir`` as one transaction (see the module docstring); returns the paths.

    ``inputs``: the command's input files, which no output may replace. ``owned``: the
    folder is the command's output folder (a manifest is kept and an earlier run's files
    that this run does not write are removed); False for a single file written into a
    folder of the user's (``optcal simulate --out FILE``): nothing else there is touched.
    """
    out = Path(out_dir)
    names = list(files)
    try:
        _check_targets(out, names, inputs)
        data = {name: _as_bytes(content) for name, content in files.items()}
        if owned:
            data[MANIFEST_NAME] = ("\n".join(names) + "\n").encode("utf-8")
        parent = out.parent if str(out.parent) else Path(".")
        parent.mkdir(parents=True, exist_ok=True)
        with _signals_raise():
            staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.staging-", dir=parent))
            try:
                os.chmod(staging, 0o777 & ~_umask())
                for name, content in data.items():
                    path = staging / name
                    path.parent.mkdir(parents=True, exist_ok=True)
                    with open(path, "wb") as fh:
                        fh.write(content)
                        fh.flush()
                        os.fsync(fh.fileno())
                if not out.exists() and owned:
                    os.rename(staging, out)  # the whole set appears at once
                    return [out / n for n in names]
                out.mkdir(parents=True, exist_ok=True)
                with _lock(out):
                    for path in _stale(out, names, inputs) if owned else []:
                        if path.is_file() and not path.is_symlink():
                            path.unlink()
                    for name in data:
                        target = out / name
                        target.parent.mkdir(parents=True, exist_ok=True)
                        os.replace(staging / name, target)
                return [out / n for n in names]
            finally:
                shutil.rmtree(staging, ignore_errors=True)
    except OSError as err:
        raise OutputError(os_error_words(err, err.filename or out)) from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
