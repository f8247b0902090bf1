"""Atomic file output: write to a temporary file beside the target, then rename.

A reader never sees a half-written file, and an error while producing the
content leaves any earlier file untouched.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from optcal.files.json_document import JsonValue

__all__ = ["write_json_atomic", "write_text_atomic"]


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (creating parent folders)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def json_text(obj: JsonValue) -> str:
    """``obj`` as indented JSON text (full-precision floats; NaN refused: use null)."""
    return json.dumps(obj, indent=2, allow_nan=False, ensure_ascii=False) + "\n"


def write_json_atomic(path: str | Path, obj: JsonValue) -> Path:
    """Write ``obj`` as JSON (:func:`json_text`) atomically."""
    return write_text_atomic(path, json_text(obj))
