"""The robot section of ``unograsp report --robot DIR``: the paper's table per run, charts, a page per scenario.

Per run: the table of ``results.json``, success by level and by removals
needed with 95 % intervals (PNG + SVG), and a link to every scenario's page
(:mod:`unograsp.robot.pages`: each step's image at full size, truth,
prediction, validity and its reason, execution, outcome and film).
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from unograsp.errors import UsageError
from unograsp.runs import write_text_atomic


def _read_results(d: Path) -> dict:
    """A run folder's results.json, checked enough to draw its table; UsageError when missing or damaged."""
    from unograsp.robot.results import markdown_table, table_rows

    if not (d / "results.json").is_file():
        raise UsageError(f"--robot {d}: no results.json (run `unograsp robot run` first)")
    try:
        results = json.loads((d / "results.json").read_text(encoding="utf-8"))
        markdown_table(results)
        table_rows(results)
        str(results["mode"]), str(results["executor"])
    except (ValueError, RecursionError, KeyError, TypeError, AttributeError, IndexError) as exc:
        raise UsageError(f"--robot {d}: results.json is not a robot run's results ({type(exc).__name__}); "
                         "rerun `unograsp robot run`") from None
    return results


def check_runs(run_dirs: list[str]) -> None:
    """Read every run folder as :func:`add_section` will, before the report writes anything.

    Raises:
        UsageError: a folder without results.json, or with damaged results or episodes.
    """
    from unograsp.robot import pages

    for d in (Path(x) for x in run_dirs):
        _read_results(d)
        pages.episodes(d)


def add_section(out: Path, run_dirs: list[str]) -> list[str]:
    """Write out/robot/ (charts, a page per scenario, robot.md) and append the section to out/index.html and
    out/tables.md; returns the files written under out/.

    Raises:
        UsageError: a folder without results.json, or damaged run files.
    """
    from unograsp.evaluation.report import CSP, charts_html
    from unograsp.robot import pages
    from unograsp.robot.results import markdown_table, table_rows

    parts, md, written = ["<h1>Robot (simulation)</h1>"], [], []
    (out / "robot").mkdir(parents=True, exist_ok=True)
    head = (f"<!doctype html><html><head><meta charset='utf-8'>{CSP}<title>unograsp robot scenario</title>"
            f"<style>{PAGE_CSS}</style></head><body>")
    for k, d in enumerate(Path(x) for x in run_dirs):
        results = _read_results(d)
        md.append(markdown_table(results))
        thead, rows = table_rows(results)
        mode, executor = str(results["mode"]), str(results["executor"])
        eps = pages.episodes(d)
        th = "".join(f"<th>{html.escape(str(h))}</th>" for h in thead)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
        parts.append(f"<h2>{html.escape(mode)} mode, {html.escape(executor)} "
                     f"<code>{html.escape(str(d))}</code></h2><table><tr>{th}</tr>{body}</table>")
        charts = pages.write_charts(eps, out / "robot", f"run{k}")
        written += [f"robot/{c[x]}" for c in charts for x in ("png", "svg")]
        parts.append(charts_html(charts, "robot").replace("<h2>Charts</h2>", ""))
        md.extend(f"\n![{c['title']}](robot/{c['png']}) ([SVG](robot/{c['svg']}))" for c in charts)
        by_scenario: dict[str, list[dict]] = {}
        for ep in eps:
            by_scenario.setdefault(str(ep["scenario"]), []).append(ep)
        links = []
        for sid, group in by_scenario.items():
            rel = f"run{k}_{sid}"
            pages.scenario_page(d, sid, group, out / "robot", rel, head)
            written.append(f"robot/{rel}.html")
            outcome = "; ".join(f"{ep['reasoner']}: {'success' if ep['result'].get('success') else 'failure'}"
                                for ep in group)
            links.append(f"<li><a href='robot/{html.escape(rel)}.html'>{html.escape(sid)}</a> "
                         f"({html.escape(str(group[0]['result'].get('level')))}): {html.escape(outcome)}</li>")
            md.append(f"- [{sid}](robot/{rel}.html): {outcome}")
        parts.append("<h3>Scenarios (a page each: every step's image, truth, prediction, validity, execution, "
                     "outcome and film)</h3><ul>" + "".join(links) + "</ul>")
    write_text_atomic(out / "robot" / "robot.md", "\n".join(md))
    index = out / "index.html"
    if not index.is_file():  # the page `unograsp report` wrote, with its head (and its CSP): only appended to
        raise UsageError(f"{out}: no index.html to add the robot section to (write the report first)")
    text = index.read_text()
    write_text_atomic(index, text.replace("</body></html>", "\n".join(parts) + "\n</body></html>"))
    tables = out / "tables.md"
    write_text_atomic(tables, (tables.read_text() if tables.is_file() else "") + "\n" + "\n".join(md))
    return written


# Step images at their full size (scrolling sideways on a narrow screen rather than shrinking them).
PAGE_CSS = ("body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:.5em 0}"
            "td,th{border:1px solid #bbb;padding:2px 8px;text-align:left;vertical-align:top}"
            "section{border-top:2px solid #ddd;margin-top:1.5em}.media{overflow-x:auto;white-space:nowrap}"
            ".media img,.media figure{display:inline-block;vertical-align:top;margin:.5em 1em .5em 0}"
            "pre{white-space:pre-wrap;background:#f4f4f4;padding:4px;font-size:85%}"
            ".charts{display:flex;flex-wrap:wrap;gap:1em}.charts figure{margin:0}.charts img{max-width:640px}")
