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

GT rows are checked by :func:`~unograsp.evaluation.readers.check_gt_row`:
a row of the wrong type raises :class:`~unograsp.evaluation.readers.GTRowError`.

A record without ``model_output`` is read as an empty output under the
official protocol (the released SoM tool does so) and is invalid under strict.

Both count what they could not use: ``malformed_lines`` (not JSON),
``invalid_records`` (no image id or query object; strict: no output),
``unknown_predictions`` (a key not in the GT), ``duplicates``, and for NLP
``missing_masks`` (each unreadable map file once) and ``mask_failures``
(predictions whose map was missing: the official protocol reads every point
as a miss, as the released tool does; strict scores them as empty).

Beside the aggregates, ``evaluate`` returns ``queries``: one record per
scored query (its id, group, parsed answer and paths, each metric as a
fraction, the parse error), so that a group's mean of a metric over these
records is the table's figure. NLP results also count the coordinates read
(``points``: parsed, hits, misses), as the released tool prints them.

All text parsing goes through :mod:`unograsp.traces`; nothing here imports
scipy (MP_NED solves its small assignments exactly and loads it only for
more than seven paths a side or a tie that rounding breaks).
"""

from __future__ import annotations

import functools
import gc
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from unograsp import traces
from unograsp.difficulty import LEVELS as GROUPS
from unograsp.difficulty import NO_OCC
from unograsp.evaluation.metrics import METRICS, PATH_METRICS  # noqa: F401 - offered here too
from unograsp.evaluation.metrics import OFFICIAL_EPS, mp_ned, pairs_of_paths, set_prf
from unograsp.evaluation.readers import as_int, check_gt_row, image_id_of

REAL_CROP_OFFSET = (372, 0)  # (1944 - 1200) / 2: real images are centre-cropped to 1200x1200


@functools.cache
def _miss_map():
    """A 1x1 map of background for a missing map: every point on it is a miss."""
    import numpy as np

    return np.zeros((1, 1), dtype=np.uint8)


@dataclass(frozen=True)
class Protocol:
    """One evaluation protocol as a set of options.

    Attributes:
        name: ``"official"`` or ``"strict"``; also the parser mode passed to traces.
        eps: additive epsilon of the P/R/F1 denominators (0 = strict rule).
        skip_missing: a GT query without a usable prediction is not scored.
        last_duplicate_wins: which of several predictions of one key is used.
        failure_is_empty: a prediction that fails to parse scores as an empty one.
        no_output_is_empty: a record without ``model_output`` is the empty output
            (else it is an invalid record).
    """

    name: str
    eps: float
    skip_missing: bool
    last_duplicate_wins: bool
    failure_is_empty: bool
    no_output_is_empty: bool


OFFICIAL = Protocol("official", OFFICIAL_EPS, skip_missing=True, last_duplicate_wins=True, failure_is_empty=False,
                    no_output_is_empty=True)
STRICT = Protocol("strict", 0.0, skip_missing=False, last_duplicate_wins=False, failure_is_empty=True,
                  no_output_is_empty=False)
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


def prepare_gt(rows: Sequence[Any], setting: str, protocol: Protocol) -> tuple[list[GTQuery], dict, list[int]]:
    """Turn GT rows into unique queries.

    Every row is checked (:func:`~unograsp.evaluation.readers.check_gt_row`,
    which also applies the released defaults). Like the released tools, rows
    are keyed by ``(image_id, query_object)`` (official: a later duplicate
    row replaces an earlier one but keeps its place; strict: the first row
    stays, as for predictions), and under the official NLP protocol a query
    whose GT paths all have length 1 is No-Occ.

    Returns:
        ``(queries, index_of_key, query_of_row)``; ``query_of_row[i]`` is the
        query index of row ``i``, which the challenge format's ``test_index`` needs.

    Raises:
        GTRowError: a row of the wrong type, named by its 1-based number.
    """
    queries: list[GTQuery] = []
    index: dict[tuple[int, int], int] = {}
    of_row: list[int] = []
    recount = setting == "nlp" and protocol.name == "official"
    for number, row in enumerate(rows, 1):
        fast = _well_formed(row)
        image_id, target, paths, tops, difficulty = fast or check_gt_row(row, number)
        if recount and max(map(len, paths)) == 1:  # every path is the target alone (none is empty)
            difficulty = NO_OCC
        q = GTQuery(image_id, target, tops, paths, pairs_of_paths(paths), difficulty)
        key = (image_id, target)
        k = index.get(key)
        if k is None:
            index[key] = k = len(queries)
            queries.append(q)
        elif protocol.last_duplicate_wins:
            # Same duplicate rule as for predictions, so both sides of a join agree.
            queries[k] = q
        of_row.append(k)
    return queries, index, of_row


def _well_formed(row: Any) -> tuple | None:
    """:func:`check_gt_row`'s result for a row with every field present and of its type, else None."""
    if type(row) is not dict:
        return None
    image_id, target = row.get("image_id"), row.get("query_object")
    paths, tops, difficulty = row.get("occlusion_paths"), row.get("top_objects"), row.get("new_difficulty")
    if not (type(image_id) is int and type(target) is int and type(difficulty) is str and type(tops) is list
            and type(paths) is list and paths and _INTS.issuperset(map(type, tops))):
        return None
    for p in paths:
        if type(p) is not list or not p or not _INTS.issuperset(map(type, p)):
            return None
    return image_id, target, paths, frozenset(tops), difficulty


