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


def install_hint(extra: str) -> str:
    """The one way every message says how to install an extra: the set-up script, or pip with the pins."""
    return (f"bash scripts/setup.sh --dev (every extra), or pip install -c scripts/constraints.txt "
            f"-e '.[{extra}]' in the repository")


def require(module: str, extra: str) -> ModuleType:
    """Import an optional dependency or raise one clear error naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(f"{module} is not installed ({exc.msg}); install it with: {install_hint(extra)}") from None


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


def writable_folder(path: str | os.PathLike, flag: str, create: bool = True, shown: str | None = None) -> Path:
    """Check that folder ``path`` can be made and written, before any work; raise one clear UsageError if not.

    Missing folders are created to find out (a test file is written and
    removed); with ``create=False`` the ones this made are removed again, so a
    refused run leaves nothing behind. Trying is the only check that holds for
    root and for read-only or virtual file systems.
    """
    import tempfile

    p = Path(path)
    shown = shown or str(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {shown}: " + (f"{p} is a file, not a folder" if shown != str(path)
                                               else "is a file, expected a folder"))
    made: list[Path] = []
    q = p
    while not q.exists() and q != q.parent:
        made.append(q)
        q = q.parent
    if q.exists() and not q.is_dir():
        raise UsageError(f"{flag} {shown}: {q} is a file, not a folder")
    try:
        for d in reversed(made):
            d.mkdir()
        fd, probe = tempfile.mkstemp(dir=p, prefix=".unograsp-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(f"{flag} {shown}: cannot write there ({exc.strerror or exc})") from None
    finally:
        if not create:
            for d in made:
                try:
                    d.rmdir()
                except FileNotFoundError:
                    continue  # never made (the failure came first)
                except OSError:
                    break
    return p


def writable_file(path: str | os.PathLike, flag: str, create: bool = True) -> Path:
    """Check that file ``path`` can be written (its folder is made unless ``create`` is False); UsageError if not."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a folder, expected a file")
    writable_folder(p.parent, flag, create=create, shown=str(path))
    if p.exists():
        try:
            with p.open("ab"):
                pass
        except OSError as exc:
            raise UsageError(f"{flag} {path}: cannot write it ({exc.strerror or exc})") from None
    return p
