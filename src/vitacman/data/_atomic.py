"""Atomic file output: write to `<name>.tmp` beside the target, then rename over it.

A file under its final name is therefore always complete. A killed process leaves at most a
`*.tmp` file, which never matches a final name and is overwritten by the next attempt.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def temp_path(path: Path) -> Path:
    """The temporary sibling of `path` that is renamed onto it on success."""
    return path.with_name(path.name + ".tmp")


def commit(tmp: Path, path: Path) -> None:
    """Flush `tmp` to disk and rename it onto `path` (atomic on one POSIX file system)."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically, creating parent folders."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        tmp.write_bytes(data)
        commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | os.PathLike, obj) -> Path:
    """Write `obj` as indented UTF-8 JSON to `path` atomically."""
    return write_bytes_atomic(path, (json.dumps(obj, indent=1) + "\n").encode("utf-8"))
