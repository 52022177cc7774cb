"""Run a reasoner over a benchmark split and write predictions, resumably.

Each finished query is appended to PRED.jsonl as one released-form record
(``index, image, image_id, query_object, human, model_output``, plus
``confidence``, ``edge_probs`` and ``edge_prob_other`` from a reasoner that
gives them, :class:`~unograsp.reasoners.confidence.ScoredOutput`), flushed and
fsynced, so a restart of the same command (even after ``kill -9``) skips
what is done, drops a torn last line, and never duplicates a record. A
request its reasoner cannot answer becomes a record with an empty output and
an ``error`` field, counted in the summary. The resolved configuration and
package versions go to PRED.config.json beside the predictions, and the
content digest of every per-image file a query read to PRED.digests.jsonl
(rechecked on resume, so an image rewritten at the same size is found). The command
is :mod:`unograsp.commands.infer`; :func:`predict` is its run.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.errors import UsageError
from unograsp.progress import progress_bar
from unograsp.reasoners.base import Request
from unograsp.reasoners.failures import FailedOutput, RunAborted
from unograsp.runs import (JsonlLog, check_resume, file_digest, fingerprint, inside, listing_digest, read_identity,
                           settings_identity, write_json_atomic)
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


def digests_path(out: Path) -> Path:
    """PRED.digests.jsonl: the content digest of every per-image file, recorded when a query first used it."""
    stem = out.name[:-len(".jsonl")] if out.name.endswith(".jsonl") else out.name
    return out.with_name(stem + ".digests.jsonl")


def _stat(path: Path) -> list[int]:
    """What changes when a file is rewritten: size, mtime and ctime (ns), inode."""
    st = path.stat()
    return [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino]


class InputDigests:
    """The SHA-256 of each per-image file a run used, kept beside its predictions and rechecked on resume.

    The run's identity holds the names and sizes of the per-image files
    (hashing thousands of images at every start would cost more than many
    runs); this log holds their content, hashed once when a query first
    reads them, so a file rewritten at the same size is found on resume.
    With each digest go the file's size, mtime and ctime: a resume rehashes
    only a file whose stat differs (no tool sets a ctime back, so a file
    whose ctime is unchanged was not rewritten).
    """

    def __init__(self, path: Path, root: Path) -> None:
        def accept(rec: dict) -> dict | None:
            ok = isinstance(rec.get("file"), str) and isinstance(rec.get("sha256"), str)
            return rec if ok else None

        self.root = Path(root)
        self.log = JsonlLog(path, accept=accept)
        self.known = {r["file"]: r["sha256"] for r in self.log.records}
        self.stats = {r["file"]: r.get("stat") for r in self.log.records}
        self._pending: list[dict] = []

    def files(self, record: dict) -> list[str]:
        """The files (relative to the bench) a query reads: its image and its view's per-image files."""
        from unograsp.unobench import layout

        images = record.get("image") or []
        rels = [r for r in (images if isinstance(images, list) else [images]) if isinstance(r, str)]
        iid = int(record["image_id"])
        for folder in layout.IMAGE_FOLDERS:
            rel = layout.image_file(folder, iid)
            if rel not in rels and (self.root / rel).is_file():
                rels.append(rel)
        return rels

    def note(self, record: dict) -> None:
        """Hash the files of ``record`` that no earlier query of this run used (logged by :meth:`flush`)."""
        for rel in self.files(record):
            if rel not in self.known:
                stat = _stat(self.root / rel)
                self.known[rel] = file_digest(self.root / rel)
                self._pending.append({"file": rel, "sha256": self.known[rel], "stat": stat})

    def flush(self) -> None:
        """Make the digests noted so far durable (one fsync), before the answers that used them are kept."""
        self.log.extend(self._pending)
        self._pending = []

    def check(self, reused: list[dict], where: str) -> None:
        """Refuse a resume when a file that a reused query read has other content now.

        Files of reused queries from a run that kept no digests are hashed now (trusted from here on).

        Raises:
            UsageError: naming the first file that changed.
        """
        seen: set[str] = set()
        for record in reused:
            for rel in self.files(record):
                if rel in seen:
                    continue
                seen.add(rel)
                if rel not in self.known:
                    self.note(record)
                    continue
                p = self.root / rel
                if p.is_file() and self.stats.get(rel) is not None and self.stats[rel] == _stat(p):
                    continue  # not rewritten since it was hashed
                now = file_digest(p) if p.is_file() else None
                if now != self.known[rel]:
                    raise UsageError(f"{where} was made from other per-image files: {rel} "
                                     f"{'is gone' if now is None else 'has other content'} since a query used it; "
                                     "rerun on the same bench, use another --out, or pass --restart")
        self.flush()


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