_INTS = frozenset({int})


def _score(gt: GTQuery, answer: Iterable[int], paths: list[list[int]] | None, eps: float) -> tuple:
    if not eps:
        sr = set_prf(answer, gt.tops, eps)
        if paths is None:  # answers only (challenge format): no path metrics
            return (*sr, None, None, None, None)
        return (*sr, *set_prf(pairs_of_paths(paths), gt.pairs, eps), mp_ned(paths, gt.paths))
    # set_prf's epsilon rule written out: this runs once per query. tp + fp is len(pred)
    # exactly, so each float is the one the released tp / (tp + fp + 1e-8) gives.
    a = set(answer)
    tp = len(a & gt.tops)
    p = tp / (len(a) + eps)
    r = tp / (len(gt.tops) + eps)
    f = 2 * p * r / (p + r + eps)
    if paths is None:
        return (p, r, f, None, None, None, None)
    if paths == gt.paths:  # the common perfect trace: its pairs are the GT's, its MP_NED 0
        tp = len(gt.pairs)
        op = orr = tp / (tp + eps)
        return (p, r, f, op, orr, 2 * op * orr / (op + orr + eps), 0.0)
    pairs = pairs_of_paths(paths)
    tp = len(pairs & gt.pairs)
    op = tp / (len(pairs) + eps)
    orr = tp / (len(gt.pairs) + eps)
    return (p, r, f, op, orr, 2 * op * orr / (op + orr + eps), mp_ned(paths, gt.paths))


def point_ids(points: Iterable[Sequence[float]], instance_map: Any, offset: tuple[float, float]) -> list[int]:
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
    import numpy as np  # np.isfinite, as the check has always been (a huge int included)

    points = []
    for pt in output:
        if not (isinstance(pt, (list, tuple)) and len(pt) == 2):
            return None
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in pt):
            return None
        points.append((float(pt[0]), float(pt[1])))
    return points


class _Parsed(NamedTuple):
    answer: list[int]
    paths: list[list[int]] | None
    error: str | None
    points: int = 0
    hits: int = 0


