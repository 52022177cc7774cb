"""What ``unograsp report --robot DIR`` shows of each episode: a page per scenario and the success charts.

A scenario page follows one scenario through each reasoner's episode: per
step its image at full size, the truth (the objects to remove now, the
level, the removals left), the prediction and its confidence, whether the
step was valid and why not, what was executed and its outcome, and the film
of the removal when ``robot run --animate`` made one. The images and films
are copied beside the page, so the report folder stands alone. Every value
shown comes from the run's files and is escaped.

The charts are success by level and by removals needed, each with 95 %
Wilson intervals (a run has few episodes: a bootstrap of 0/1 outcomes would
collapse to a point).
"""

from __future__ import annotations

import html
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError

LEVELS = ("Easy", "Medium", "Hard")


def _e(value: Any) -> str:
    return html.escape(str(value))


def read_jsonl(path: Path, where: str) -> list[dict]:
    """The objects of a run's JSONL file; a missing or damaged one is one UsageError naming it."""
    try:
        rows = [json.loads(x) for x in path.read_text(encoding="utf-8").splitlines() if x.strip()]
    except (OSError, ValueError, RecursionError) as exc:
        raise UsageError(f"{where} is missing or damaged ({type(exc).__name__}); rerun `unograsp robot run`") from None
    if not all(isinstance(r, dict) for r in rows):
        raise UsageError(f"{where}: a line is not a JSON object; rerun `unograsp robot run`")
    return rows


def episodes(run_dir: Path) -> list[dict]:
    """The run's episodes (``episodes.jsonl``), their scenario and reasoner checked as plain file names."""
    from unograsp.runs import safe_name

    where = f"--robot {run_dir}: episodes.jsonl"
    rows = read_jsonl(run_dir / "episodes.jsonl", where)
    for r in rows:
        # Files are looked up by these names: they must not lead out of the run folder.
        safe_name(r.get("scenario"), f"{where}: scenario")
        safe_name(r.get("reasoner"), f"{where}: reasoner")
        if not isinstance(r.get("result"), dict):
            raise UsageError(f"{where}: episode {r['scenario']} of {r['reasoner']} has no result")
    return rows


