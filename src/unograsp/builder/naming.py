"""Unique object names for the NLP setting (spec §3).

Every visible object has one label point (:func:`unograsp.unobench.marks.label_points`,
the rule of the format's ``som_x``/``som_y``). Names are built from the object's
colour, category and shape words. When a name repeats within an image, spatial
words taken from the label points are added ("left red can", "top right red can"); each word is only used when it is
strictly true of the points, so "the left red can" is the leftmost red can.
When spatial words cannot separate a group, ordinal words are used ("second
red can from the left"), then a longer description, then a number.
"""

from __future__ import annotations

import re
from collections import defaultdict
from collections.abc import Mapping

from unograsp.unobench.marks import Point

ORDINALS = ("first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth", "ninth", "tenth",
            "eleventh", "twelfth")
# Spatial words per group size along one axis (x: left..right, y: top..bottom).
_AXIS_WORDS = {
    ("x", 2): ("left", "right"), ("x", 3): ("left", "middle", "right"),
    ("y", 2): ("top", "bottom"), ("y", 3): ("top", "middle", "bottom"),
}
_SPATIAL = {"left", "right", "top", "bottom", "middle"}
_GENERIC = {"object", "item", "thing"}


def base_name(category: str | None, colour: str | None, shape: str | None, long: bool = False) -> str:
    """'red can' from the object's words; `long` adds the shape word too ('red cylinder can').

    A generic category always takes the shape word: 'black irregular object'.
    """
    # 'box_1' and 'box_3' are both boxes to a person: numbered variants drop the number.
    cat = re.sub(r"[_ ]\d+$", "", category).replace("_", " ").strip() if category else None
    parts = [colour] if colour else []
    if cat:
        # A generic category ('object') says nothing, so the shape word always joins it.
        with_shape = (long or cat in _GENERIC) and shape and shape not in cat
        parts += ([shape] if with_shape else []) + [cat]
    elif shape:
        parts.append(shape)
    return " ".join(p.strip() for p in parts if p) or "object"


def _strict_order(values: list[float], min_gap: float) -> bool:
    s = sorted(values)
    return all(b - a >= min_gap for a, b in zip(s, s[1:]))


def _axis_words(ids: list[int], points: Mapping[int, Point], min_gap: float) -> dict[int, str] | None:
    """Left/middle/right or top/middle/bottom for groups of 2-3, on the better-separated axis."""
    n = len(ids)
    best = None
    for axis, k in (("x", 0), ("y", 1)):
        if (axis, n) not in _AXIS_WORDS:
            return None
        vals = sorted(points[i][k] for i in ids)
        gap = min(b - a for a, b in zip(vals, vals[1:]))
        if gap >= min_gap and (best is None or gap > best[0]):
            best = (gap, axis, k)
    if best is None:
        return None
    _, axis, k = best
    order = sorted(ids, key=lambda i: points[i][k])
    return dict(zip(order, _AXIS_WORDS[(axis, n)]))


def _grid_words(ids: list[int], points: Mapping[int, Point], min_gap: float) -> dict[int, str] | None:
    """Top left / top right / bottom left / bottom right for a group of 4 in two clear rows."""
    if len(ids) != 4:
        return None
    by_y = sorted(ids, key=lambda i: points[i][1])
    top, bottom = by_y[:2], by_y[2:]
    if points[bottom[0]][1] - points[top[1]][1] < min_gap:
        return None
    out = {}
    for row, word in ((top, "top"), (bottom, "bottom")):
        a, b = sorted(row, key=lambda i: points[i][0])
        if points[b][0] - points[a][0] < min_gap:
            return None
        out[a], out[b] = f"{word} left", f"{word} right"
    return out


def _ordinal_names(ids: list[int], points: Mapping[int, Point], base: str, min_gap: float) -> dict[int, str] | None:
    if len(ids) > len(ORDINALS):
        return None
    for k, side in ((0, "left"), (1, "top")):
        if _strict_order([points[i][k] for i in ids], min_gap):
            order = sorted(ids, key=lambda i: points[i][k])
            return {i: f"{ORDINALS[r]} {base} from the {side}" for r, i in enumerate(order)}
    return None


