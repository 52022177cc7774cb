"""Run a reasoner over a benchmark split and write predictions, resumably.

Each finished query is appended to PRED.jsonl as one released-form record
(``index, image, image_id, query_object, human, model_output``, plus
``confidence``, ``edge_probs`` and ``edge_prob_other`` from a reasoner that
gives them, :class:`~unograsp.reasoners.confidence.ScoredOutput`), flushed and
fsynced, so a restart of the same command (even after ``kill -9``) skips
what is done, drops a torn last line, and never duplicates a record. A
request its reasoner cannot answer becomes a record with an empty output and
an ``error`` field, counted in the summary. The resolved configuration and
package versions go to PRED.config.json beside the predictions.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Iterable

from unograsp.errors import UsageError, check_folder, writable_file
from unograsp.reasoners.base import Request
from unograsp.reasoners.failures import FailedOutput, RunAborted
from unograsp.versions import versions

_VERSIONED = ("unograsp", "numpy", "opencv-python-headless", "torch", "transformers", "qwen-vl-utils",
              "vllm", "openai", "google-genai")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bench", required=True, help="benchmark folder (spec §4 layout)")
    p.add_argument("--split", default="test", help="split name: reads {split}_{setting}.jsonl (default test)")
    p.add_argument("--setting", choices=("som", "nlp"), required=True, help="SoM (ids) or NLP (names)")
    p.add_argument("--reasoner", default="geometric",
                   help="geometric, learned, oracle (reads the GT), qwen, vllm, openai, gemini (default geometric)")
    p.add_argument("--out", required=True, help="predictions JSONL; PRED.config.json is written beside it")
    p.add_argument("--model", help="model folder or id (qwen, vllm, openai, gemini); learned: a model file "
                                   "(default: the shipped one)")
    p.add_argument("--style", help="SoM reasoning style of the answers (geometric, oracle; default: from the prompt)")
    p.add_argument("--batch-size", type=int, default=8, help="requests per reasoner call (default 8)")
    p.add_argument("--limit", type=int, help="only the first N queries of the split")
    p.add_argument("--icl", action="store_true", help="prepend three train examples (no, one, several paths)")
    p.add_argument("--icl-split", default="train", help="split the ICL examples come from (default train)")
    p.add_argument("--base-url", help="server URL (openai: e.g. http://localhost:8000/v1; gemini: endpoint)")
    p.add_argument("--api-key-env", help="environment variable holding the API key")
    p.add_argument("--temperature", type=float, help="sampling temperature (models; default 0, gemini 0.1)")
    p.add_argument("--max-new-tokens", type=int, help="generation budget in new tokens (default 8192: long Hard traces fit)")
    p.add_argument("--min-pixels", type=int, help="Qwen processor min_pixels")
    p.add_argument("--max-pixels", type=int, help="Qwen processor max_pixels")
    p.add_argument("--rpm", type=float, help="API requests per minute (default 60)")
    p.add_argument("--retries", type=int, help="API retries with exponential backoff (default 5)")
    p.add_argument("--cache", help="API response cache (sqlite; default PRED.cache.sqlite)")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the API cache")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="extra reasoner setting (JSON value or string), repeatable")
    p.add_argument("--restart", action="store_true", help="discard existing predictions instead of resuming")
    p.add_argument("--retry-failed", action="store_true", help="on resume, redo records that failed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


# ----------------------------------------------------------- prediction file

def read_done(path: Path) -> tuple[dict[int, dict], int, bool]:
    """Finished records by index, the byte length of the file's intact part, and whether a line is damaged.

    A last line without its newline (a write cut short) is not counted; the
    caller truncates the file to the returned length. A complete line that
    is not a record (a damaged middle line) is skipped, so only its query is
    redone, and the caller rewrites the file without it.
    """
    done: dict[int, dict] = {}
    if not path.is_file():
        return done, 0, False
    data = path.read_bytes()
    good, pos, damaged = 0, 0, False
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:
            break  # torn last line
        line = data[pos:nl].strip()
        pos = nl + 1
        good = pos
        if not line:
            continue
        rec = _parse_record(line)
        if rec is None:
            damaged = True
            continue
        done.setdefault(rec["index"], rec)
    return done, good, damaged


def _parse_record(line: bytes) -> dict | None:
    """One prediction line as a record with an int ``index`` >= 0 and a text ``model_output``, or None."""
    try:
        rec = json.loads(line)
    except (ValueError, RecursionError):  # not JSON, not UTF-8, or nested beyond reason
        return None
    if not isinstance(rec, dict):
        return None
    index = rec.get("index")
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        return None
    if not isinstance(rec.get("model_output", ""), str):
        return None
    return rec


def _append(fh, record: dict) -> None:
    fh.write(json.dumps(record, ensure_ascii=False) + "\n")
    fh.flush()
    os.fsync(fh.fileno())


def _rewrite(path: Path, records: Iterable[dict]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w") as fh:
        for r in records:
            fh.write(json.dumps(r, ensure_ascii=False) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def config_path(out: Path) -> Path:
    return out.with_name(out.name[:-len(".jsonl")] + ".config.json" if out.name.endswith(".jsonl")
                         else out.name + ".config.json")


# ----------------------------------------------------------------- requests

def _turn(record: dict, who: str) -> str:
    for c in record.get("conversations", []):
        if c.get("from") == who:
            return str(c.get("value", ""))
    return ""


class _LastImage:
    """The arrays of the image last read: records come grouped by image, so its files are decoded once per group."""

    def __init__(self) -> None:
        self.image_id: int | None = None
        self.arrays: dict[str, Any] = {}

    def get(self, image_id: int, kind: str, load) -> Any:
        if image_id != self.image_id:
            self.image_id, self.arrays = image_id, {}
        if kind not in self.arrays:
            self.arrays[kind] = load()
        return self.arrays[kind]


def build_request(bench: Any, record: dict, setting: str, inputs: frozenset[str],
                  last: _LastImage | None = None) -> Request:
    """A request for one VQA record, loading only what the reasoner asks for.

    ``last`` shares the arrays of consecutive records on one image (reasoners only read them).
    """
    last = last or _LastImage()
    from unograsp.reasoners.questions import target_from_question
    from unograsp.traces import strip_image_token

    image_id = int(record["image_id"])
    human = _turn(record, "human")
    question = strip_image_token(human)
    target = target_from_question(question)
    names = bench.names(image_id) if ("names" in inputs or (target is None and setting == "nlp")) else None
    qo = record.get("query_object")
    if target is None:  # a question outside the templates: fall back to how the record names it
        target = f"object {qo}" if setting == "som" else (names or {}).get(int(qo), ("", None))[0]
    images = record.get("image") or []
    rel = images[0] if isinstance(images, list) and images else str(images)
    req = Request(image_id=image_id, image_path=str(Path(bench.root) / rel), question=question,
                  target_text=target, setting=setting, system_prompt=_turn(record, "system"),
                  query_object=int(qo) if qo is not None else None)
    if "rgb" in inputs:
        req.rgb = last.get(image_id, "rgb", lambda: bench.image(image_id, som=setting == "som"))
    if "depth" in inputs:
        req.depth = last.get(image_id, "depth", lambda: bench.depth(image_id))
    if "instance_map" in inputs:
        req.instance_map = last.get(image_id, "instance_map", lambda: bench.instance_map(image_id))
    if "intrinsics" in inputs:
        req.intrinsics = bench.camera(image_id)
    if "names" in inputs:
        req.names = names
    return req


def _parse_set(items: list[str]) -> dict[str, Any]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set {item!r}: expected KEY=VALUE")
        try:
            out[key.replace("-", "_")] = json.loads(value)
        except json.JSONDecodeError:
            out[key.replace("-", "_")] = value
    return out


def make_reasoner(args: argparse.Namespace, out: Path) -> tuple[Any, dict[str, Any]]:
    """Build the reasoner from the flags with :func:`unograsp.reasoners.make`; returns it and the given settings."""
    from unograsp import reasoners

    given = {k: getattr(args, k) for k in ("model", "style", "base_url", "api_key_env", "temperature",
                                           "max_new_tokens", "min_pixels", "max_pixels", "rpm", "retries")
             if getattr(args, k, None) is not None}
    given.update(_parse_set(args.set))
    context: dict[str, Any] = {"bench": args.bench, "split": args.split, "setting": args.setting,
                               "cache_path": None if args.no_cache
                               else args.cache or str(out.with_name(out.stem + ".cache.sqlite"))}
    if args.icl:
        if not reasoners.takes(args.reasoner, "examples"):
            raise UsageError(f"--icl does not apply to the {args.reasoner} reasoner")
        from unograsp.reasoners.icl import select_examples

        context["examples"] = select_examples(args.bench, args.setting, split=args.icl_split)
    return reasoners.make(args.reasoner, context, **given), given


# --------------------------------------------------------------------- run

def _answer_batch(reasoner: Any, batch: list[Request]) -> list[tuple[str, str | None]]:
    """Outputs and errors for a batch; a batch that raises is retried one request at a time."""
    try:
        outs = list(reasoner.reason(batch))
        if len(outs) != len(batch):
            raise RuntimeError(f"reasoner returned {len(outs)} outputs for {len(batch)} requests")
    except RunAborted:
        raise  # nothing can be answered now: the run stops
    except Exception as exc:  # noqa: BLE001 - one bad request must not lose the others
        if len(batch) == 1:
            return [("", f"{type(exc).__name__}: {exc}")]
        return [r for req in batch for r in _answer_batch(reasoner, [req])]
    return [("", o.error) if isinstance(o, FailedOutput) else (o, None) for o in outs]


def check_options(args: argparse.Namespace) -> None:
    """Every option that can be wrong on its own, checked before any work."""
    import math

    from unograsp.traces import STYLES

    for flag, value, low in (("--batch-size", args.batch_size, 1), ("--limit", args.limit, 1),
                             ("--retries", args.retries, 0), ("--max-new-tokens", args.max_new_tokens, 1),
                             ("--min-pixels", args.min_pixels, 1), ("--max-pixels", args.max_pixels, 1)):
        if value is not None and value < low:
            raise UsageError(f"{flag} {value}: must be {low} or more")
    if args.min_pixels and args.max_pixels and args.min_pixels > args.max_pixels:
        raise UsageError(f"--min-pixels {args.min_pixels} is above --max-pixels {args.max_pixels}")
    if args.rpm is not None and not (math.isfinite(args.rpm) and args.rpm > 0):
        raise UsageError(f"--rpm {args.rpm}: must be a positive number of requests per minute")
    if args.temperature is not None and not (math.isfinite(args.temperature) and args.temperature >= 0):
        raise UsageError(f"--temperature {args.temperature}: must be 0 or more")
    if args.style is not None and args.style not in (*STYLES, "auto"):
        raise UsageError(f"--style {args.style!r}: choose one of {', '.join(STYLES)} or auto")
    writable_file(args.out, "--out")
    if args.cache and not args.no_cache:
        writable_file(args.cache, "--cache")


def _check_record(rec: dict, path: str, n: int) -> None:
    """A VQA record the runner can turn into a request, or a UsageError naming its line."""
    where = f"{path}, record {n}"
    try:
        int(rec["image_id"])
    except (KeyError, TypeError, ValueError, OverflowError):
        raise UsageError(f"{where}: image_id is missing or not an integer") from None
    conv = rec.get("conversations")
    if not isinstance(conv, list) or not all(isinstance(c, dict) for c in conv):
        raise UsageError(f"{where}: conversations is not a list of turns")
    qo = rec.get("query_object")
    if qo is not None and (isinstance(qo, bool) or not isinstance(qo, (int, str)) or not str(qo).isdigit()):
        raise UsageError(f"{where}: query_object is not an integer")


def run(args: argparse.Namespace) -> int:
    from unograsp.unobench import UnoBench

    check_options(args)
    out = Path(args.out)
    check_folder(args.bench, "--bench")
    bench = UnoBench(args.bench)
    records = list(bench.records(args.split, args.setting))  # a missing or non-UTF-8 file: UnoBenchError
    for n, rec in enumerate(records, 1):
        _check_record(rec, f"{args.split}_{args.setting}.jsonl", n)
    if args.limit is not None:
        records = records[: args.limit]
    cfg_file = config_path(out)

    reasoner, given = make_reasoner(args, out)
    identity = {"bench": str(Path(args.bench).resolve()), "split": args.split, "setting": args.setting,
                "reasoner": args.reasoner, "model": args.model, "style": args.style, "icl": args.icl,
                "temperature": args.temperature, "limit": args.limit}
    if args.restart:
        out.unlink(missing_ok=True)
    elif out.exists() and cfg_file.is_file():
        try:
            raw = json.loads(cfg_file.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError):
            raw = None  # an unreadable config says nothing against resuming
        old = raw.get("identity") if isinstance(raw, dict) else None
        old = old if isinstance(old, dict) else {}
        # Every identity setting must match for a resumed run to continue the same predictions.
        diff = [k for k in identity if k in old and old[k] != identity[k]]
        if diff:
            raise UsageError(f"{out} holds predictions of another run ({', '.join(diff)} differ); "
                             "use another --out or --restart")

    done, good, damaged = read_done(out)
    if out.exists() and good < out.stat().st_size:
        with out.open("r+b") as fh:  # drop the torn tail
            fh.truncate(good)
    if args.retry_failed and any("error" in r for r in done.values()):
        done = {i: r for i, r in done.items() if "error" not in r}
        damaged = True
    if damaged:  # without the damaged lines (and failures being redone); their queries run again
        _rewrite(out, [done[i] for i in sorted(done)])

    config = {
        "identity": identity,
        "argv": list(sys.argv),
        "args": {k: v for k, v in vars(args).items() if not k.startswith("_")},
        "reasoner_settings": reasoner.settings() if hasattr(reasoner, "settings") else given,
        "reads_answer": bool(getattr(reasoner, "reads_answer", False)),
        "queries": len(records),
        "versions": versions(_VERSIONED),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    tmp = cfg_file.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(config, indent=1, default=str))
    os.replace(tmp, cfg_file)

    pending = [(i, r) for i, r in enumerate(records) if i not in done]
    inputs = frozenset(getattr(reasoner, "inputs", frozenset()))
    failures = sum(1 for r in done.values() if "error" in r)
    written = 0
    last = _LastImage()
    aborted, last_error = None, None
    try:
        with out.open("a", encoding="utf-8") as fh, _progress(args, len(records), len(done)) as advance:
            for start in range(0, len(pending), args.batch_size):
                chunk = pending[start:start + args.batch_size]
                batch = []
                for i, rec in chunk:
                    batch.append(build_request(bench, rec, args.setting, inputs, last))
                for (i, rec), req, (text, error) in zip(chunk, batch, _answer_batch(reasoner, batch)):
                    record = {"index": i, "image": rec.get("image"), "image_id": int(rec["image_id"]),
                              "query_object": rec.get("query_object"), "human": req.human,
                              "model_output": str(text)}
                    if hasattr(text, "fields"):  # a ScoredOutput: its confidence and edge probabilities
                        record.update(text.fields())
                    if error is not None:
                        record["error"] = error
                        failures += 1
                        last_error = error
                    _append(fh, record)
                    written += 1
                advance(len(chunk))
    except RunAborted as exc:
        aborted = str(exc)
    finally:
        if hasattr(reasoner, "close"):
            reasoner.close()
    total = len(done) + written
    sys.stderr.write(f"unograsp infer: {total}/{len(records)} queries in {out} "
                     f"({written} new, {failures} failed){' [oracle: reads the answer]' if config['reads_answer'] else ''}\n")
    if aborted:
        sys.stderr.write(f"unograsp infer: stopped: {aborted}; the {total} finished records are kept, "
                         "rerun the same command to go on\n")
        return 1
    if total and failures == total:
        first = next((r["error"] for r in done.values() if "error" in r), None) or last_error
        sys.stderr.write(f"unograsp infer: every record failed (first error: {str(first)[:200]})\n")
        return 1
    return 0


class _progress:
    """A rich progress bar (or nothing); ``advance(n)`` moves it."""

    def __init__(self, args: argparse.Namespace, total: int, completed: int) -> None:
        self.enabled = not args.no_progress and total > 0
        self.total, self.completed = total, completed

    def __enter__(self):
        if not self.enabled:
            return lambda n: None
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        self._p = Progress(TextColumn("infer"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                           TimeRemainingColumn(), transient=False)
        self._p.__enter__()
        task = self._p.add_task("infer", total=self.total, completed=self.completed)
        return lambda n: self._p.update(task, advance=n)

    def __exit__(self, *exc):
        if self.enabled:
            self._p.__exit__(*exc)
        return False