def removals_bucket(n: Any) -> str:
    """The removals-needed category of an episode: '0', '1', '2', '3' or '4+' ('?' when unknown)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        return "?"
    return str(n) if n < 4 else "4+"


def success_counts(rows: list[dict], key: str) -> dict[str, dict[str, tuple[int, int]]]:
    """Per reasoner and category, ``(successes, episodes)``; ``key`` is 'level' or 'removals'."""
    out: dict[str, dict[str, list[int]]] = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    for r in rows:
        res = r["result"]
        cat = str(res.get("level") or r.get("difficulty")) if key == "level" else removals_bucket(
            res.get("removals_needed"))
        cell = out[str(r["reasoner"])][cat]
        cell[0] += bool(res.get("success"))
        cell[1] += 1
    return {name: {c: (s, n) for c, (s, n) in cats.items()} for name, cats in out.items()}


def _order(cats: set[str], key: str) -> list[str]:
    if key == "level":
        return [c for c in LEVELS if c in cats] + sorted(cats - set(LEVELS))
    return sorted(cats, key=lambda c: (c == "?", c))


def write_charts(rows: list[dict], folder: Path, prefix: str) -> list[dict]:
    """Success by level and by removals needed (PNG + SVG); returns ``[{"title", "png", "svg"}]``."""
    from unograsp.evaluation import plots

    made = []
    for key, title, xlabel in (("level", "Success by level", "level of the target"),
                               ("removals", "Success by removals needed", "objects to remove before the target")):
        counts = success_counts(rows, key)
        cats = _order({c for per in counts.values() for c in per}, key)
        series = [(name, [(c, *per.get(c, (0, 0))) for c in cats]) for name, per in counts.items()]
        if series:
            names = plots.rate_chart(series, folder, f"{prefix}_success_by_{key}",
                                     f"{title} (95 % Wilson intervals)", xlabel)
            made.append({"title": title, "png": names[0], "svg": names[1]})
    return made


def _copy(src: Path, dest: Path) -> bool:
    from unograsp.runs import write_bytes_atomic

    if not src.is_file():
        return False
    dest.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(dest, src.read_bytes())
    return True


def _ids(value: Any) -> str:
    if isinstance(value, list):
        return ", ".join(str(v) for v in value) or "none"
    return "—" if value is None else str(value)


def _step_html(step: dict, image: str | None, film: str | None) -> str:
    truth = step.get("truth") if isinstance(step.get("truth"), dict) else {}
    out = step.get("outcome") if isinstance(step.get("outcome"), dict) else {}
    valid = step.get("valid")
    validity = "deferred to the operator" if step.get("deferred") else "valid" if valid else (
        f"INVALID: {step.get('invalid_reason') or 'no reason recorded'}" if valid is False else "—")
    conf = step.get("confidence")
    facts = [
        ("truth: remove now", _ids(truth.get("tops"))),
        ("truth: level, removals left", f"{truth.get('level', '—')}, {truth.get('removals', '—')}"),
        ("truth read from", step.get("truth_used", "—")),
        ("prediction", _ids(step.get("predicted"))),
        ("confidence", "—" if not isinstance(conf, (int, float)) else f"{conf:.3f}"),
        ("validity", validity),
        ("executed", ("object " + str(out.get("object_id"))) if step.get("executed") else "nothing"),
        ("outcome", "—" if not out else ("success" if out.get("success") else f"failed: {out.get('reason')}")
         + f"; removed {_ids(out.get('removed'))}; dropped {_ids(out.get('dropped'))}"
         + f"; disturbance max {out.get('disturbance_max_mm', '—')} mm"),
    ]
    rows = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in facts)
    media = (f"<img src='{_e(image)}' alt='step image'>" if image else "<p>(no step image)</p>") + (
        f"<figure><img src='{_e(film)}' alt='film of the removal'><figcaption>the removal</figcaption></figure>"
        if film else "")
    text = _e(step.get("output") or "")
    return (f"<section><h3>step {_e(step.get('step'))}</h3><div class='media'>{media}</div>"
            f"<table>{rows}</table><pre>{text}</pre></section>")


def scenario_page(run_dir: Path, sid: str, eps: list[dict], out: Path, rel: str, head: str) -> None:
    """Write ``out/{rel}.html`` for scenario ``sid`` with its media under ``out/{rel}/``."""
    from unograsp.robot.film import film_name
    from unograsp.runs import safe_name, write_text_atomic

    steps = read_jsonl(run_dir / "steps" / f"{sid}.jsonl", f"--robot {run_dir}: steps/{sid}.jsonl") \
        if (run_dir / "steps" / f"{sid}.jsonl").is_file() else []
    media = out / rel
    parts = [head, f"<h1>Scenario {_e(sid)}</h1><p><a href='../index.html'>back to the report</a> · run "
                   f"<code>{_e(run_dir)}</code></p>"]
    for ep in eps:
        name, res = str(ep["reasoner"]), ep["result"]
        parts.append(f"<h2>{_e(name)}: {_e(res.get('status', ''))} "
                     f"({'success' if res.get('success') else 'failure'}; level {_e(res.get('level'))}, "
                     f"{_e(res.get('removals_needed'))} removals needed, {_e(res.get('steps'))} steps)</h2>")
        history: list[tuple[int, int]] = []  # the removals so far: a closed episode's films are named by them
        for step in (s for s in steps if s.get("reasoner") == name):
            episode = str(step.get("episode", "paper")).replace(":", "-")
            try:
                n = int(step.get("step"))
            except (TypeError, ValueError):
                continue
            image = None
            # The episode name comes from the step file: it must not lead out of the run folder either.
            safe_name(f"{episode}_{n:02d}_{name}.png", f"--robot {run_dir}: steps/{sid}.jsonl: episode")
            src = run_dir / "images" / sid / f"{episode}_{n:02d}_{name}.png"
            if _copy(src, media / src.name):
                image = f"{Path(rel).name}/{src.name}"
            film = None
            out_ = step.get("outcome") if isinstance(step.get("outcome"), dict) else {}
            if step.get("executed") and isinstance(out_.get("object_id"), int):
                closed = episode.startswith("closed")
                key = (sid, *(("closed", tuple(history), n) if closed else ("paper", n)), out_["object_id"])
                fsrc = run_dir / "images" / sid / film_name(key)
                if _copy(fsrc, media / fsrc.name):
                    film = f"{Path(rel).name}/{fsrc.name}"
            history += [(n, int(o)) for o in out_.get("removed") or [] if isinstance(o, int)]
            parts.append(_step_html(step, image, film))
    parts.append("</body></html>")
    write_text_atomic(out / f"{rel}.html", "\n".join(parts))
