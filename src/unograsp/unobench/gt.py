"""The one GT file reader (``{split}_GT.json``), kept light: `unograsp eval` reads GT through it without numpy."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from unograsp.unobench.layout import UnoBenchError


def read_gt(path: str | Path) -> list[dict[str, Any]]:
    """A GT file (``{split}_GT.json``: a JSON array of GT rows, spec §4); the one GT reader.

    Raises:
        UnoBenchError: the file is missing, a folder, not JSON or not an array (the message names it).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a UTF-8 BOM (some editors write one) is accepted
    except FileNotFoundError:
        raise UnoBenchError(f"GT file not found: {path}") from None
    except IsADirectoryError:
        raise UnoBenchError(f"GT path is a directory, expected a file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UnoBenchError(f"cannot read GT file {path}: {exc}") from None
    try:
        rows = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UnoBenchError(f"GT file {path}: corrupt JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise UnoBenchError(f"GT file {path}: corrupt JSON (nested too deeply)") from None
    if not isinstance(rows, list):
        raise UnoBenchError(f"GT file {path}: expected a JSON array of GT rows, found {type(rows).__name__}")
    return rows
