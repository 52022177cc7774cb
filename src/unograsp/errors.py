"""Errors shared by every command, and the one helper for missing extras."""

from __future__ import annotations

import importlib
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
