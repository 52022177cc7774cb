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


def table_markdown(stats: Mapping[str, Mapping[str, Mapping[str, int]]]) -> str:
    """stats[split][setting] -> a Markdown table, one row per split and setting plus totals."""
    head = "| split | setting | " + " | ".join(COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    totals: dict[str, dict[str, int]] = {}
    for split, per_setting in stats.items():
        for setting, row in per_setting.items():
            lines.append(f"| {split} | {setting} | " + " | ".join(str(row[c]) for c in COLUMNS) + " |")
            t = totals.setdefault(setting, dict.fromkeys(COLUMNS, 0))
            for c in COLUMNS:
                t[c] += row[c]
    for setting, row in totals.items():
        lines.append(f"| all | {setting} | " + " | ".join(str(row[c]) for c in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def write(stats: Mapping, out_dir: Path) -> None:
    """stats.json and stats.md in the benchmark folder."""
    (out_dir / "stats.json").write_text(json.dumps(stats, indent=1) + "\n")
    (out_dir / "stats.md").write_text("# UNOBench statistics (query objects per difficulty)\n\n" + table_markdown(stats))


def print_table(stats: Mapping, console=None) -> None:
    """The same table on the terminal (rich)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title="UNOBench statistics")
    for c in ("split", "setting", *COLUMNS):
        table.add_column(c, justify="left" if c in ("split", "setting") else "right")
    for split, per_setting in stats.items():
        for setting, row in per_setting.items():
            table.add_row(split, setting, *(str(row[c]) for c in COLUMNS))
    (console or Console(stderr=True)).print(table)
