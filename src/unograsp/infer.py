"""Run a reasoner over a benchmark split and write predictions, resumably.

Each finished query is appended to PRED.jsonl as one released-form record
(``index, image, image_id, query_object, human, model_output``, plus
``confidence``, ``edge_probs`` and ``edge_prob_other`` from a reasoner that
gives them, :class:`~unograsp.reasoners.confidence.ScoredOutput`), flushed and
fsynced, so a restart of the same command (even after ``kill -9``) skips
what is done, drops a torn last line, and never duplicates a record. A
request its reasoner cannot answer becomes a record with an empty output and
an ``error`` field, counted in the summary. The resolved configuration and
package versions go to PRED.config.json beside the predictions. The command
is :mod:`unograsp.commands.infer`; :func:`predict` is its run.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError
from unograsp.progress import progress_bar
from unograsp.reasoners.base import Request
from unograsp.reasoners.failures import FailedOutput, RunAborted
from unograsp.runs import (JsonlLog, check_resume, file_digest, fingerprint, inside, listing_digest, read_identity,
                           write_json_atomic)
from unograsp.versions import versions

_VERSIONED = ("unograsp", "numpy", "opencv-python-headless", "torch", "transformers", "qwen-vl-utils",
              "vllm", "openai", "google-genai")


# ----------------------------------------------------------- prediction file

def read_done(path: Path) -> tuple[dict[int, dict], int, bool]:
    """Finished records by index, the byte length of the file's intact part, and whether a line is damaged.

    The file is read by :class:`unograsp.runs.JsonlLog` (the one rule for
    every log): a last line without its newline (a write cut short) is cut
    off the file; a complete line that is not a record (a damaged middle
    line) is skipped, so only its query is redone, and the caller rewrites
    the file without it.
    """
    from unograsp.runs import JsonlLog

    log = JsonlLog(path, accept=_accept_record)
    done: dict[int, dict] = {}
    for rec in log.records:
        done.setdefault(rec["index"], rec)
    size = path.stat().st_size if path.is_file() else 0
    return done, size, log.damaged > 0 or len(done) < len(log.records)


def _accept_record(rec: dict) -> dict | None:
    """A parsed line as a record with an int ``index`` >= 0 and a text ``model_output``, or None."""
    index = rec.get("index")
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        return None
    if not isinstance(rec.get("model_output", ""), str):
        return None
    return rec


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


def _observed(bench: Any, kind: str, image_id: int) -> Any:
    """What the camera and segmenter observed (a bench with observed_* folders), else the ideal file."""
    reader = getattr(bench, f"observed_{kind}", None) or getattr(bench, kind)
    return reader(image_id)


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
        req.depth = last.get(image_id, "depth", lambda: _observed(bench, "depth", image_id))
    if "instance_map" in inputs:
        req.instance_map = last.get(image_id, "instance_map", lambda: _observed(bench, "instance_map", image_id))
    if "intrinsics" in inputs:
        req.intrinsics = bench.camera(image_id)
    if "names" in inputs:
        req.names = names
    return req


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


def check_record(rec: dict, path: str, n: int, root: Any = None) -> None:
    """A VQA record the runner can turn into a request, or a UsageError naming its line.

    Its image must lie inside the bench (``root``): a reasoner may send it to a server.
    """
    where = f"{path}, record {n}"
    if root is not None:
        images = rec.get("image")
        for rel in (images if isinstance(images, list) else [] if images is None else [images]):
            inside(root, rel, f"{where}: image")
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


# Reasoner settings that change how answers are fetched, not what they are.
# (base_url too: a server that comes back at another address serves the same model, which is kept.)
_NOT_IN_IDENTITY = frozenset({"rpm", "retries", "concurrency", "timeout", "base_delay", "cache_path", "api_key_env",
                              "base_url"})


def run_identity(bench: str | Path, split: str, setting: str, reasoner: str, settings: dict[str, Any],
                 icl: bool = False, icl_split: str = "train") -> dict[str, Any]:
    """What this run's predictions depend on: the records' and GT's content, the options, the reasoner settings.

    ``--limit`` is left out: a record's prediction does not depend on how
    many others run, so a longer run may continue a shorter one.
    """
    from unograsp.unobench import layout

    root = Path(bench)
    inputs = {}
    names = [layout.records_name(split, setting), layout.gt_name(split)]
    names += sorted(f"{layout.META}/{p.name}" for p in (root / layout.META).glob("*.json"))
    for name in names:
        if (root / name).is_file():
            inputs[name] = file_digest(root / name)
    # The per-image files are too many to hash at every start: their names and sizes stand for them.
    inputs["per-image files"] = listing_digest(root, layout.IMAGE_FOLDERS)
    if any((root / f).is_dir() for f in layout.OBSERVED_FOLDERS):  # absent from ideal benches' identity
        inputs["observed files"] = listing_digest(root, layout.OBSERVED_FOLDERS)
    return fingerprint(command="infer", bench_files=inputs, split=split, setting=setting,
                       reasoner=reasoner, icl=icl, icl_split=icl_split if icl else None,
                       reasoner_settings={k: v for k, v in settings.items() if k not in _NOT_IN_IDENTITY})


def predict(out: Path, bench: Any, records: list[dict], reasoner: Any, settings: dict, identity: dict, *,
            setting: str, batch_size: int = 8, restart: bool = False, retry_failed: bool = False,
            progress: bool = True, options: dict[str, Any] | None = None) -> int:
    """Answer ``records`` into ``out`` (resuming what is done there), write PRED.config.json; returns the exit code.

    The caller holds the file's :class:`~unograsp.runs.OutputLock`.

    Args:
        out: the predictions JSONL.
        bench: the :class:`~unograsp.unobench.UnoBench` the records come from.
        records: the VQA records to answer, checked (:func:`check_record`).
        reasoner: the built reasoner; ``settings`` what it runs with, ``identity`` :func:`run_identity`.
        setting: ``som`` or ``nlp``.
        batch_size: requests per reasoner call.
        restart: discard ``out`` instead of resuming it.
        retry_failed: on resume, redo records that failed.
        progress: show a progress bar (:func:`unograsp.progress.progress_bar`).
        options: the command's options, recorded in the config file.

    Returns:
        0, or 1 when the run was stopped (:class:`RunAborted`) or every record failed.

    Raises:
        UsageError: ``out`` holds predictions of another run, or without their config file.
    """
    cfg_file = config_path(out)
    if restart:
        out.unlink(missing_ok=True)
    elif out.exists() and out.stat().st_size:
        stored = read_identity(cfg_file)
        if stored is None:
            raise UsageError(f"{out} holds predictions without their {cfg_file.name}, so a resume cannot be "
                             "checked; use another --out or --restart")
        check_resume(stored, identity, str(out))

    done, _, damaged = read_done(out)
    if retry_failed and any("error" in r for r in done.values()):
        done = {i: r for i, r in done.items() if "error" not in r}
        damaged = True
    log = JsonlLog(out)
    if damaged:  # without the damaged lines (and failures being redone); their queries run again
        log.rewrite([done[i] for i in sorted(done)])

    config = {
        "identity": identity,
        "argv": list(sys.argv),
        "args": dict(options or {}),
        "reasoner_settings": settings,
        "reads_answer": bool(getattr(reasoner, "reads_answer", False)),
        "queries": len(records),
        "versions": versions(_VERSIONED),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    write_json_atomic(cfg_file, config)

    pending = [(i, r) for i, r in enumerate(records) if i not in done]
    inputs = frozenset(getattr(reasoner, "inputs", frozenset()))
    failures = sum(1 for r in done.values() if "error" in r)
    written = 0
    last = _LastImage()
    aborted, last_error = None, None
    try:
        with log, progress_bar(len(records), disable=not progress, label="infer", completed=len(done)) as advance:
            for start in range(0, len(pending), batch_size):
                chunk = pending[start:start + batch_size]
                batch = []
                for i, rec in chunk:
                    batch.append(build_request(bench, rec, setting, inputs, last))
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
                    log.append(record)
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
