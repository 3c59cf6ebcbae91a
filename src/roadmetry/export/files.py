# SPDX-License-Identifier: BSD-3-Clause
"""Outputs are written under a temporary name and renamed into place when complete.

An existing output is refused unless ``overwrite`` is set; inputs are never touched;
a failed run leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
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


@contextlib.contextmanager
def atomic_file(path, *, overwrite: bool = False, fresh: bool = False):
    """Yield a temporary path beside ``path`` (with its extension, for writers that go by
    it); rename it to ``path`` on success. ``fresh``: the temporary path does not exist
    yet (for writers that must create their file themselves, such as GDAL's)."""
    path = check_output(path, overwrite=overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix,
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
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp-dir", dir=path.parent))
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
