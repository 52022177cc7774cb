"""Writers of the ``<think>...</think>\\n<answer>...</answer>`` target texts (spec §3).

A path arrives top first (``[top, ..., target]``, as in ``TargetQuery.paths``)
and is written from the target up: one step sentence per consecutive pair
(B obstructed by O), then ``Object TOP is not occluded.``.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping, Sequence
from typing import Any

from unograsp.degrees import degree_word  # the one definition, offered here too
from unograsp.traces.prompts import check_style

# What the writers need per edge: ``(ratio, (x, y))``, either part may be None.
RelationInfo = tuple[float | None, tuple[int, int] | None]
Relation = Any  # an obstruction ``Edge`` (``.ratio``, ``.point``) or a RelationInfo


def _info(relations: Mapping | None, key: tuple[int, int]) -> tuple[float | None, tuple | None]:
    """(ratio, point) of one edge, either part None when unknown."""
    rel = relations.get(key) if relations else None
    if rel is None:
        return None, None
    if hasattr(rel, "ratio") or hasattr(rel, "point"):
        ratio, point = getattr(rel, "ratio", None), getattr(rel, "point", None)
    else:
        ratio, point = rel
    return ratio, point


def _pct(ratio: float) -> str:
    return "%.0f" % (100.0 * float(ratio))


def _ints(point: Sequence) -> tuple[int, int]:
    # Points are pixels; numpy scalars and floats print as plain integers.
    return int(round(float(point[0]))), int(round(float(point[1])))


def _xy(point: Sequence) -> str:
    x, y = _ints(point)
    return f"({x}, {y})"


def _som_step(b: int, o: int, style: str, ratio: float | None, point: tuple | None) -> str:
    """One SoM step sentence; a missing ratio or point drops its part of the sentence."""
    head = f"Object {b} is occluded by object {o}"
    if style == "none":
        return head + "."
    if style == "degree_only":
        if ratio is None:
            return head + "."
        return f"Object {b} is {degree_word(ratio)} occluded by object {o}."
    if style == "ratio_only":
        return head + ("." if ratio is None else f" with the occlusion ratio of {_pct(ratio)}%.")
    if style == "point_only":
        return head + ("." if point is None else f" at the contact point {_xy(point)}.")
    if style == "ratio_point":
        at = "" if point is None else f" at the contact point {_xy(point)}"
        with_ = "" if ratio is None else f" with the occlusion ratio of {_pct(ratio)}%"
        return head + at + with_ + "."
    # ratio_point_short
    with_ = "" if ratio is None else f" with {_pct(ratio)}% occlusion"
    at = "" if point is None else f" at {_xy(point)}"
    return head + with_ + at + "."


def _nlp_step(b: int, o: int, names: Mapping, ratio: float | None) -> str:
    name_b, point_b = names[b]
    name_o, point_o = names[o]
    with_ = "" if ratio is None else f" with the occlusion ratio of {_pct(ratio)}%"
    return f"{name_b} at {_xy(point_b)} is occluded by {name_o} at {_xy(point_o)}{with_}."


# Plans of the most recent path lists: a build writes one query's paths in every
# style in a row (7 think texts), and a plan depends on the ids alone. A few
# entries suffice, which also bounds the memory (a plan is ~50 bytes a path).
_PLAN_CACHE_SIZE = 16


def _plan(paths: tuple[tuple, ...]) -> tuple[str, tuple]:
    """The think body of ``paths`` as a format string and the sentence of each field.

    Field k is either an edge ``(B, O)`` (a step sentence, B obstructed by O) or a
    top id (its "not occluded" sentence), numbered by first appearance; each
    appears once however many paths share it.
    """
    if not paths:
        raise ValueError("a trace needs at least one path ([[target]] when unobstructed)")
    fields: dict = {}
    texts = []
    for path in paths:
        up = [int(n) for n in reversed(path)]  # target first
        if not up:
            raise ValueError("empty path in a trace")
        parts = ["{%d}" % fields.setdefault(key, len(fields)) for key in zip(up, up[1:])]
        parts.append("{%d}" % fields.setdefault(up[-1], len(fields)))
        texts.append(" ".join(parts))
    # The literal text is only "PathK: " and spaces, so no brace needs escaping.
    fmt = texts[0] if len(texts) == 1 else " ".join(f"Path{k}: {t}" for k, t in enumerate(texts, 1))
    return fmt, tuple(fields)


_cached_plan = functools.lru_cache(maxsize=_PLAN_CACHE_SIZE)(_plan)


def _think_body(paths: Sequence[Sequence[int]], step, top_sentence) -> str:
    """Join the per-path sentences, adding ``PathK: `` when there are several paths.

    A dense pile's paths repeat the same edges many times, so each edge's
    sentence (and each top's) is written once per call and placed by the plan.
    """
    key = tuple(map(tuple, paths))  # hashable, and equal for equal ids
    fmt, fields = _cached_plan(key)
    return fmt.format(*[step(*f) if isinstance(f, tuple) else top_sentence(f) for f in fields])


def _tops(paths: Sequence[Sequence[int]], answer: Sequence[int] | None) -> list[int]:
    if answer is not None:
        return [int(a) for a in answer]
    return sorted({int(p[0]) for p in paths if len(p)})


def write_som(
    paths: Sequence[Sequence[int]],
    relations: Mapping[tuple[int, int], Relation] | None = None,
    style: str = "none",
    answer: Sequence[int] | None = None,
    think: bool = True,
) -> str:
    """The SoM target text of one query.

    Args:
        paths: occlusion paths, each top first and target last; ``[[t]]`` when unobstructed.
        relations: per ``(obstructed, obstructor)`` an ``Edge`` or ``(ratio, (x, y))``;
            a missing edge, ratio or point drops that part of its sentence.
        style: one of ``STYLES``.
        answer: ids for ``<answer>``, written in the order given; defaults to the sorted tops.
        think: False gives the answer-only variant (just the ``<answer>`` line).

    Returns:
        ``<think>...</think>\\n<answer>[a, b]</answer>`` (or only the answer line).

    Raises:
        ValueError: for an unknown style or an empty path list.
    """
    check_style(style)
    answer_line = f"<answer>{json.dumps(_tops(paths, answer))}</answer>"
    if not think:
        return answer_line
    body = _think_body(
        paths,
        lambda b, o: _som_step(b, o, style, *_info(relations, (b, o))),
        lambda top: f"Object {top} is not occluded.",
    )
    return f"<think>{body}</think>\n{answer_line}"


def write_nlp(
    paths: Sequence[Sequence[int]],
    relations: Mapping[tuple[int, int], Relation] | None,
    names: Mapping[int, tuple[str, tuple[int, int]]],
    answer: Sequence[int] | None = None,
    think: bool = True,
) -> str:
    """The NLP target text of one query.

    Args:
        paths: as for ``write_som``.
        relations: as for ``write_som``; only the ratio is used (points come from ``names``).
        names: per object id its unique name and label point ``(x, y)``.
        answer: ids for ``<answer>`` in the order given; defaults to the sorted tops.
        think: False gives the answer-only variant.

    Returns:
        ``<think>...</think>\\n<answer>[<points x y>name</points>, ...]</answer>``.

    Raises:
        ValueError: for an empty path list; KeyError when an id has no name.
    """
    items = []
    for i in _tops(paths, answer):
        name, point = names[i]
        x, y = _ints(point)
        items.append(f"<points {x} {y}>{name}</points>")
    answer_line = "<answer>[" + ", ".join(items) + "]</answer>"
    if not think:
        return answer_line
    body = _think_body(
        paths,
        lambda b, o: _nlp_step(b, o, names, _info(relations, (b, o))[0]),
        lambda top: f"{names[top][0]} at {_xy(names[top][1])} is not occluded.",
    )
    return f"<think>{body}</think>\n{answer_line}"
