"""Reading an input file: every way it can fail becomes one line naming the file and the fix.

A missing file, a folder, a link loop, a name too long, no permission, a
file that is not UTF-8 text or larger than :data:`MAX_INPUT_BYTES` raise the
caller's error class (:class:`~optcal.errors.SetupError` for a setup or truth
file, :class:`~optcal.errors.DataError` for a CSV) with one line.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from optcal.errors import ArgumentError, OptcalError

__all__ = ["MAX_INPUT_BYTES", "PIECE_BYTES", "input_path", "input_text_pieces", "read_input_text"]

MAX_INPUT_BYTES = 2 * 1024**3  # 2 GiB: about 1e7 measured rows
PIECE_BYTES = 1 << 22  # bytes read (and decoded) at a time by input_text_pieces


def input_path(value: object, argument: str, expected: str = "a file") -> Path:
    """``value`` (a library call's ``argument``) as a path, or :class:`ArgumentError` naming what it must be.

    ``expected`` says what else the argument takes (``"a setup file (TOML) or a Setup"``): a dict,
    None or a number where a file is expected is the caller's mistake, said in one line, not a TypeError.
    """
    if isinstance(value, str | os.PathLike) and str(os.fspath(value)).strip():
        return Path(value)
    got = "an empty name" if isinstance(value, str | os.PathLike) else f"a {type(value).__name__}"
    raise ArgumentError(argument, f"must be {expected}, got {got}")


@contextlib.contextmanager
def _one_line_errors(p: Path, what: str, error: type[OptcalError]) -> Iterator[None]:
    """Every way reading ``p`` fails, as ``error`` with one line naming the file and the fix."""
    try:
        yield
    except FileNotFoundError:
        raise error(f"{what} not found: {p}") from None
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


def _check_file(p: Path, what: str, error: type[OptcalError]) -> None:
    size = p.stat().st_size
    if p.is_dir():
        raise error(f"{what} {p} is a folder; give the file inside it")
    if size > MAX_INPUT_BYTES:
        raise error(f"{what} {p} is {size / 1024**3:.1f} GiB, above the {MAX_INPUT_BYTES // 1024**3} GiB limit")


def _not_utf8(p: Path, what: str, error: type[OptcalError], byte: int) -> OptcalError:
    return error(f"{what} {p} is not UTF-8 text (byte {byte}); save it as UTF-8")


def read_input_text(
    path: str | Path, what: str, error: type[OptcalError], encoding: str = "utf-8"
) -> str:
    """The text of input file ``path`` (``what``: "setup file", "data file", ...), or ``error`` with one line."""
    p = Path(path)
    with _one_line_errors(p, what, error):
        _check_file(p, what, error)
        try:
            return p.read_text(encoding=encoding)
        except UnicodeDecodeError as err:
            raise _not_utf8(p, what, error, err.start) from None


def input_text_pieces(
    path: str | Path, what: str, error: type[OptcalError], encoding: str = "utf-8"
) -> Iterator[str]:
    """The text of input file ``path`` in pieces of a few MB, each ending after a newline: the file
    decoded (newlines as written), so its lines (``str.splitlines`` of each piece) are those of
    :func:`read_input_text`'s text, with its checks and one-line errors, without the whole file in
    memory at once (nor its bytes beside it).

    The file is checked and opened here; the pieces are read (and decoded) as they are taken.
    ``encoding``: ``"utf-8"`` or ``"utf-8-sig"`` (a byte-order mark at the start dropped).
    """
    p = Path(path)
    with _one_line_errors(p, what, error):
        _check_file(p, what, error)
        f = p.open("rb")
    return _pieces(f, p, what, error, encoding)


def _pieces(
    f: BinaryIO, p: Path, what: str, error: type[OptcalError], encoding: str
) -> Iterator[str]:
    offset, codec = 0, encoding
    with f, _one_line_errors(p, what, error):
        while data := f.read(PIECE_BYTES):
            if not data.endswith(b"\n"):
                data += f.readline()  # to the next newline (no UTF-8 sequence holds the byte 0x0a)
            try:
                text = data.decode(codec)
            except UnicodeDecodeError as err:
                raise _not_utf8(p, what, error, offset + err.start) from None
            offset += len(data)
            codec = "utf-8"  # a byte-order mark only at the start
            yield text
