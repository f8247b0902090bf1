"""A command's output files as one transaction: all produced, staged, moved into place, or nothing.

1. every file is produced in memory first (an error while producing leaves nothing);
2. the output folder is checked: it must be a folder (or not exist yet), every
   target a regular file (or absent) and none of them one of the command's
   inputs (a FIFO, a device or the measurements themselves are never replaced);
3. the lock of the output folder (:mod:`optcal.app.folder_lock`) keeps a second
   run out while this one writes; a lock its run no longer holds is taken over;
4. the files are written into a staging folder (created with the permissions
   the umask allows) and moved into place: a new output folder is staged beside
   itself and appears whole with one rename; an existing one (an empty mount
   point, a writable folder in a read-only parent) is staged inside itself,
   on its own file system, and filled with one rename per file; a failure or a
   signal (SIGINT, SIGTERM) before the moves leaves the output folder as it
   was, and the staging folder is removed;
5. files the same command's earlier run wrote into the folder that this run
   does not write (``add.csv`` of an earlier score, say) are removed, so a
   command's files never mix two of its runs; another command's files, and
   files of the user's, are left alone (the folder's manifest
   :mod:`optcal.app.output_manifest`).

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

from optcal.app.folder_lock import LOCK_NAME, folder_lock
from optcal.app.output_manifest import MANIFEST_NAME, manifest_text, read_manifest, stale_names
from optcal.errors import OutputError

__all__ = ["LOCK_NAME", "MANIFEST_NAME", "OutputSet", "write_output_set"]

OutputSet = dict  # file name (relative; may hold one sub-folder) -> str (UTF-8 text) or bytes
STAGING_PREFIX = ".optcal.staging-"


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


def _stale(out: Path, blocks, names, inputs) -> list[Path]:
    """Files this command's last run wrote into the folder that this run does not (never an input)."""
    stale = [out / n for n in stale_names(blocks, names)]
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
        parent = out.parent if str(out.parent) else Path(".")
        fresh = not out.exists() and owned
        (parent if fresh else out).mkdir(parents=True, exist_ok=True)
        with _signals_raise():
            # a new folder is staged beside it and appears with one rename; an existing one (perhaps a mount
            # point, perhaps in a read-only parent) is staged inside itself, on its own file system
            staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.staging-" if fresh else STAGING_PREFIX,
                                            dir=parent if fresh else out))
            try:
                os.chmod(staging, 0o777 & ~_umask())
                if fresh:
                    _stage(staging, {**data, MANIFEST_NAME: manifest_text({}, names).encode("utf-8")})
                    os.rename(staging, out)  # the whole set appears at once
                    return [out / n for n in names]
                _stage(staging, data)
                with folder_lock(out):
                    _move_into(out, staging, data, names, inputs, owned)
                return [out / n for n in names]
            finally:
                shutil.rmtree(staging, ignore_errors=True)
    except OSError as err:
        raise OutputError(os_error_words(err, err.filename or out)) from None


def _stage(staging: Path, data: dict) -> None:
    for name, content in data.items():
        path = staging / name
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            fh.write(content)
            fh.flush()
            os.fsync(fh.fileno())


def _move_into(out: Path, staging: Path, data: dict, names, inputs, owned: bool) -> None:
    """Under the folder's lock: remove this command's stale files, move the staged ones in, the manifest last."""
    blocks = read_manifest(out) if owned else {}
    for path in _stale(out, blocks, names, inputs) if owned else []:
        if path.is_file() and not path.is_symlink():
            path.unlink()
    for name in data:
        target = out / name
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / name, target)
    if owned:
        manifest = staging / MANIFEST_NAME
        manifest.write_text(manifest_text(blocks, names), encoding="utf-8")
        os.replace(manifest, out / MANIFEST_NAME)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
