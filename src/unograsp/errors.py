"""Errors shared by every command, and the one helper for missing extras."""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import ModuleType


class UsageError(Exception):
    """Bad input from the user (a wrong flag, an unreadable path, a malformed file).

    The CLI prints it as one line and exits with code 2.
    """


class MissingExtraError(UsageError):
    """An optional dependency is not installed."""


def require(module: str, extra: str) -> ModuleType:
    """Import an optional dependency or raise one clear error naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{module} is not installed ({exc.msg}); install it with: pip install 'unograsp[{extra}]'"
        ) from None


def check_file(path: str | os.PathLike, flag: str) -> Path:
    """``path`` as a Path when it is a file; otherwise a UsageError that says what it is instead."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a folder, expected a file")
    if not p.is_file():
        raise UsageError(f"{flag} {path}: no such file")
    return p


def check_folder(path: str | os.PathLike, flag: str) -> Path:
    """``path`` as a Path when it is a folder; otherwise a UsageError that says what it is instead."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {path}: is a file, expected a folder")
    if not p.is_dir():
        raise UsageError(f"{flag} {path}: no such folder")
    return p


def writable_folder(path: str | os.PathLike, flag: str) -> Path:
    """Create folder ``path`` (and its parents) or raise one clear UsageError why it cannot be."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {path}: is a file, expected a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{flag} {path}: cannot create the folder ({exc.strerror or exc})") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {path}: the folder is not writable")
    return p


def writable_file(path: str | os.PathLike, flag: str) -> Path:
    """Check that file ``path`` can be written (its folder is created); raise one clear UsageError if not."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a folder, expected a file")
    parent = p.parent
    if parent.exists() and not parent.is_dir():
        raise UsageError(f"{flag} {path}: {parent} is a file, not a folder")
    writable_folder(parent, flag)
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{flag} {path}: the file is not writable")
    return p
