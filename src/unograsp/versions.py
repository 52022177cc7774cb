"""Versions of the packages behind an output, recorded beside it by every command (one definition)."""

from __future__ import annotations

import platform
from collections.abc import Iterable
from importlib import metadata


def versions(packages: Iterable[str], with_missing: bool = True) -> dict[str, str | None]:
    """``{"python": "3.11.9", package: version, ...}`` of installed distributions.

    Args:
        packages: distribution names ("numpy", "opencv-python-headless", ...).
        with_missing: a package that is not installed maps to None; False leaves it out.
    """
    out: dict[str, str | None] = {"python": platform.python_version()}
    for pkg in packages:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            if with_missing:
                out[pkg] = None
    return out
