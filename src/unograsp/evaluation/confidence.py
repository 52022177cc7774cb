"""How good a reasoner's confidences are: ECE, NLL and Brier of its edges and answers, and a coverage curve.

Pure functions over numbers, plus :func:`confidence_report`, which pairs the
``confidence`` and ``edge_probs`` a prediction record may carry
(:class:`unograsp.reasoners.confidence.ScoredOutput`) with the GT rows:

- an answer is correct when its objects are exactly the GT's top set;
- an edge ``A over B`` is judged only where the GT says everything about B: B is
  the target or one of its ancestors, so every obstructor of B is in the
  target's graph and the edge is true exactly when it is on a GT path. A GT
  edge there that the record does not list counts at the record's
  ``edge_prob_other`` (the reasoner's probability for pairs it did not
  consider; 0 when absent); unlisted non-edges are not counted. Each
  (image, B, A) is counted once, however many queries list it.

A value is scored only when it is a probability: a number (not a bool) in
[0, 1]. Anything else (missing, a string, NaN, 7.5, -2) is never clipped into
range and scored; it is counted under ``unusable`` and shown, as are edge
keys that are not ``"B>A"`` of two object ids or that name a self-edge.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

import numpy as np

#: Clip for NLL: a certain wrong answer costs -log(1e-6) = 13.8 nats, not infinity.
NLL_EPS = 1e-6
BINS = 15
COVERAGES = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


def ece(p: Sequence[float], y: Sequence[float], bins: int = BINS) -> float:
    """Expected calibration error: per equal-width bin |mean p - mean y|, weighted by the bin's share."""
    p, y = np.asarray(p, float), np.asarray(y, float)
    if not len(p):
        return float("nan")
    idx = np.minimum((p * bins).astype(int), bins - 1)
    n = np.bincount(idx, minlength=bins)
    sp = np.bincount(idx, weights=p, minlength=bins)
    sy = np.bincount(idx, weights=y, minlength=bins)
    return float(np.abs(sp - sy).sum() / len(p))


def nll(p: Sequence[float], y: Sequence[float], eps: float = NLL_EPS) -> float:
    """Mean negative log-likelihood (nats) of binary outcomes, probabilities clipped to [eps, 1 - eps]."""
    p, y = np.clip(np.asarray(p, float), eps, 1 - eps), np.asarray(y, float)
    return float(-(y * np.log(p) + (1 - y) * np.log(1 - p)).mean()) if len(p) else float("nan")


def brier(p: Sequence[float], y: Sequence[float]) -> float:
    """Mean squared error of probabilities against binary outcomes."""
    p, y = np.asarray(p, float), np.asarray(y, float)
    return float(((p - y) ** 2).mean()) if len(p) else float("nan")


def scores(p: Sequence[float], y: Sequence[float]) -> dict[str, Any]:
    """``{n, positives, ece, nll, brier}`` of one set of probabilities."""
    return {"n": len(p), "positives": int(np.sum(y)), "ece": ece(p, y), "nll": nll(p, y), "brier": brier(p, y)}


def coverage_curve(conf: Sequence[float], correct: Sequence[float], quality: Sequence[float] | None = None,
                   coverages: Iterable[float] = COVERAGES) -> list[dict[str, Any]]:
    """Answer only the most confident share of queries: per coverage, the threshold, accuracy and mean quality.

    Ties in confidence are broken by query order (stable sort), so a constant confidence gives the
    plain accuracy of the first queries.
    """
    conf, correct = np.asarray(conf, float), np.asarray(correct, float)
    q = np.asarray(quality if quality is not None else correct, float)
    order = np.argsort(-conf, kind="stable")
    out = []
    for c in coverages:
        k = max(1, int(math.ceil(c * len(conf)))) if len(conf) else 0
        sel = order[:k]
        out.append({"coverage": float(c), "answered": int(k),
                    "min_confidence": float(conf[sel].min()) if k else None,
                    "accuracy": float(correct[sel].mean()) if k else None,
                    "mean_sr_f1": float(q[sel].mean()) if k else None})
    return out


#: The largest object id an edge key may name (ids are int32 in instance maps).
MAX_ID = 2**31 - 1


