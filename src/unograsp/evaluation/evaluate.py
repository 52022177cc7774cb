"""Score predictions against ground truth under the official or strict protocol (spec §5).

The two protocols are two small :class:`Protocol` option sets over one code
path. Predictions are joined to GT rows by ``(image_id, query_object)``:

- official (what the released ``evaluate_som.py`` / ``evaluate_nlp.py`` do):
  predictions and GT rows are dicts keyed by the join key, so a later
  duplicate replaces an earlier one (last wins); a GT query without a usable
  prediction is skipped; records that cannot be keyed are skipped.
- strict: the first prediction of a key is kept and later ones are counted
  as ``duplicates``; every GT query is scored, a missing or unusable
  prediction (and a parse failure) as an empty one (SR 0, MP_NED 1).

Both count what they could not use: ``malformed_lines`` (not JSON),
``invalid_records`` (no image id, query object or output),
``unknown_predictions`` (a key not in the GT), ``duplicates``, and for NLP
``missing_masks`` (each unreadable map file once) and ``mask_failures``
(predictions whose map was missing: the official protocol reads every point
as a miss, as the released tool does; strict scores them as empty).

All text parsing goes through :mod:`unograsp.traces`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from unograsp import traces
from unograsp.evaluation.metrics import OFFICIAL_EPS, mp_ned, pairs_of_paths, set_prf
from unograsp.evaluation.readers import as_int, image_id_of

GROUPS = ("No-Occ", "Easy", "Medium", "Hard")
METRICS = ("SR-P", "SR-R", "SR-F1", "OP", "OR", "F1_rel", "MP_NED")
PATH_METRICS = ("OP", "OR", "F1_rel", "MP_NED")
REAL_CROP_OFFSET = (372, 0)  # (1944 - 1200) / 2: real images are centre-cropped to 1200x1200
_MISS_MAP = np.zeros((1, 1), dtype=np.int32)  # a map where every point is background


@dataclass(frozen=True)
class Protocol:
    """One evaluation protocol as a set of options.

    Attributes:
        name: ``"official"`` or ``"strict"``; also the parser mode passed to traces.
        eps: additive epsilon of the P/R/F1 denominators (0 = strict rule).
        skip_missing: a GT query without a usable prediction is not scored.
        last_duplicate_wins: which of several predictions of one key is used.
        failure_is_empty: a prediction that fails to parse scores as an empty one.
    """

    name: str
    eps: float
    skip_missing: bool
    last_duplicate_wins: bool
    failure_is_empty: bool


OFFICIAL = Protocol("official", OFFICIAL_EPS, skip_missing=True, last_duplicate_wins=True, failure_is_empty=False)
STRICT = Protocol("strict", 0.0, skip_missing=False, last_duplicate_wins=False, failure_is_empty=True)
PROTOCOLS = {"official": OFFICIAL, "strict": STRICT}


@dataclass(slots=True)
class GTQuery:
    """One ground-truth query, ready to score against."""

    image_id: int
    target: int
    tops: frozenset[int]
    paths: list[list[int]]
    pairs: set[tuple[int, int]]
    difficulty: str


def prepare_gt(rows: Sequence[Any], setting: str, protocol: Protocol) -> tuple[list[GTQuery], dict, list[int | None], int]:
    """Turn GT rows into unique queries.

    Like the released tools: rows are keyed by ``(image_id, query_object)``
    (official: a later duplicate row replaces an earlier one but keeps its
    place; strict: the first row stays, as for predictions), empty
    ``occlusion_paths`` mean ``[[target]]``, missing ``top_objects`` are the
    paths' first ids, a missing ``new_difficulty`` is ``"Easy"``, and under the
    official NLP protocol a query whose GT paths all have length 1 is No-Occ.

    Returns:
        ``(queries, index_of_key, query_of_row, invalid_rows)``; ``query_of_row[i]``
        is the query index of row ``i`` (``None`` for an unusable row), which the
        challenge format's ``test_index`` needs.
    """
    queries: list[GTQuery] = []
    index: dict[tuple[int, int], int] = {}
    of_row: list[int | None] = []
    invalid = 0
    for row in rows:
        q = _gt_query(row, setting, protocol) if isinstance(row, dict) else None
        if q is None:
            invalid += 1
            of_row.append(None)
            continue
        key = (q.image_id, q.target)
        if key in index:
            # Same duplicate rule as for predictions, so both sides of a join agree.
            if protocol.last_duplicate_wins:
                queries[index[key]] = q
        else:
            index[key] = len(queries)
            queries.append(q)
        of_row.append(index[key])
    return queries, index, of_row, invalid


def _gt_query(row: dict, setting: str, protocol: Protocol) -> GTQuery | None:
    image_id, target = image_id_of(row), as_int(row.get("query_object"))
    if image_id is None or target is None:
        return None
    try:
        paths = [list(map(int, p)) for p in (row.get("occlusion_paths") or ())] or [[target]]
        tops = row.get("top_objects")
        tops = frozenset(map(int, tops)) if tops is not None else frozenset(p[0] for p in paths)
    except (TypeError, ValueError, IndexError):
        return None
    difficulty = row.get("new_difficulty", "Easy")
    if setting == "nlp" and protocol.name == "official" and all(len(p) == 1 for p in paths):
        difficulty = "No-Occ"
    return GTQuery(image_id, target, tops, paths, pairs_of_paths(paths), str(difficulty))


def _score(gt: GTQuery, answer: Iterable[int], paths: list[list[int]] | None, eps: float) -> tuple:
    sr = set_prf(answer, gt.tops, eps)
    if paths is None:  # answers only (challenge format): no path metrics
        return (*sr, None, None, None, None)
    return (*sr, *set_prf(pairs_of_paths(paths), gt.pairs, eps), mp_ned(paths, gt.paths))


def point_ids(points: Iterable[Sequence[float]], instance_map: np.ndarray, offset: tuple[float, float]) -> list[int]:
    """Object ids under pixel points ``(x, y)`` (read as :func:`traces.point_id` reads them), misses dropped.

    Used for the challenge format, whose NL outputs are bare points with no text to parse.
    """
    ids = (traces.point_id(instance_map, x, y, offset) for x, y in points)
    return [i for i in ids if i > 0]


def _challenge_output(output: Any, setting: str) -> list | None:
    """Validate a challenge ``output``: ids (SoM) or ``[x, y]`` points (NL); ``None`` if malformed."""
    if setting == "som" and as_int(output) is not None:
        return [as_int(output)]  # literal_eval of "[3]" and "3" both count in the released tool
    if not isinstance(output, list):
        return None
    if setting == "som":
        ids = [as_int(x) for x in output]
        return None if any(i is None for i in ids) else ids
    points = []
    for pt in output:
        if not (isinstance(pt, (list, tuple)) and len(pt) == 2):
            return None
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in pt):
            return None
        points.append((float(pt[0]), float(pt[1])))
    return points


def evaluate(
    gt_rows: Sequence[Any],
    predictions: Iterable[Any],
    setting: str,
    protocol: Protocol | str = OFFICIAL,
    instance_map_loader: Callable[[int], np.ndarray | None] | None = None,
    real_crop: bool = False,
    challenge: bool = False,
    malformed_lines: int = 0,
) -> dict[str, Any]:
    """Score predictions against GT rows.

    Args:
        gt_rows: the GT file's rows (spec §4).
        predictions: prediction records ``{"image_id", "query_object", "model_output", ...}``,
            or challenge records ``{"test_index", "output"}`` when ``challenge``.
        setting: ``"som"`` or ``"nlp"``.
        protocol: :data:`OFFICIAL`, :data:`STRICT` or their name.
        instance_map_loader: ``image_id -> map or None`` (NLP only), e.g. a
            :class:`~unograsp.evaluation.readers.MaskLoader`.
        real_crop: add ``(372, 0)`` to predicted points before the lookup.
        challenge: the predictions are a challenge submission (answers only,
            so path metrics are reported as ``None``).
        malformed_lines: lines the reader could not parse, reported as they are.

    Returns:
        The ``--json`` schema of DESIGN.md plus the counters named in the module docstring.
    """
    proto = PROTOCOLS[protocol] if isinstance(protocol, str) else protocol
    if setting not in ("som", "nlp"):
        raise ValueError(f"setting must be 'som' or 'nlp', got {setting!r}")
    if setting == "nlp" and instance_map_loader is None:
        raise ValueError("the nlp setting needs an instance_map_loader")
    queries, index, of_row, gt_invalid = prepare_gt(gt_rows, setting, proto)
    offset = REAL_CROP_OFFSET if real_crop else (0, 0)
    counts = {"invalid_records": 0, "unknown_predictions": 0, "duplicates": 0}

    # Join: query index -> the prediction record used for it.
    chosen: dict[int, Any] = {}
    for rec in predictions:
        qi = _join(rec, index, of_row, challenge, counts)
        if qi is None:
            continue
        if qi in chosen:
            counts["duplicates"] += 1
            if not proto.last_duplicate_wins:
                continue
        chosen[qi] = rec

    scores: list[tuple | None] = [None] * len(queries)
    parse_failures = mask_failures = 0
    # Visiting by image keeps each instance map hot: it is loaded once.
    for qi in sorted(chosen, key=lambda i: (queries[i].image_id, i)):
        gt, rec = queries[qi], chosen[qi]
        imap = None
        if setting == "nlp":
            imap = instance_map_loader(gt.image_id)
            if imap is None:
                mask_failures += 1
        answer, paths, ok = _parse(rec, gt, setting, proto, imap, offset, challenge)
        if not ok:
            parse_failures += 1
        if imap is None and setting == "nlp" and proto.failure_is_empty:
            answer, paths = [], ([] if not challenge else None)
        scores[qi] = _score(gt, answer, paths, proto.eps)

    empty = [] if not challenge else None
    for qi, gt in enumerate(queries):
        if scores[qi] is None and not proto.skip_missing:
            scores[qi] = _score(gt, [], empty, proto.eps)

    result = _aggregate(queries, scores, proto, setting)
    result["coverage"] = {"gt": len(queries), "predicted": len(chosen), "scored": sum(s is not None for s in scores)}
    result["parse_failures"] = parse_failures
    result.update(counts)
    result["malformed_lines"] = malformed_lines
    result["gt_invalid_rows"] = gt_invalid
    result["path_metrics"] = not challenge
    result["real_crop"] = bool(real_crop)
    result["challenge"] = bool(challenge)
    if setting == "nlp":
        missing = getattr(instance_map_loader, "missing", {})
        result["mask_failures"] = mask_failures
        result["missing_masks"] = sorted(missing.values())
    return result


def _join(rec: Any, index: dict, of_row: list, challenge: bool, counts: dict) -> int | None:
    if not isinstance(rec, dict):
        counts["invalid_records"] += 1
        return None
    if challenge:
        ti = as_int(rec.get("test_index"))
        if ti is None or "output" not in rec:
            counts["invalid_records"] += 1
            return None
        if not 0 <= ti < len(of_row) or of_row[ti] is None:
            counts["unknown_predictions"] += 1
            return None
        return of_row[ti]
    image_id, target = image_id_of(rec), as_int(rec.get("query_object"))
    if image_id is None or target is None or "model_output" not in rec:
        counts["invalid_records"] += 1
        return None
    qi = index.get((image_id, target))
    if qi is None:
        counts["unknown_predictions"] += 1
    return qi


def _parse(rec, gt: GTQuery, setting, proto: Protocol, imap, offset, challenge):
    """``(answer, paths, ok)`` of one prediction; paths are ``None`` for challenge records."""
    if challenge:
        out = _challenge_output(rec.get("output"), setting)
        if out is None:
            return [], None, False
        if setting == "som":
            return out, None, True
        return point_ids(out, _MISS_MAP if imap is None else imap, offset), None, True
    text = rec.get("model_output")
    if not isinstance(text, str):
        text = ""
    if setting == "som":
        parsed = traces.parse_som(text, gt.target, protocol=proto.name)
    else:
        # A missing map reads every point as background, as the released tool does.
        parsed = traces.parse_nlp(text, gt.target, _MISS_MAP if imap is None else imap, offset=offset, protocol=proto.name)
    if not parsed.ok and proto.failure_is_empty:
        return [], [], False
    return parsed.answer, parsed.paths, parsed.ok


def _aggregate(queries: list[GTQuery], scores: list[tuple | None], proto: Protocol, setting: str) -> dict[str, Any]:
    per_group: dict[str, list[tuple]] = {g: [] for g in GROUPS}
    ungrouped = 0
    for gt, s in zip(queries, scores):
        if s is None:
            continue
        if gt.difficulty in per_group:
            per_group[gt.difficulty].append(s)
        else:
            ungrouped += 1
    groups = {}
    for g in GROUPS:
        rows = per_group[g]
        entry: dict[str, Any] = {"n": len(rows)}
        for k, name in enumerate(METRICS):
            col = [r[k] for r in rows]
            # np.mean, as the released tools use, so the official numbers match to the bit.
            entry[name] = float(np.mean(col)) if col and col[0] is not None else None
        groups[g] = entry
    balanced = 0.25 * sum(groups[g]["SR-F1"] or 0.0 for g in GROUPS)
    return {"protocol": proto.name, "setting": setting, "groups": groups, "balanced_sr_f1": balanced, "ungrouped": ungrouped}