def assign_names(words: Mapping[int, tuple[str | None, str | None, str | None]],
                 points: Mapping[int, Point], min_gap: float = 4.0) -> dict[int, str]:
    """Unique names for the objects of one image.

    Args:
        words: {id: (category, colour, shape)}.
        points: {id: (x, y)} label points (only these objects are named).
        min_gap: the pixel separation a spatial or ordinal word needs.

    Returns:
        {id: name}, all names distinct.
    """
    ids = sorted(i for i in words if i in points)
    names: dict[int, str] = {}
    groups: dict[str, list[int]] = defaultdict(list)
    for i in ids:
        groups[base_name(*words[i])].append(i)
    for base, members in sorted(groups.items()):
        if len(members) == 1:
            names[members[0]] = base
            continue
        spatial = _axis_words(members, points, min_gap) or _grid_words(members, points, min_gap)
        if spatial is not None:
            names.update({i: f"{w} {base}" for i, w in spatial.items()})
            continue
        ordinal = _ordinal_names(members, points, base, min_gap)
        if ordinal is not None:
            names.update(ordinal)
            continue
        longer = {i: base_name(*words[i], long=True) for i in members}
        if len(set(longer.values())) == len(members):
            names.update(longer)
            continue
        # Last resort, reading order (top to bottom, then left to right).
        order = sorted(members, key=lambda i: (points[i][1], points[i][0]))
        names.update({i: f"{base} number {r + 1}" for r, i in enumerate(order)})
    # A composed name may still equal another group's base name; number those apart.
    seen: dict[str, int] = defaultdict(int)
    for i in ids:
        seen[names[i]] += 1
    for i in ids:
        if seen[names[i]] > 1:
            names[i] = f"{names[i]} (object {i})"
    check_unique(names)
    return names


def check_unique(names: Mapping[int, str]) -> None:
    """Raise ValueError when two objects of an image share a name."""
    owners: dict[str, int] = {}
    for oid, name in names.items():
        if name in owners:
            raise ValueError(f"objects {owners[name]} and {oid} are both named {name!r}")
        owners[name] = oid


def spatial_claims(name: str, base: str) -> list[str]:
    """The spatial words a name adds to its base ('top left red can' -> ['top', 'left'])."""
    if not name.endswith(base):
        return []
    return [w for w in name[: len(name) - len(base)].split() if w in _SPATIAL]


def spatial_words_hold(names: Mapping[int, str], words: Mapping[int, tuple], points: Mapping[int, Point]) -> bool:
    """True when every spatial and ordinal word of every name is true of the label points.

    'left'/'right'/'top'/'bottom' claim an extreme within the group of same-base
    objects (for the two-word grid form: within its row of two); 'middle' claims
    a coordinate strictly between the others; an ordinal claims the rank.
    """
    groups: dict[str, list[int]] = defaultdict(list)
    for i in names:
        groups[base_name(*words[i])].append(i)
    for base, members in groups.items():
        for i in members:
            name = names[i]
            x, y = points[i]
            others = [points[j] for j in members if j != i]
            for r, ordw in enumerate(ORDINALS):
                for k, side in ((0, "left"), (1, "top")):
                    if name == f"{ordw} {base} from the {side}":
                        if sum(p[k] < points[i][k] for p in others) != r or any(p[k] == points[i][k] for p in others):
                            return False
            claims = spatial_claims(name, base)
            if len(claims) == 2:  # grid: the row is the two objects on the same side in y
                row_word, col_word = claims
                ys_sorted = sorted(points[j][1] for j in members)
                in_top = y <= ys_sorted[len(members) // 2 - 1]
                if (row_word == "top") != in_top:
                    return False
                mate = [points[j] for j in members if j != i and (points[j][1] <= ys_sorted[len(members) // 2 - 1]) == in_top]
                if not mate or (col_word == "left") != all(x < p[0] for p in mate):
                    return False
                continue
            for w in claims:
                if w == "left" and not all(x < p[0] for p in others):
                    return False
                if w == "right" and not all(x > p[0] for p in others):
                    return False
                if w == "top" and not all(y < p[1] for p in others):
                    return False
                if w == "bottom" and not all(y > p[1] for p in others):
                    return False
                if w == "middle":
                    xs, ys = [p[0] for p in others], [p[1] for p in others]
                    if not ((min(xs) < x < max(xs)) or (min(ys) < y < max(ys))):
                        return False
    return True
