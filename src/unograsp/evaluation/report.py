"""A report folder for a benchmark and its predictions: tables, drawn examples, worst failures.

``unograsp report --bench BENCH --pred PRED.jsonl [--pred ...] --out DIR``
scores every prediction file with both protocols (through
:func:`unograsp.evaluation.evaluate.evaluate`, the numbers ``unograsp eval``
prints) and writes into DIR:

- ``report.json``: per prediction file, the official and strict results;
- ``tables.md``: per-difficulty tables (SR-F1 and the path metrics, percent);
- ``index.html``: the same tables inline, the drawn examples and the worst
  failures, self-contained apart from the PNGs beside it;
- ``plots/*.png``, ``plots/*.svg``: the charts;
- ``examples/*.png``: a few queries with the ground-truth plan (left) and
  the predicted plan (right) drawn over the image;
- ``failures.jsonl``: per file the worst queries (lowest SR-F1, then highest
  MP_NED), with their question, GT and output;
- ``outputs/*.txt``: the whole model output of each failure shown in the
  page, which shows at most :data:`PAGE_CHARS` characters of it.

Per-query scores are the official per-query records that
:func:`~unograsp.evaluation.evaluate.evaluate` returns: nothing is parsed
again. The examples are drawn with OpenCV, the tables are plain HTML and the
charts (``plots/*.png`` and ``*.svg``: SR-F1 per difficulty with 95 %
intervals, and for runs whose records carry confidences a reliability
diagram and a coverage/accuracy curve) come from
:mod:`unograsp.evaluation.plots` (matplotlib, the ``plots`` extra).

An existing ``--out`` is reused only when it holds an earlier report (whose
files are removed first) or nothing; the bench folder is never an ``--out``.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError
from unograsp.difficulty import HARD
from unograsp.difficulty import LEVELS as GROUPS
from unograsp.evaluation.format import NO_RELATIONS
from unograsp.evaluation.format import interval
from unograsp.evaluation.format import pct as _pct
from unograsp.evaluation.metrics import METRICS as _SHOWN
from unograsp.runs import write_image_atomic, write_json_atomic, write_text_atomic


@dataclass
class Run:
    """One prediction file and what is known about it."""

    path: Path
    label: str
    setting: str
    split: str
    reads_answer: bool = False
    results: dict[str, dict] = field(default_factory=dict)
    per_query: list[dict] = field(default_factory=list)
    confidences: tuple[list[float], list[float], list[float]] | None = None  # (conf, correct, SR-F1) when carried


# ----------------------------------------------------------------- inputs

def _config(pred: Path) -> tuple[dict[str, Any], str]:
    """PRED.config.json as a dict, and what to say of it when it cannot tell the setting."""
    from unograsp.infer import config_path
    from unograsp.runs import load_json

    path = config_path(pred)
    if not path.exists():
        return {}, f"no {path.name}"
    try:
        data = load_json(path, f"{path.name} unreadable")
    except UsageError as e:  # an unreadable config: the flags and the file name decide, and the error says why
        return {}, str(e)
    return (data, f"{path.name} names no setting") if isinstance(data, dict) else ({}, f"{path.name} is not an object")


def describe(pred: Path, setting: str | None, split: str | None) -> Run:
    """Label, setting and split of a prediction file: flags first, then its config, then its name."""
    if not pred.is_file():
        raise UsageError(f"--pred {pred}: no such file")
    cfg, why = _config(pred)
    ident = cfg.get("identity", {}) if isinstance(cfg.get("identity"), dict) else {}
    name = pred.name.lower()
    setting = setting or ident.get("setting") or ("nlp" if "_nlp" in name else "som" if "_som" in name else None)
    if setting not in ("som", "nlp"):
        raise UsageError(f"--pred {pred}: cannot tell its setting ({why}); pass --setting som|nlp")
    label = str(ident.get("reasoner") or pred.stem)
    if ident.get("model"):
        label += f" ({Path(str(ident['model'])).name})"
    return Run(pred, label, setting, split or ident.get("split") or "test", bool(cfg.get("reads_answer")))


# ---------------------------------------------------------------- scoring

def report_queries(result: dict[str, Any], records: list[dict]) -> list[dict]:
    """The evaluator's per-query records with each one's question and model output added."""
    out = []
    for q in result["queries"]:
        rec = records[q["pred_index"]] if q["pred_index"] is not None else {}
        text = rec.get("model_output")
        out.append({**q, "question": str(rec.get("human", "")), "model_output": text if isinstance(text, str) else "",
                    "error": rec.get("error") or q["error"]})
    return out


def worst(per_query: list[dict], n: int) -> list[dict]:
    """The n worst queries: lowest SR-F1, then highest MP_NED, then hardest; only real failures."""
    rank = {g: i for i, g in enumerate(reversed(GROUPS))}
    bad = [q for q in per_query if q["SR-F1"] < 0.999 or q["MP_NED"] > 1e-9]
    bad.sort(key=lambda q: (q["SR-F1"], -q["MP_NED"], rank.get(q["group"], 9), q["image_id"], q["query_object"]))
    return bad[:max(n, 0)]


def pick_examples(per_query: list[dict], n: int) -> list[dict]:
    """Up to n queries to draw: the worst one per difficulty (hardest first), then further failures."""
    chosen: list[dict] = []
    for g in reversed(GROUPS):
        group = worst([q for q in per_query if q["group"] == g], 1) or \
            [q for q in per_query if q["group"] == g][:1]
        chosen.extend(group)
    for q in worst(per_query, n):
        if q not in chosen:
            chosen.append(q)
    return chosen[:max(n, 0)]


# ---------------------------------------------------------------- drawing

def draw_example(bench, query: dict, out: Path) -> None:
    """GT plan (left) beside the predicted plan (right) over the query's image."""
    import numpy as np

    from unograsp.plan import render_plan

    rgb = bench.image(query["image_id"])  # plain image: the ids are drawn anyway
    masks = np.asarray(bench.instance_map(query["image_id"]))
    t = query["query_object"]
    pred_tops = sorted(set(query["answer"]))
    left = render_plan(rgb, masks, t, [i for i in query["gt_top_objects"] if i != t], query["gt_paths"],
                       title=f"GT: remove {query['gt_top_objects']}")
    right = render_plan(rgb, masks, t, [i for i in pred_tops if i != t], query["paths"] or [],
                        title=f"predicted: {pred_tops}  SR-F1 {100 * query['SR-F1']:.0f}")
    gap = np.full((left.shape[0], 6, 3), 255, dtype=np.uint8)
    if not write_image_atomic(out, np.hstack([left, gap, right]), durable=False):
        raise UsageError(f"--out {out.parent}: could not write {out.name}")


