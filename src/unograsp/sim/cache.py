"""The on-disk cache for prepared assets (shrunk textures, re-exported meshes, indexes).

Everything in it is derived deterministically from installed packages, so it
can be deleted at any time; workers write through a temporary file and an
atomic rename, so several processes can fill it at once.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_dir() -> Path:
    """``$UNOGRASP_CACHE`` or ``~/.cache/unograsp`` (created).

    Raises:
        UsageError: the folder cannot be created (one line, naming UNOGRASP_CACHE).
    """
    from unograsp.errors import UsageError

    root = Path(os.environ.get("UNOGRASP_CACHE") or Path.home() / ".cache" / "unograsp")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"asset cache {root}: cannot create it ({exc.strerror or exc}); "
                         "set UNOGRASP_CACHE to a writable folder") from None
    return root


def check_cache_writable() -> Path:
    """The cache folder, after checking that a file can be written there (a run checks this first)."""
    from unograsp.errors import writable_folder

    return writable_folder(cache_dir(), "asset cache (UNOGRASP_CACHE)")


def file_key(path: str | os.PathLike, *extra: object) -> str:
    """A short hash naming a derived file: the source path, size, mtime and settings."""
    st = os.stat(path)
    text = "|".join([str(Path(path).resolve()), str(st.st_size), str(int(st.st_mtime)), *map(str, extra)])
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