def evaluate(
    gt_rows: Sequence[Any],
    predictions: Iterable[Any],
    setting: str,
    protocol: Protocol | str = OFFICIAL,
    instance_map_loader: Callable[[int], Any] | None = None,
    real_crop: bool = False,
    challenge: bool = False,
    malformed_lines: int = 0,
    per_query: bool = True,
    segments: Callable[[int], Any] | None = None,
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
        per_query: build the per-query records (False: ``queries`` is left empty,
            for callers that only want the aggregates).
        segments: ``image_id -> {segment id: object ids} or None`` of a bench whose reasoners read a
            segmenter's map (``UnoBench.segments``): SoM ids are segments, mapped back to object ids
            (:func:`unograsp.sim.segmenter.object_ids`, the robot's rule) before scoring. NLP points are
            read on the GT's masks and need no mapping.

    Returns:
        The ``--json`` schema of docs/INTERFACES.md plus the counters named in the module
        docstring, ``empty_groups`` (groups without a scored query, which count 0
        in Balanced SR-F1) and ``queries`` (the per-query records).

    Raises:
        GTRowError: a GT row of the wrong type.
    """
    # The collector would walk every record and parsed output again and again while
    # they pile up (a fifth of the time on 20,000 queries); nothing here makes cycles.
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _evaluate(gt_rows, predictions, setting, protocol, instance_map_loader, real_crop, challenge,
                         malformed_lines, per_query, segments)
    finally:
        if was_enabled:
            gc.enable()


def _evaluate(gt_rows, predictions, setting, protocol, instance_map_loader, real_crop, challenge,
              malformed_lines, per_query, segments=None) -> dict[str, Any]:
    proto = PROTOCOLS[protocol] if isinstance(protocol, str) else protocol
    if setting not in ("som", "nlp"):
        raise ValueError(f"setting must be 'som' or 'nlp', got {setting!r}")
    if setting == "nlp" and instance_map_loader is None:
        raise ValueError("the nlp setting needs an instance_map_loader")
    queries, index, of_row = prepare_gt(gt_rows, setting, proto)
    records = predictions if isinstance(predictions, list) else list(predictions)
    offset = REAL_CROP_OFFSET if real_crop else (0, 0)
    counts = {"invalid_records": 0, "unknown_predictions": 0, "duplicates": 0}

    # Join: query index -> position of the prediction record used for it. Records
    # with an image id that are not used still have their points counted (NLP).
    chosen: dict[int, int] = {}
    unused: list[tuple[int, int]] = []  # (position, image id)
    output_optional = proto.no_output_is_empty
    for pos, rec in enumerate(records):
        # The common record (a dict with int ids and an output) joined inline, as _join joins it.
        if (not challenge and type(rec) is dict and type(image_id := rec.get("image_id")) is int
                and type(target := rec.get("query_object")) is int and (output_optional or "model_output" in rec)):
            qi = index.get((image_id, target))
            if qi is None:
                counts["unknown_predictions"] += 1
        else:
            qi, image_id = _join(rec, index, of_row, challenge, proto, counts)
        if qi is not None and qi in chosen:
            counts["duplicates"] += 1
            if proto.last_duplicate_wins:
                unused.append((chosen[qi], image_id))
            else:
                unused.append((pos, image_id))
                continue
        elif qi is None:
            if image_id is not None:
                unused.append((pos, image_id))
            continue
        chosen[qi] = pos

    scores: list[tuple | None] = [None] * len(queries)
    parsed: list[_Parsed | None] = [None] * len(queries)
    parse_failures = mask_failures = points = hits = 0
    nlp = setting == "nlp"
    # Visiting by image keeps each instance map hot: it is loaded once.
    # Records with an image id that are not used only have their points counted (NLP); they
    # are visited among the queries of their image (as -1 - their position).
    visits = list(chosen)
    if nlp:
        # Sorted by (image, queries before unused records, position); unused record k sorts as k + 1.
        keys = [(queries[v].image_id, False, v) for v in visits]
        if not challenge:
            keys += [(image_id, True, k + 1) for k, (_, image_id) in enumerate(unused)]
        visits = [-v if late else v for _, late, v in sorted(keys)]
    read_on = _ReaderOfMap(offset, proto.name) if nlp and not challenge else None
    imap = map_image = None  # the map of the image being visited: the loader is asked once per image
    for qi in visits:
        if qi < 0:
            pos, image_id = unused[-1 - qi]
            if image_id != map_image:
                map_image, imap = image_id, instance_map_loader(image_id)
            p = _parse(records[pos], 0, setting, proto, imap, offset, False, read_on)
            points += p.points
            hits += p.hits
            continue
        gt = queries[qi]
        if nlp:
            if gt.image_id != map_image:
                map_image, imap = gt.image_id, instance_map_loader(gt.image_id)
            mask_failures += imap is None
        p = _parse(records[chosen[qi]], gt.target, setting, proto, imap, offset, challenge, read_on)
        if segments is not None and not nlp:
            p = _in_objects(p, gt.target, segments(gt.image_id))
        parse_failures += p.error is not None
        points += p.points
        hits += p.hits
        if imap is None and nlp:
            p = p._replace(error=_join_errors(p.error, "instance map missing: every point is a miss"))
            if proto.failure_is_empty:
                p = p._replace(answer=[], paths=None if challenge else [])
        parsed[qi] = p
        scores[qi] = _score(gt, p.answer, p.paths, proto.eps)

    empty = [] if not challenge else None
    for qi, gt in enumerate(queries):
        if scores[qi] is None and not proto.skip_missing:
            scores[qi] = _score(gt, [], empty, proto.eps)
            parsed[qi] = _Parsed([], empty, "no prediction")

    result = _aggregate(queries, scores, proto, setting)
    result["coverage"] = {"gt": len(queries), "predicted": len(chosen), "scored": sum(s is not None for s in scores)}
    result["parse_failures"] = parse_failures
    result.update(counts)
    result["malformed_lines"] = malformed_lines
    result["path_metrics"] = not challenge
    result["real_crop"] = bool(real_crop)
    result["challenge"] = bool(challenge)
    if nlp:
        missing = getattr(instance_map_loader, "missing", {})
        result["mask_failures"] = mask_failures
        result["missing_masks"] = sorted(missing.values())
        if not challenge:
            result["points"] = {"parsed": points, "hits": hits, "misses": points - hits}
    result["queries"] = per_query_records(queries, scores, parsed, chosen, proto) if per_query else []
    return result


def _join_errors(a: str | None, b: str) -> str:
    return b if a is None else f"{a}; {b}"


def per_query_records(queries: list[GTQuery], scores: list, parsed: list, chosen: dict, proto: Protocol) -> list[dict]:
    """One JSON-ready record per scored query, in GT order; metric values are fractions."""
    out = []
    for qi, s in enumerate(scores):
        if s is None:
            continue
        gt, p = queries[qi], parsed[qi]
        rec = {"image_id": gt.image_id, "query_object": gt.target, "group": gt.difficulty,
               "answer": p.answer, "paths": p.paths}
        rec.update(zip(METRICS, s))
        rec["error"] = p.error
        rec["gt_top_objects"] = sorted(gt.tops)
        rec["gt_paths"] = gt.paths
        rec["pred_index"] = chosen.get(qi)  # position of the prediction record used, None if there was none
        rec["protocol"] = proto.name
        out.append(rec)
    return out


def _join(rec: Any, index: dict, of_row: list, challenge: bool, proto: Protocol, counts: dict):
    """``(query index or None, image id or None)`` of one prediction record; counts what is unusable."""
    if not isinstance(rec, dict):
        counts["invalid_records"] += 1
        return None, None
    if challenge:
        ti = as_int(rec.get("test_index"))
        if ti is None or "output" not in rec:
            counts["invalid_records"] += 1
            return None, None
        if not 0 <= ti < len(of_row):
            counts["unknown_predictions"] += 1
            return None, None
        return of_row[ti], None
    image_id, target = image_id_of(rec), as_int(rec.get("query_object"))
    if image_id is None or target is None or ("model_output" not in rec and not proto.no_output_is_empty):
        counts["invalid_records"] += 1
        return None, image_id
    qi = index.get((image_id, target))
    if qi is None:
        counts["unknown_predictions"] += 1
    return qi, image_id


class _ReaderOfMap:
    """The NLP reader (:func:`traces.nlp_reader`) of the map being visited, made anew when the map changes."""

    def __init__(self, offset, protocol: str) -> None:
        self.offset, self.protocol = offset, protocol
        self.map = self.reader = None

    def __call__(self, imap):
        if imap is not self.map:
            self.map, self.reader = imap, traces.nlp_reader(imap, self.offset, self.protocol)
        return self.reader


def _in_objects(p: _Parsed, target: int, mapping) -> _Parsed:
    """A SoM answer and its paths in segment ids as object ids (the question's own segment as the target)."""
    if not mapping:
        return p
    from unograsp.sim.segmenter import object_ids, segment_of

    asked = segment_of(target, mapping)
    paths = p.paths
    if paths is not None:
        paths = [object_ids([target if i == asked else i for i in path], mapping) for path in paths]
    return p._replace(answer=object_ids(p.answer, mapping), paths=paths)


def _parse(rec, target: int, setting, proto: Protocol, imap, offset, challenge, read_on) -> _Parsed:
    """The answer, paths (``None`` for challenge records), error and point counts of one prediction.

    ``read_on``: map -> NLP reader (a :class:`_ReaderOfMap`; None for SoM and challenge records).
    """
    if challenge:
        out = _challenge_output(rec.get("output"), setting)
        if out is None:
            return _Parsed([], None, "malformed challenge output")
        if setting == "som":
            return _Parsed(out, None, None)
        return _Parsed(point_ids(out, _miss_map() if imap is None else imap, offset), None, None)
    text = rec.get("model_output")
    if not isinstance(text, str):
        text = ""  # null or missing: the released tools read "" (another type stops them)
    if setting == "som":
        p = traces.parse_som(text, target, protocol=proto.name)
    else:
        # A missing map reads every point as background, as the released tool does.
        p = read_on(_miss_map() if imap is None else imap)(text)
    if not p.ok and proto.failure_is_empty:
        return _Parsed([], [], p.error, p.points, p.hits)
    return _Parsed(p.answer, p.paths, p.error, p.points, p.hits)


def _holding(ci: list[float] | None, point: float | None) -> list[float] | None:
    """``ci`` widened to hold ``point``: resampled means summed in another order can miss it by 1e-16."""
    if ci is None or point is None:
        return ci
    return [min(ci[0], point), max(ci[1], point)]


def _aggregate(queries: list[GTQuery], scores: list[tuple | None], proto: Protocol, setting: str) -> dict[str, Any]:
    import numpy as np  # np.mean, as the released tools average: the official numbers match to the bit

    from unograsp.evaluation import intervals

    per_group: dict[str, list[tuple]] = {g: [] for g in GROUPS}
    ungrouped = 0
    for gt, s in zip(queries, scores):
        if s is None:
            continue
        rows = per_group.get(gt.difficulty)
        if rows is None:
            ungrouped += 1
        else:
            rows.append(s)
    groups = {}
    for g in GROUPS:
        rows = per_group[g]
        entry: dict[str, Any] = {"n": len(rows)}
        cols = list(zip(*rows)) if rows else [()] * len(METRICS)
        for name, col in zip(METRICS, cols):
            entry[name] = float(np.mean(col)) if col and col[0] is not None else None
        groups[g] = entry
    balanced = 0.25 * sum(groups[g]["SR-F1"] or 0.0 for g in GROUPS)
    # SR-F1 is the third score of a row; its spread over queries gives each figure an interval.
    ci = intervals.group_intervals({g: [s[2] for s in per_group[g]] for g in GROUPS}, GROUPS)
    for g in GROUPS:
        groups[g]["ci95"] = _holding(ci["groups"][g], groups[g]["SR-F1"])
    ci["balanced"] = _holding(ci["balanced"], balanced)
    return {"protocol": proto.name, "setting": setting, "groups": groups, "balanced_sr_f1": balanced,
            "balanced_sr_f1_ci95": ci["balanced"],
            "bootstrap": {"resamples": intervals.RESAMPLES, "seed": intervals.SEED, "level": intervals.LEVEL,
                          "metric": "SR-F1"},
            "small_groups": intervals.small_groups({g: groups[g]["n"] for g in GROUPS}),
            "ungrouped": ungrouped, "empty_groups": [g for g in GROUPS if not groups[g]["n"]]}