# ---------------------------------------------------------------- writing

def table_rows(run: Run) -> list[list[str]]:
    """One row per protocol x difficulty: n, the metrics in percent; then the Balanced SR-F1 row."""
    rows = []
    for proto in ("official", "strict"):
        res = run.results[proto]
        for g in GROUPS:
            cell = res["groups"][g]
            rows.append([proto, g, str(cell["n"]), *("–" if g == "No-Occ" and m in NO_RELATIONS else _pct(cell[m])
                                                     for m in _SHOWN), interval(cell.get("ci95"))])
        cov = res["coverage"]
        rows.append([proto, "Balanced SR-F1", f"{cov['scored']}/{cov['gt']}", "", "", _pct(res["balanced_sr_f1"]),
                     "", "", "", f"parse failures {res['parse_failures']}", interval(res.get("balanced_sr_f1_ci95"))])
    return rows


def small_note(run: Run) -> str:
    """A sentence naming the groups with fewer than 30 queries ('' when none): their figures are shaky."""
    from unograsp.evaluation.intervals import SMALL_GROUP

    res = run.results["official"]
    small = res.get("small_groups") or []
    if not small:
        return ""
    sizes = ", ".join(f"{g} (n={res['groups'][g]['n']})" for g in small)
    return (f"Fewer than {SMALL_GROUP} queries in {sizes}: read these figures with their 95 % intervals; "
            "they do not compare with a full bench's.")


_HEAD = ["protocol", "difficulty", "n", *_SHOWN, "SR-F1 95% CI"]


