"""Per split and setting statistics, in the form of the paper's supplementary Table A.

Counted from the records actually written, joined to the GT by
(image_id, query_object), so the table always adds up to the files.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from unograsp.query import DIFFICULTIES

COLUMNS = ("images", "objects", *DIFFICULTIES)


def count(records: Iterable[Mapping[str, Any]], gt_rows: Iterable[Mapping[str, Any]]) -> dict[str, int]:
    """{'images', 'objects' (query objects), 'No-Occ', 'Easy', 'Medium', 'Hard'} of one record file.

    Raises:
        KeyError: a record has no GT row (the builder never writes one).
    """
    level = {(r["image_id"], r["query_object"]): r["new_difficulty"] for r in gt_rows}
    out = dict.fromkeys(COLUMNS, 0)
    images = set()
    for rec in records:
        key = (rec["image_id"], rec["query_object"])
        out[level[key]] += 1
        out["objects"] += 1
        images.add(rec["image_id"])
    out["images"] = len(images)
    return out


def rows(stats: Mapping[str, Mapping[str, Mapping[str, int]]]) -> list[tuple[str, str, dict[str, int]]]:
    """(split, setting, counts) per split and setting, then one 'all' row per setting (the sums)."""
    out, totals = [], {}
    for split, per_setting in stats.items():
        for setting, row in per_setting.items():
            out.append((split, setting, {c: int(row[c]) for c in COLUMNS}))
            t = totals.setdefault(setting, dict.fromkeys(COLUMNS, 0))
            for c in COLUMNS:
                t[c] += int(row[c])
    return out + [("all", setting, row) for setting, row in totals.items()]


def table_markdown(stats: Mapping[str, Mapping[str, Mapping[str, int]]]) -> str:
    """stats[split][setting] -> a Markdown table, one row per split and setting plus totals."""
    lines = ["| split | setting | " + " | ".join(COLUMNS) + " |", "|" + "---|" * (len(COLUMNS) + 2)]
    for split, setting, row in rows(stats):
        lines.append(f"| {split} | {setting} | " + " | ".join(str(row[c]) for c in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def write(stats: Mapping, out_dir: Path) -> None:
    """stats.json and stats.md in the benchmark folder."""
    from unograsp.runs import write_text_atomic

    write_text_atomic(out_dir / "stats.json", json.dumps(stats, indent=1) + "\n")
    write_text_atomic(out_dir / "stats.md",
                      "# UNOBench statistics (query objects per difficulty)\n\n" + table_markdown(stats))


def print_table(stats: Mapping, console=None) -> None:
    """The same table on the terminal (rich)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title="UNOBench statistics")
    for c in ("split", "setting", *COLUMNS):
        table.add_column(c, justify="left" if c in ("split", "setting") else "right")
    body = rows(stats)
    for k, (split, setting, row) in enumerate(body):
        last_before_totals = split != "all" and k + 1 < len(body) and body[k + 1][0] == "all"
        table.add_row(split, setting, *(str(row[c]) for c in COLUMNS), end_section=last_before_totals)
    (console or Console(stderr=True)).print(table)
