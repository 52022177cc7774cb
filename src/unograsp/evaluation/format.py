"""The tables ``unograsp eval`` prints and the percent cells ``eval`` and ``report`` share.

The names of groups and metrics come from modules that import nothing, and
rich is imported only to print, so the command's ``--help`` stays fast.
"""

from __future__ import annotations

from typing import Any

from unograsp.difficulty import LEVELS as GROUPS
from unograsp.evaluation.intervals import SMALL_GROUP
from unograsp.evaluation.metrics import METRICS

# A No-Occ query has no obstruction relation to get right: the released tools print nothing for these.
NO_RELATIONS = ("OP", "OR", "F1_rel")


def pct(value: float | None) -> str:
    """A fraction as a percent cell with one decimal; '—' for no value."""
    return "—" if value is None else f"{100 * value:.1f}"


def interval(ci: list[float] | None) -> str:
    """A ``[lo, hi]`` fraction interval as a percent cell ``lo–hi``; '—' for none."""
    return "—" if not ci else f"{100 * ci[0]:.1f}–{100 * ci[1]:.1f}"


def cell(group: str, metric: str, value: float | None) -> str:
    """One table cell in percent; '–' where the metric has nothing to measure (relations of No-Occ)."""
    return "–" if group == "No-Occ" and metric in NO_RELATIONS else pct(value)


def blocks(results: list[dict[str, Any]], examples: list[str], pred: str) -> list[tuple]:
    """What ``unograsp eval`` prints: ``("table", title, header, rows)``, ``("line", text)`` and ``("blank",)``.

    Args:
        results: one :func:`~unograsp.evaluation.evaluate.evaluate` result per protocol.
        examples: where malformed input was seen, one text each.
        pred: the prediction file, named in each table's title.
    """
    out: list[tuple] = []
    say = lambda text: out.append(("line", text))  # noqa: E731
    for res in results:
        title = f"{res['setting'].upper()} · {res['protocol']} protocol · {pred}"
        rows = [[g, str(res["groups"][g]["n"]), *(cell(g, m, res["groups"][g][m]) for m in METRICS)] for g in GROUPS]
        out.append(("table", title, ["difficulty", "n", *METRICS], rows))
        cov = res["coverage"]
        ci = res.get("balanced_sr_f1_ci95")
        # The intervals on a line of their own: one more column would not fit an 80-column terminal.
        if ci:
            say("SR-F1 95% CI: " + ", ".join(f"{g} {interval(res['groups'][g].get('ci95'))}" for g in GROUPS)
                + f", Balanced {interval(ci)}")
        say(f"Balanced SR-F1: {pct(res['balanced_sr_f1'])}   "
            f"coverage: {cov['scored']} scored / {cov['predicted']} predicted / {cov['gt']} GT queries   "
            f"parse failures: {res['parse_failures']}")
        for g in res.get("empty_groups", []):
            say(f"{g}: no queries, counted as 0 in Balanced SR-F1")
        small = res.get("small_groups", [])
        if small:
            sizes = ", ".join(f"{g} n={res['groups'][g]['n']}" for g in small)
            say(f"fewer than {SMALL_GROUP} queries: {sizes}; read these figures with their intervals")
        boot = res.get("bootstrap")
        if boot:
            say(f"intervals: percentile bootstrap over queries, {boot['resamples']} resamples, seed {boot['seed']}")
        pts = res.get("points")
        if pts and pts["parsed"]:
            say(f"coordinates read: {pts['parsed']}, on an object: {pts['hits']}, misses: {pts['misses']} "
                f"({100 * pts['hits'] / pts['parsed']:.2f}% hits)")
        if not res["path_metrics"]:
            say("path metrics (OP, OR, F1_rel, MP_NED): n/a, a challenge submission holds answers only")
        problems = {k: res.get(k, 0) for k in
                    ("malformed_lines", "invalid_records", "unknown_predictions", "duplicates",
                     "ungrouped", "mask_failures")}
        shown = ", ".join(f"{k.replace('_', ' ')}: {v}" for k, v in problems.items() if v)
        if shown:
            say(f"not used or not grouped: {shown}")
        for path in res.get("missing_masks", []):
            say(f"instance map unavailable: {path}")
        out.append(("blank",))
    for where in examples:
        say(f"malformed input, {where}")
    return out


def print_results(results: list[dict[str, Any]], examples: list[str], pred: str) -> None:
    """Print :func:`blocks` to stdout: rich tables, and lines that are never wrapped inside a path."""
    from rich.console import Console
    from rich.table import Table

    console = Console(highlight=False)
    for block in blocks(results, examples, pred):
        if block[0] == "table":
            _, title, header, rows = block
            table = Table(title=title, title_justify="left")
            for k, name in enumerate(header):
                table.add_column(name, justify="left" if k == 0 else "right")
            for row in rows:
                table.add_row(*row)
            console.print(table)
        elif block[0] == "line":
            console.print(block[1], soft_wrap=True, markup=False)  # paths stay unbroken
        else:
            console.print()