#: The version of :func:`_target_segment`'s rule, part of a degraded bench's run identity.
TARGET_SEGMENT_RULE = "target segment/1"


def _target_segment(bench: Any, image_id: int, target_text: str, instance_map: Any) -> str:
    """``object N`` as the segment a user points at when the segmenter's map has no segment of its own for N
    (merged into another; :func:`unograsp.sim.segmenter.segment_of`, the robot's rule), else as it is.

    The question names the mark drawn from the labels; a reasoner that reads the segmenter's map is asked
    about the segment under it, and eval maps its answer back (:func:`unograsp.sim.segmenter.object_ids`).
    """
    segments = getattr(bench, "segments", None)
    mapping = segments(image_id) if callable(segments) else None
    if not mapping:
        return target_text
    from unograsp.reasoners.questions import som_target_id
    from unograsp.sim.segmenter import segment_of

    target = som_target_id(target_text)
    if target is None:
        return target_text
    asked = segment_of(target, mapping, instance_map)  # pixels are counted only for a target merged away
    return target_text if asked == target else f"object {asked}"


class _DepthCheck:
    """:func:`unograsp.scene.depth_problem` once per image: why its depth is unusable, or None."""

    def __init__(self) -> None:
        self._seen: dict[int, str | None] = {}

    def get(self, bench: Any, req: Request) -> str | None:
        if req.image_id not in self._seen:
            from unograsp.scene import depth_problem

            if req.depth is None:
                self._seen[req.image_id] = None  # no depth in the bench: the reasoner says what it needs
            else:
                masks = (req.instance_map if req.instance_map is not None
                         else _observed(bench, "instance_map", req.image_id))
                shape = np.asarray(req.rgb).shape[:2] if req.rgb is not None else None
                self._seen[req.image_id] = depth_problem(req.depth, masks, shape)
        return self._seen[req.image_id]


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
        if setting == "som":
            req.target_text = _target_segment(bench, image_id, req.target_text, req.instance_map)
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
# How fast and how often it asks, not what: a server's address is part of the identity (normalised), since
# two servers may serve different models under one name.
_NOT_IN_IDENTITY = frozenset({"rpm", "retries", "concurrency", "timeout", "base_delay", "cache_path", "api_key_env"})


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
    observed: dict[str, Any] = {}
    if any((root / f).is_dir() for f in layout.OBSERVED_FOLDERS):  # absent from ideal benches' identity
        inputs["observed files"] = listing_digest(root, layout.OBSERVED_FOLDERS)
        # How a question is put to a reasoner that reads the segmenter's map (a target merged away is asked
        # about the segment over it): predictions made before that rule must not be resumed into one file.
        observed["segment_questions"] = TARGET_SEGMENT_RULE
    return fingerprint(command="infer", bench_files=inputs, split=split, setting=setting,
                       reasoner=reasoner, icl=icl, icl_split=icl_split if icl else None,
                       reasoner_settings=settings_identity(settings, _NOT_IN_IDENTITY), **observed)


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
        digests_path(out).unlink(missing_ok=True)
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
    digests = InputDigests(digests_path(out), Path(bench.root))
    digests.check([records[i] for i in sorted(done) if i < len(records)], str(out))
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
    unusable_depth = _DepthCheck()
    aborted, last_error = None, None
    try:
        with log, digests.log, progress_bar(len(records), disable=not progress, label="infer", completed=len(done)) as advance:
            for start in range(0, len(pending), batch_size):
                chunk = pending[start:start + batch_size]
                batch, problems = [], []
                for i, rec in chunk:
                    digests.note(rec)  # before the answer is kept: a resume can always recheck it
                    batch.append(build_request(bench, rec, setting, inputs, last))
                    problems.append(unusable_depth.get(bench, batch[-1]) if "depth" in inputs else None)
                digests.flush()
                # A view whose depth cannot support an answer is a counted failure, never asked.
                asked = iter(_answer_batch(reasoner, [r for r, p in zip(batch, problems) if p is None])
                             if any(p is None for p in problems) else [])
                answers = [("", f"depth: {p}") if p else next(asked) for p in problems]
                for (i, rec), req, (text, error) in zip(chunk, batch, answers):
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
