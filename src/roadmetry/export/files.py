# SPDX-License-Identifier: BSD-3-Clause
"""Outputs are written under a temporary name and renamed into place when complete.

An existing output is refused unless ``overwrite`` is set; inputs are never touched;
a failed run leaves nothing behind. A run killed before it could clean up leaves its
temporary names (``.NAME.HOST-PID.*.tmp*``); the next write to the same name removes those
whose process is gone (or, from another host, that are older than :data:`STALE_AFTER_S`).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import tempfile
import time
from pathlib import Path

from roadmetry.errors import OutputError


def check_output(path, *, overwrite: bool = False, inputs=()) -> Path:
    """Validate an output path before any work is done."""
    path = Path(path)
    for item in inputs:
        if item is not None and Path(item).exists() and path.exists() and \
                Path(item).resolve() == path.resolve():
            raise OutputError(f"{path}: the output would replace an input; choose another name")
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: exists; pass --overwrite to replace it or choose another name")
    parent = next((p for p in path.parents if p.exists()), Path("."))
    if not parent.is_dir():
        raise OutputError(f"{path}: {parent} is a file, not a folder; choose another output")
    return path


#: Age after which another host's leftover temporary output is removed, s.
STALE_AFTER_S = 24 * 3600.0
_HOST = re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname())[:40] or "host"


def temp_prefix(path: Path) -> str:
    return f".{path.name}.{_HOST}-{os.getpid()}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def remove_leftovers(path, *, now: float | None = None) -> list[Path]:
    """Remove the temporary outputs for ``path`` that killed runs left beside it: those
    of a process of this host that no longer runs, and any older than
    :data:`STALE_AFTER_S`. Returns what was removed."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    now = time.time() if now is None else now
    pattern = re.compile(re.escape(f".{path.name}.") + r"(?:(?P<host>[A-Za-z0-9_-]+)-"
                         r"(?P<pid>\d+)\..*\.tmp.*|old-(?P<old>\d+))$")
    removed = []
    for item in path.parent.iterdir():
        m = pattern.match(item.name)
        if m is None:
            continue
        pid = int(m["pid"] or m["old"])
        ours = m["old"] is not None or m["host"] == _HOST
        try:
            age = now - item.lstat().st_mtime
        except OSError:
            continue
        if (ours and pid != os.getpid() and not _alive(pid)) or age > STALE_AFTER_S:
            if item.is_dir() and not item.is_symlink():
                shutil.rmtree(item, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    item.unlink()
            removed.append(item)
    return removed


@contextlib.contextmanager
def atomic_file(path, *, overwrite: bool = False, fresh: bool = False):
    """Yield a temporary path beside ``path`` (with its extension, for writers that go by
    it); rename it to ``path`` on success. ``fresh``: the temporary path does not exist
    yet (for writers that must create their file themselves, such as GDAL's)."""
    path = check_output(path, overwrite=overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_leftovers(path)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path), suffix=".tmp" + path.suffix,
                               dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    if fresh:
        tmp.unlink()
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextlib.contextmanager
def atomic_dir(path, *, overwrite: bool = False):
    """Yield a temporary folder beside ``path``; move it to ``path`` on success."""
    path = check_output(path, overwrite=overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_leftovers(path)
    tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(path), suffix=".tmp-dir", dir=path.parent))
    try:
        yield tmp
        if path.exists():
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
            os.replace(tmp, path)
            if old.is_dir():
                shutil.rmtree(old)
            else:
                old.unlink()
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
