"""Readers for the files evaluation consumes (spec §4), all forgiving by design.

A broken line or a record without its join key is counted, never raised:
one bad line in a 10,000-line prediction file must not hide the other 9,999.
Only a file that cannot be opened at all (or a GT file that is not a JSON
array) raises :class:`~unograsp.errors.UsageError`.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError
from unograsp.unobench.masks import MaskLoader  # noqa: F401 - the one instance-map loader, read here by evaluation

_IMAGE_ID_RE = re.compile(r"image_(\d+)", re.IGNORECASE)


@dataclass
class Loaded:
    """Records read from a file plus what could not be read.

    Attributes:
        records: the parsed JSON objects, in file order.
        malformed: number of lines that were not a JSON object.
        examples: up to three short descriptions of malformed lines ("line 7: ...").
    """

    records: list[dict[str, Any]] = field(default_factory=list)
    malformed: int = 0
    examples: list[str] = field(default_factory=list)

    def bad(self, where: str) -> None:
        self.malformed += 1
        if len(self.examples) < 3:
            self.examples.append(where)


def _read_text(path: str | Path, what: str) -> str:
    try:
        return Path(path).read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise UsageError(f"{what} file not found: {path}") from None
    except IsADirectoryError:
        raise UsageError(f"{what} path is a directory, expected a file: {path}") from None
    except OSError as exc:
        raise UsageError(f"cannot read {what} file {path}: {exc.strerror or exc}") from None


def image_id_of(record: dict[str, Any]) -> int | None:
    """The record's image id: ``image_id``, else the number in ``image_...`` of its image path.

    This is the released tools' fallback; ``image`` may be a string or a list
    of paths (VQA records carry a one-element list).
    """
    value = record.get("image_id")
    if type(value) is int:  # the common case, first
        return value
    if value is None:
        image = record.get("image")
        if isinstance(image, list) and image:
            image = image[0]
        m = _IMAGE_ID_RE.search(image) if isinstance(image, str) else None
        value = m.group(1) if m else None
    if value is None or isinstance(value, bool):
        return None
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an id of Infinity
        return None


def as_int(value: Any) -> int | None:
    """``int(value)`` for ints and integer strings/floats, else ``None`` (bools are not ids)."""
    if type(value) is int:
        return value
    if isinstance(value, bool):
        return None
    if isinstance(value, float) and not value.is_integer():
        return None
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):
        return None


def load_gt(path: str | Path) -> list[dict[str, Any]]:
    """Read the released GT file: a JSON array of GT rows (spec §4).

    Raises:
        UsageError: the file is missing, unreadable, not JSON or not an array.
    """
    from unograsp.unobench.reader import read_gt  # the benchmark's one GT reader

    return read_gt(path)


def _records_from_text(text: str) -> Loaded:
    loaded = Loaded()
    stripped = text.lstrip()
    if stripped.startswith("["):
        # A JSON list (the challenge allows it); a broken list is one bad "line".
        try:
            items = json.loads(stripped)
        except json.JSONDecodeError as exc:
            loaded.bad(f"JSON list: {exc.msg} at line {exc.lineno}")
            return loaded
        for i, item in enumerate(items):
            if isinstance(item, dict):
                loaded.records.append(item)
            else:
                loaded.bad(f"item {i}: not a JSON object")
        return loaded
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            item = json.loads(line)
        except json.JSONDecodeError:
            loaded.bad(f"line {lineno}: not valid JSON")
            continue
        if isinstance(item, dict):
            loaded.records.append(item)
        else:
            loaded.bad(f"line {lineno}: not a JSON object")
    return loaded


def load_predictions(path: str | Path) -> Loaded:
    """Read a predictions JSONL file (``{"index", "image", "image_id", "query_object", "human", "model_output"}``).

    Lines that are not JSON objects are counted in ``malformed``; records are
    returned as they are (missing fields are the evaluator's business, so
    that it can count them per protocol).

    Raises:
        UsageError: the file is missing or unreadable.
    """
    return _records_from_text(_read_text(path, "prediction"))


def load_submission(path: str | Path) -> Loaded:
    """Read a challenge submission: JSONL or a JSON list of ``{"test_index", "output"}``.

    Raises:
        UsageError: the file is missing or unreadable.
    """
    return _records_from_text(_read_text(path, "submission"))
