"""Readers for the files evaluation consumes (spec §4).

Predictions are read forgivingly: a broken line or a record without its
join key is counted, never raised, since one bad line in a 10,000-line
prediction file must not hide the other 9,999. Ground truth is checked:
a GT row of the wrong type would silently change every figure, so
:func:`check_gt_row` rejects it with its row number (:class:`GTRowError`).
A file that cannot be opened at all raises :class:`~unograsp.errors.UsageError`.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError

_IMAGE_ID_RE = re.compile(r"image_(\d+)", re.IGNORECASE)
_SCAN = json.JSONDecoder().scan_once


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
        return Path(path).read_text(encoding="utf-8-sig", errors="replace")  # a UTF-8 BOM is not a record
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


class GTRowError(UsageError):
    """A GT row of the wrong shape or type; the message names its row (1-based)."""


def _int_field(value: Any) -> int | None:
    """An id as the released tools read it: an int, or a string of digits (they ``int()`` it)."""
    if type(value) is int:
        return value
    if isinstance(value, str) and value.strip().isdigit() and value.strip().isascii():
        return int(value)
    return None


_INT = frozenset({int})  # bools are no ids: type(True) is bool, not int


def _id_list(value: Any) -> list[int] | None:
    if type(value) is list and _INT.issuperset(map(type, value)):
        return value
    return None


def _paths_ok(paths: Any) -> bool:
    if type(paths) is not list:
        return False
    for p in paths:
        if type(p) is not list or not p or not _INT.issuperset(map(type, p)):
            return False
    return True


def check_gt_row(row: Any, number: int) -> tuple[int, int, list[list[int]], frozenset[int], str]:
    """Validate one GT row; ``(image_id, query_object, paths, top_objects, new_difficulty)``.

    Kept from the released evaluators, and so documented rather than
    rejected: a missing ``image_id`` read from the ``image_000123`` of the
    row's ``image`` path; ids given as strings of digits; missing or empty
    ``occlusion_paths`` meaning ``[[query_object]]``; missing ``top_objects``
    meaning the paths' first ids; a missing ``new_difficulty`` meaning
    ``"Easy"``. Anything else of the wrong type (``top_objects: "36"``,
    ``occlusion_paths: null``, ``image_id: 10.7``, a path that is empty or
    holds a non-integer) is an error.

    Args:
        row: the parsed JSON value of the row.
        number: its 1-based position in the GT array, for the message.

    Raises:
        GTRowError: the row cannot be used as it is.
    """
    def bad(what: str) -> GTRowError:
        return GTRowError(f"GT row {number}: {what}")

    if not isinstance(row, dict):
        raise bad(f"not a JSON object ({type(row).__name__})")
    if row.get("image_id") is None:
        image_id = image_id_of(row)
        if image_id is None:
            raise bad("no image_id, and no image path naming image_<id>")
    else:
        image_id = _int_field(row["image_id"])
        if image_id is None:
            raise bad(f"image_id must be an integer, got {row['image_id']!r:.40}")
    target = _int_field(row.get("query_object"))
    if target is None:
        raise bad(f"query_object must be an integer, got {row.get('query_object')!r:.40}")
    paths = row.get("occlusion_paths", [])
    if not _paths_ok(paths):
        raise bad(f"occlusion_paths must be a list of non-empty lists of integers, got {paths!r:.60}")
    paths = paths or [[target]]
    if "top_objects" in row:
        tops = _id_list(row["top_objects"])
        if tops is None:
            raise bad(f"top_objects must be a list of integers, got {row['top_objects']!r:.60}")
    else:
        tops = [p[0] for p in paths]
    difficulty = row.get("new_difficulty", "Easy")
    if not isinstance(difficulty, str):
        raise bad(f"new_difficulty must be a string, got {difficulty!r:.40}")
    return image_id, target, paths, frozenset(tops), difficulty


def load_gt(path: str | Path) -> list[dict[str, Any]]:
    """Read the released GT file: a JSON array of GT rows (spec §4).

    Raises:
        UsageError: the file is missing, unreadable, not JSON or not an array.
    """
    from unograsp.unobench.gt import read_gt  # the benchmark's one GT reader (light: no numpy)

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
        except RecursionError:
            loaded.bad("JSON list: nested too deeply")
            return loaded
        for i, item in enumerate(items):
            if isinstance(item, dict):
                loaded.records.append(item)
            else:
                loaded.bad(f"item {i}: not a JSON object")
        return loaded
    # scan_once is json.loads without its per-call wrapping (a third faster on
    # 20,000 lines); a line must hold one value and nothing after it.
    scan = _SCAN
    records = loaded.records
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        try:
            item, end = scan(line, 0)
        except (StopIteration, ValueError, RecursionError):
            loaded.bad(f"line {lineno}: not valid JSON")
            continue
        if end != len(line):
            loaded.bad(f"line {lineno}: not valid JSON (text after the value)")
        elif type(item) is dict:
            records.append(item)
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


def __getattr__(name: str):
    # MaskLoader (the one instance-map loader, unobench.masks) is offered here too, imported
    # only when asked for: the unobench package costs 50 ms of start-up that SoM never needs.
    if name == "MaskLoader":
        from unograsp.unobench.masks import MaskLoader

        return MaskLoader
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
