"""Reading an input file: every way it can fail becomes one line naming the file and the fix.

A missing file, a folder, a link loop, a name too long, no permission, a
file that is not UTF-8 text or larger than :data:`MAX_INPUT_BYTES` raise the
caller's error class (:class:`~optcal.errors.SetupError` for a setup or truth
file, :class:`~optcal.errors.DataError` for a CSV) with one line.
"""

from __future__ import annotations

import errno
from pathlib import Path

from optcal.errors import OptcalError

__all__ = ["MAX_INPUT_BYTES", "read_input_text"]

MAX_INPUT_BYTES = 2 * 1024**3  # 2 GiB: about 1e7 measured rows


def read_input_text(
    path: str | Path, what: str, error: type[OptcalError], encoding: str = "utf-8"
) -> str:
    """The text of input file ``path`` (``what``: "setup file", "data file", ...), or ``error`` with one line."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if p.is_dir():
            raise error(f"{what} {p} is a folder; give the file inside it")
        if size > MAX_INPUT_BYTES:
            raise error(f"{what} {p} is {size / 1024**3:.1f} GiB, above the {MAX_INPUT_BYTES // 1024**3} GiB limit")
        return p.read_text(encoding=encoding)
    except FileNotFoundError:
        raise error(f"{what} not found: {p}") from None
    except UnicodeDecodeError as err:
        raise error(f"{what} {p} is not UTF-8 text (byte {err.start}); save it as UTF-8") from None
    except OSError as err:
        fixes = {
            errno.ELOOP: "the path is a loop of symbolic links: fix the link",
            errno.ENAMETOOLONG: "the name is too long: use a shorter path",
            errno.EACCES: "no permission to read it: check its permissions",
            errno.EISDIR: "it is a folder: give the file inside it",
            errno.ENOTDIR: "a part of the path is a file, not a folder",
        }
        fix = fixes.get(err.errno or 0, "check the path")
        raise error(f"cannot read {what} {p}: {err.strerror}; {fix}") from None