def probability(value: Any) -> float | None:
    """``value`` when it is a probability (an int or float, not a bool, finite, in [0, 1]); else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    v = float(value)
    return v if 0.0 <= v <= 1.0 else None  # NaN fails both comparisons


def edge_key(key: Any) -> tuple[int, int] | None:
    """An edge key as its (obstructed, obstructor) pair when it names two different object ids; else None.

    The notation is :func:`unograsp.reasoners.confidence.parse_edge_key`'s; on top of it, only ASCII
    digits (``int`` reads other scripts' digits too), no self-edge, and ids up to :data:`MAX_ID`.
    """
    from unograsp.reasoners.confidence import parse_edge_key

    text = str(key)
    pair = parse_edge_key(text) if text.isascii() else None
    return pair if pair is not None and pair[0] != pair[1] and max(pair) <= MAX_ID else None


def _gt_graph(row: dict) -> tuple[set[int], set[tuple[int, int]]]:
    """The target's graph from its GT paths (top first): its nodes and its ``(b, a)`` edges."""
    nodes: set[int] = {int(row["query_object"])}
    edges: set[tuple[int, int]] = set()
    for path in row.get("occlusion_paths") or []:
        path = [int(v) for v in path]
        nodes.update(path)
        for top, below in zip(path, path[1:]):
            edges.add((below, top))
    return nodes, edges


def answer_confidences(gt_rows: Sequence[dict], predictions: Iterable[dict],
                       per_query: Sequence[dict]) -> tuple[list[float], list[float], list[float]]:
    """``(confidences, correct, SR-F1)`` of the scored records that carry a confidence, in record order.

    ``correct`` is 1 when the answer the evaluator read (``per_query``) is exactly the GT's top set.
    """
    gt = {(int(r["image_id"]), int(r["query_object"])): r for r in gt_rows}
    read = {(int(q["image_id"]), int(q["query_object"])): q for q in per_query}
    conf, correct, quality = [], [], []
    for rec in predictions:
        try:
            key = (int(rec["image_id"]), int(rec["query_object"]))
        except (KeyError, TypeError, ValueError):
            continue
        row, q, c = gt.get(key), read.get(key), probability(rec.get("confidence")) if isinstance(rec, dict) else None
        if row is None or q is None or c is None:
            continue
        conf.append(c)
        correct.append(float({int(v) for v in (q.get("answer") or [])} == {int(v) for v in row.get("top_objects") or []}))
        quality.append(float(q.get("SR-F1") or 0.0))
    return conf, correct, quality


def confidence_report(gt_rows: Sequence[dict], predictions: Iterable[dict],
                      per_query: Sequence[dict] | None = None) -> dict[str, Any] | None:
    """Answer and edge calibration of the records that carry confidences; None when none does.

    Args:
        gt_rows: the GT file's rows.
        predictions: prediction records (``image_id``, ``query_object``, ``confidence``, ``edge_probs``).
        per_query: the evaluator's per-query records (``image_id``, ``query_object``, ``answer``, ``SR-F1``);
            when given, correctness and SR-F1 come from the answers the evaluator read, else from none.
    """
    from unograsp.reasoners.confidence import parse_edge_key

    predictions = list(predictions)
    conf, correct, quality = answer_confidences(gt_rows, predictions, per_query or [])
    gt = {(int(r["image_id"]), int(r["query_object"])): r for r in gt_rows}
    ep, ey = [], []
    seen_pairs: set[tuple[int, int, int]] = set()
    bad = {"confidence": 0, "edge_prob": 0, "edge_key": 0, "edge_prob_other": 0}
    absent = 0  # records without a confidence: missing only where the run gives confidences at all
    for rec in predictions:
        try:
            key = (int(rec["image_id"]), int(rec["query_object"]))
        except (KeyError, TypeError, ValueError):
            continue
        row = gt.get(key)
        if row is None:
            continue
        if "confidence" not in rec:
            absent += 1
        elif probability(rec["confidence"]) is None:
            bad["confidence"] += 1  # not a number, or outside [0, 1]: never clipped into range and scored
        probs = rec.get("edge_probs")
        if not isinstance(probs, dict):
            bad["edge_prob"] += "edge_probs" in rec  # present but not an object of probabilities
            continue
        nodes, edges = _gt_graph(row)
        other = probability(rec.get("edge_prob_other", 0.0))
        if other is None:
            # Its unlisted GT edges would be scored at a made-up value: the record's edges are left out.
            bad["edge_prob_other"] += 1
            continue
        listed: dict[tuple[int, int], float] = {}
        for k, v in probs.items():
            pair, p = edge_key(k), probability(v)
            if pair is None:
                bad["edge_key"] += 1
            elif p is None:
                bad["edge_prob"] += 1
            else:
                listed[pair] = p
        for pair in set(listed) | edges:
            b, a = pair
            if b not in nodes or (key[0], b, a) in seen_pairs:
                continue
            seen_pairs.add((key[0], b, a))
            ep.append(listed.get(pair, other))
            ey.append(float(pair in edges))
    if conf or bad["confidence"]:
        bad["confidence"] += absent
    if not conf and not ep and not any(bad.values()):
        return None
    out: dict[str, Any] = {"unusable": bad}
    if conf:
        out["answer"] = {**scores(conf, correct), "accuracy": float(np.mean(correct)),
                         "curve": coverage_curve(conf, correct, quality)}
    if ep:
        out["edges"] = scores(ep, ey)
    return out


def format_report(rep: dict[str, Any]) -> str:
    """The report as text lines for the terminal."""
    lines = []
    for what in ("answer", "edges"):
        s = rep.get(what)
        if s:
            lines.append(f"confidence of {'answers' if what == 'answer' else 'edges'}: n {s['n']}, ECE {s['ece']:.4f}, NLL {s['nll']:.4f}, "
                         f"Brier {s['brier']:.4f}" + (f", accuracy {100 * s['accuracy']:.1f}%" if what == "answer" else ""))
    bad = rep.get("unusable") or {}
    if any(bad.values()):
        lines.append(f"not scored: {bad.get('confidence', 0)} confidences and {bad.get('edge_prob', 0)} edge "
                     "probabilities that are missing, not numbers or outside [0, 1]; "
                     f"{bad.get('edge_key', 0)} edge keys that are malformed or self-edges; "
                     f"{bad.get('edge_prob_other', 0)} records whose edge_prob_other is no probability")
    curve = (rep.get("answer") or {}).get("curve")
    if curve:
        lines.append("coverage  answered  min conf  accuracy  SR-F1")
        for c in curve:
            lines.append(f"{100 * c['coverage']:7.0f}%  {c['answered']:8d}  {c['min_confidence']:8.3f}  "
                         f"{100 * c['accuracy']:7.1f}%  {100 * c['mean_sr_f1']:5.1f}")
    return "\n".join(lines)