def _markdown(runs: list[Run], charts: list[dict]) -> str:
    parts = ["# unograsp report\n", "Metrics in percent; MP_NED lower is better. Oracle rows read the answer.\n"]
    parts.extend(f"\n![{c['title']}](plots/{c['png']}) ([SVG](plots/{c['svg']}))\n" for c in charts)
    for run in runs:
        parts.append(f"\n## {run.label} · {run.setting.upper()} · split {run.split}\n\n`{run.path}`\n")
        parts.append("| " + " | ".join(_HEAD) + " |\n|" + "---|" * len(_HEAD))
        parts.extend("| " + " | ".join(r) + " |" for r in table_rows(run))
        parts.extend(f"\n{proto}: {g}: no queries, counted as 0 in Balanced SR-F1" for proto in ("official", "strict")
                     for g in run.results[proto].get("empty_groups", []))
        note = small_note(run)
        if note:
            parts.append("\n" + note)
    return "\n".join(parts) + "\n"


# The page runs no script at all: an injected <script> (or on* attribute) from a GT or prediction file is inert.
CSP = ("<meta http-equiv='Content-Security-Policy' content=\"default-src 'none'; img-src 'self'; "
       "style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'\">")


def _e(value) -> str:
    """Any value as HTML text: every value on the page comes from input files."""
    return html.escape(str(value))


