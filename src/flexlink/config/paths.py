"""Output paths checked before any work starts (a long computation must not end in a traceback)."""

from __future__ import annotations

import os
from pathlib import Path


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """``path`` if it is, or can become, a writable directory; else ``ValueError`` naming ``option``.

    Nothing is created: the command creates the directory once it has results.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {path}: is a file, not a directory; choose a directory (it is created if missing)")
    parent = path
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(
            f"{option} {path}: {parent} is a file, so no directory can be made under it; choose another path"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: {parent} is not writable; choose a directory you can write to")
    return path


def check_output_file(path: str | Path, option: str) -> Path:
    """``path`` if a file can be written there; else ``ValueError`` naming ``option``."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a directory; give a file name")
    check_output_dir(path.parent if str(path.parent) else Path("."), option)
    return path
