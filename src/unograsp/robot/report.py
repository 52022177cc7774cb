"""The robot section of ``unograsp report --robot DIR``: the paper's table per run and episode strips.

A strip is one episode's per-step images side by side (observation, truth in
green, the target in yellow, the prediction in red), for the first few
scenarios and each reasoner's first failure.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from unograsp.errors import UsageError
from unograsp.runs import write_image_atomic, write_text_atomic


def _strip(frames: list[Path], height: int = 160) -> np.ndarray | None:
    import cv2

    imgs = []
    for f in frames:
        im = cv2.imread(str(f))
        if im is None:  # said, not dropped silently: a resumed `robot run` redraws a frame that is not whole
            import sys

            print(f"unograsp report: warning: step image {f} is damaged and left out; rerun the same "
                  "`unograsp robot run` to redraw it", file=sys.stderr)
            continue
        imgs.append(cv2.resize(im, (int(im.shape[1] * height / im.shape[0]), height)))
    return np.concatenate(imgs, axis=1) if imgs else None


def _episodes_to_show(run_dir: Path, n_first: int) -> list[tuple[str, str]]:
    """(scenario, reasoner) pairs whose frames to show; both are names of files under the run folder."""
    from unograsp.runs import safe_name

    where = f"--robot {run_dir}: episodes.jsonl"
    try:
        rows = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text(encoding="utf-8").splitlines()
                if x.strip()]
        picks = [(r["scenario"], r["reasoner"]) for r in rows[: n_first]]
        for name in sorted({r["reasoner"] for r in rows}):
            bad = next((r for r in rows if r["reasoner"] == name and not r["result"]["success"]), None)
            if bad is not None:
                picks.append((bad["scenario"], name))
    except (OSError, ValueError, RecursionError, KeyError, TypeError, AttributeError) as exc:
        raise UsageError(f"{where} is missing or damaged ({type(exc).__name__}); rerun `unograsp robot run`") from None
    for sid, name in picks:  # frames are looked up by these: they must not lead out of the run folder
        safe_name(sid, f"{where}: scenario")
        safe_name(name, f"{where}: reasoner")
    return list(dict.fromkeys(picks))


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


def check_runs(run_dirs: list[str], n_first: int = 3) -> None:
    """Read every run folder as :func:`add_section` will, before the report writes anything.

    Raises:
        UsageError: a folder without results.json, or with damaged results or episodes.
    """
    for d in (Path(x) for x in run_dirs):
        _read_results(d)
        _episodes_to_show(d, n_first)


def add_section(out: Path, run_dirs: list[str], n_first: int = 3) -> list[str]:
    """Write out/robot/ (strips, robot.md) and append the section to out/index.html and out/tables.md.

    Raises:
        UsageError: a folder without results.json.
    """
    from unograsp.robot.results import markdown_table, table_rows

    parts, md, written = ["<h1>Robot (simulation)</h1>"], [], []
    (out / "robot").mkdir(parents=True, exist_ok=True)
    for k, d in enumerate(Path(x) for x in run_dirs):
        results = _read_results(d)
        md.append(markdown_table(results))
        head, rows = table_rows(results)
        mode, executor = str(results["mode"]), str(results["executor"])
        th = "".join(f"<th>{html.escape(str(h))}</th>" for h in head)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
        parts.append(f"<h2>{html.escape(mode)} mode, {html.escape(executor)} "
                     f"<code>{html.escape(str(d))}</code></h2><table><tr>{th}</tr>{body}</table>")
        for sid, name in _episodes_to_show(d, n_first):
            frames = sorted((d / "images" / sid).glob(f"*_{name}.png"))
            if results["mode"] == "closed":
                frames = [f for f in frames if f.name.startswith(f"closed-{name}")]
            strip = _strip(frames)
            if strip is None:
                continue
            fname = f"run{k}_{sid}_{name}.png".replace(":", "_")
            write_image_atomic(out / "robot" / fname, strip, durable=False)
            written.append(f"robot/{fname}")
            parts.append(f"<p>{html.escape(sid)} · {html.escape(name)}</p><img src='robot/{html.escape(fname)}'>")
    write_text_atomic(out / "robot" / "robot.md", "\n".join(md))
    index = out / "index.html"
    if not index.is_file():  # the page `unograsp report` wrote, with its head (and its CSP): only appended to
        raise UsageError(f"{out}: no index.html to add the robot section to (write the report first)")
    text = index.read_text()
    write_text_atomic(index, text.replace("</body></html>", "\n".join(parts) + "\n</body></html>"))
    tables = out / "tables.md"
    write_text_atomic(tables, (tables.read_text() if tables.is_file() else "") + "\n" + "\n".join(md))
    return written