def _html_table(head: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


PAGE_CHARS = 4000  # the most characters of one model output shown in the page


def _output_name(key: str, q: dict) -> str:
    return f"{key}_image_{q['image_id']:06d}_obj{q['query_object']}.txt"


def _html(runs: list[Run], images: dict[str, list[tuple[str, dict]]], failures: dict[str, list[dict]],
          charts: list[dict]) -> str:
    css = ("body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:1em 0}"
           "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}img{max-width:100%;margin:.5em 0}"
           "pre{white-space:pre-wrap;background:#f4f4f4;padding:4px;font-size:85%}"
           ".charts{display:flex;flex-wrap:wrap;gap:1em}.charts figure{margin:0}.charts img{max-width:640px}")
    out = [f"<!doctype html><html><head><meta charset='utf-8'>{CSP}<title>unograsp report</title><style>{css}</style>"
           "</head><body><h1>unograsp report</h1><p>Metrics in percent; MP_NED lower is better. "
           "Left: ground truth, right: prediction (the legend under each image names its colours: target yellow, "
           "objects to remove green, a blue arrow from each object to the one lying on it)."
           "</p>"]
    summary = [[r.label, r.setting, r.split, _pct(r.results["official"]["balanced_sr_f1"]),
                interval(r.results["official"].get("balanced_sr_f1_ci95")),
                _pct(r.results["strict"]["balanced_sr_f1"]), _pct(r.results["official"]["groups"][HARD]["SR-F1"]),
                _pct(r.results["strict"]["groups"][HARD]["SR-F1"])] for r in runs]
    out.append(_html_table(["run", "setting", "split", "Balanced SR-F1 (official)", "95% CI", "Balanced SR-F1 (strict)",
                            "Hard SR-F1 (official)", "Hard SR-F1 (strict)"], summary))
    out.append(charts_html(charts, "plots"))
    for k, run in enumerate(runs):
        key = f"run{k}"
        out.append(f"<h2>{_e(run.label)} · {_e(run.setting.upper())}</h2><p><code>{_e(run.path)}"
                   "</code>" + (" (reads the answer: an upper bound)" if run.reads_answer else "") + "</p>")
        out.append(_html_table(_HEAD, table_rows(run)))
        note = small_note(run)
        if note:
            out.append(f"<p><b>{_e(note)}</b></p>")
        for name, q in images.get(key, []):
            out.append(f"<p>image {_e(q['image_id'])}, target {_e(q['query_object'])} ({_e(q['group'])})</p>"
                       f"<img src='examples/{_e(name)}' alt='plan'>")
        rows = [[str(q["image_id"]), str(q["query_object"]), str(q["group"]), str(q["gt_top_objects"]),
                 str(sorted(set(q["answer"]))), _pct(q["SR-F1"]), f"{q['MP_NED']:.2f}", _cut(q["error"] or "", 300)]
                for q in failures.get(key, [])]
        out.append("<h3>Worst failures</h3>" + (_html_table(
            ["image", "target", "difficulty", "GT tops", "predicted", "SR-F1", "MP_NED", "error"], rows)
            if rows else "<p>none</p>"))
        for q in failures.get(key, [])[:SHOWN_OUTPUTS]:
            text = q["model_output"] or "(empty)"
            more = ""
            if len(text) > PAGE_CHARS:
                name = html.escape(_output_name(key, q))
                more = (f"\n… {len(text) - PAGE_CHARS:,} more characters: "
                        f"<a href='outputs/{name}'>the whole output</a>")
            out.append(f"<pre>{html.escape(_cut(q['question'], PAGE_CHARS))}\n"
                       f"{html.escape(text[:PAGE_CHARS])}{more}</pre>")
    out.append("</body></html>")
    return "\n".join(out)


def _cut(text: str, n: int) -> str:
    return text if len(text) <= n else text[:n] + "…"


SHOWN_OUTPUTS = 3  # failures per file whose output the page shows


# ----------------------------------------------------------------- charts

def write_charts(runs: list[Run], folder: Path) -> list[dict]:
    """The benchmark charts (per-difficulty SR-F1 with intervals; reliability and coverage of the runs
    with confidences) as PNG + SVG in ``folder``; returns ``[{"title", "png", "svg"}]``."""
    from unograsp.evaluation import plots

    labels = [f"{r.label} · {r.setting}" for r in runs]
    made = [("SR-F1 per difficulty (official protocol, 95 % intervals)",
             plots.difficulty_chart([(lab, r.results["official"]) for lab, r in zip(labels, runs)], folder))]
    scored = [(lab, r) for lab, r in zip(labels, runs) if r.confidences]
    if scored:
        made.append(("Reliability of answer confidences", plots.reliability_chart(
            [(lab, r.confidences[0], r.confidences[1]) for lab, r in scored], folder)))
        from unograsp.evaluation.confidence import coverage_curve

        made.append(("Coverage and accuracy", plots.coverage_chart(
            [(lab, coverage_curve(*r.confidences)) for lab, r in scored], folder)))
    return [{"title": t, "png": names[0], "svg": names[1]} for t, names in made]


def charts_html(charts: list[dict], folder: str) -> str:
    """The charts as images, each linking its SVG; every name escaped."""
    items = "".join(f"<figure><img src='{_e(folder)}/{_e(c['png'])}' alt='{_e(c['title'])}'>"
                    f"<figcaption>{_e(c['title'])} (<a href='{_e(folder)}/{_e(c['svg'])}'>SVG</a>)</figcaption>"
                    "</figure>" for c in charts)
    return f"<h2>Charts</h2><div class='charts'>{items}</div>" if charts else ""


# -------------------------------------------------------------------- run

#: Marks a report being written (gone once index.html is): a report stopped half-way is replaced on rerun.
PARTIAL_MARK = ".unograsp-report-partial"
_REPORT_FILES = ("report.json", "tables.md", "failures.jsonl", "index.html", PARTIAL_MARK)
_REPORT_DIRS = ("examples", "outputs", "plots", "robot", "scenarios")  # robot/, scenarios/: `report --robot`


def prepare_out(out: Path, bench_dir: Path) -> None:
    """Make ``out`` an empty report folder: create it, or empty an earlier report; refuse anything else.

    Raises:
        UsageError: ``out`` is the bench (or holds it), a file, or a non-empty
            folder that is no report.
    """
    bench, target = bench_dir.resolve(), out.resolve()
    if target == bench or target in bench.parents:
        raise UsageError(f"--out {out}: that is {'the bench folder' if target == bench else 'a folder holding the bench'}"
                         "; give the report its own folder")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: is a file, expected a folder")
    if out.is_dir():
        entries = {p.name for p in out.iterdir()}
        ours = set(_REPORT_FILES) | set(_REPORT_DIRS)
        if entries and not (entries <= ours and ("report.json" in entries or PARTIAL_MARK in entries)):
            raise UsageError(f"--out {out}: folder is not empty and holds no earlier report "
                             f"({len(entries)} entries); choose a new or empty folder")
        for name in _REPORT_FILES:
            (out / name).unlink(missing_ok=True)
        for name in _REPORT_DIRS:
            folder = out / name
            if folder.is_dir():
                for f in folder.iterdir():
                    if f.is_file():
                        f.unlink()
                    elif f.is_dir() and not f.is_symlink():  # a scenario page's media (robot/run0_*/)
                        import shutil

                        shutil.rmtree(f)
    (out / "examples").mkdir(parents=True, exist_ok=True)
    (out / "outputs").mkdir(exist_ok=True)
    write_text_atomic(out / PARTIAL_MARK, "a report is being written here\n")
    (out / "plots").mkdir(exist_ok=True)


def make_report(bench_dir: str | Path, preds: list[str | Path], out: str | Path, split: str | None = None,
                setting: str | None = None, examples: int = 4, n_worst: int = 10) -> dict[str, Any]:
    """Write the report folder; returns ``{"runs": [...], "files": [...]}`` (what report.json holds)."""
    from unograsp.evaluation.confidence import answer_confidences
    from unograsp.evaluation.evaluate import evaluate
    from unograsp.evaluation.readers import MaskLoader, load_predictions
    from unograsp.unobench import UnoBench, layout

    if not Path(bench_dir).is_dir():
        raise UsageError(f"--bench {bench_dir}: no such folder")
    bench = UnoBench(bench_dir)
    out = Path(out)
    runs_in = [describe(Path(p), setting, split) for p in preds]  # every --pred checked before any work
    prepare_out(out, Path(bench_dir))
    masks = MaskLoader(Path(bench_dir) / layout.ANNOTATIONS)
    runs, images, failures = [], {}, {}
    for k, run in enumerate(runs_in):
        gt = bench.gt(run.split)
        loaded = load_predictions(run.path)
        for proto in ("official", "strict"):
            # Only the official per-query records are shown.
            run.results[proto] = evaluate(gt, loaded.records, run.setting, proto,
                                          instance_map_loader=masks if run.setting == "nlp" else None,
                                          malformed_lines=loaded.malformed, per_query=proto == "official")
        if not run.results["official"]["coverage"]["predicted"]:
            raise UsageError(f"--pred {run.path}: none of its {len(loaded.records)} records matches a GT query of "
                             f"split {run.split} in --bench {bench_dir}; wrong bench, split or file?")
        run.per_query = report_queries(run.results["official"], loaded.records)
        conf = answer_confidences(gt, loaded.records, run.results["official"]["queries"])
        run.confidences = conf if conf[0] else None
        for res in run.results.values():
            res.pop("queries")
        key = f"run{k}"
        failures[key] = worst(run.per_query, n_worst)
        for q in failures[key][:SHOWN_OUTPUTS]:
            if len(q["model_output"]) > PAGE_CHARS:
                write_text_atomic(out / "outputs" / _output_name(key, q), q["model_output"])
        images[key] = []
        for q in pick_examples(run.per_query, examples):
            name = f"{key}_{run.setting}_{layout.image_stem(q['image_id'])}_obj{q['query_object']}.png"
            draw_example(bench, q, out / "examples" / name)
            images[key].append((name, q))
        runs.append(run)
    charts = write_charts(runs, out / "plots")
    summary = {"bench": str(Path(bench_dir).resolve()), "charts": charts,
               "runs": [{"pred": str(r.path), "label": r.label, "setting": r.setting, "split": r.split,
                         "reads_answer": r.reads_answer, "official": r.results["official"],
                         "strict": r.results["strict"]} for r in runs]}
    # Each file whole or not at all; index.html last, so a page that opens links to finished files.
    write_json_atomic(out / "report.json", summary)
    write_text_atomic(out / "tables.md", _markdown(runs, charts))
    write_text_atomic(out / "failures.jsonl", "".join(json.dumps({"pred": str(run.path), **q}) + "\n"
                                                      for k, run in enumerate(runs) for q in failures[f"run{k}"]))
    write_text_atomic(out / "index.html", _html(runs, images, failures, charts))
    (out / PARTIAL_MARK).unlink(missing_ok=True)
    summary["files"] = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    return summary
