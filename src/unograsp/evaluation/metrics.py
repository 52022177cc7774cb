"""Pure metric functions of spec §5 on plain types (sets and int lists).

Nothing here knows about files, protocols or difficulty groups; the official
and strict protocols differ only in the ``eps`` passed to :func:`set_prf`.
:func:`mp_ned` solves its small assignments exactly by hand and returns
bit for bit what scipy's ``linear_sum_assignment`` gives (the tests compare
the two on random inputs, ties included); importing scipy.optimize costs half
a second, more than scoring 20,000 queries.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from math import lcm

OFFICIAL_EPS = 1e-8
METRICS = ("SR-P", "SR-R", "SR-F1", "OP", "OR", "F1_rel", "MP_NED")  # the order of every table and record
PATH_METRICS = ("OP", "OR", "F1_rel", "MP_NED")  # need predicted paths (a challenge answer has none)
_levenshtein = None  # rapidfuzz's Levenshtein.distance, imported on the first NED of two unequal paths


def set_prf(pred: Iterable, gt: Iterable, eps: float = OFFICIAL_EPS) -> tuple[float, float, float]:
    """Set precision, recall and F1 of ``pred`` against ``gt``.

    With ``eps > 0`` this is the released evaluators' rule
    ``P = tp/(tp+fp+eps)``, ``R = tp/(tp+fn+eps)``, ``F1 = 2PR/(P+R+eps)``.
    With ``eps == 0`` it is the strict rule: a ratio whose denominator is 0
    is 0 (so two empty sets score 0, as they do with the epsilon rule).

    Args:
        pred: predicted elements (duplicates are ignored).
        gt: ground-truth elements.
        eps: the additive epsilon of every denominator.

    Returns:
        ``(precision, recall, f1)``.
    """
    pred_set = pred if isinstance(pred, (set, frozenset)) else set(pred)
    gt_set = gt if isinstance(gt, (set, frozenset)) else set(gt)
    tp = len(pred_set & gt_set)
    fp = len(pred_set) - tp
    fn = len(gt_set) - tp
    if eps:
        p = tp / (tp + fp + eps)
        r = tp / (tp + fn + eps)
        return p, r, 2 * p * r / (p + r + eps)
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return p, r, (2 * p * r / (p + r) if p + r else 0.0)


def pairs_of_paths(paths: Iterable[Sequence[int]]) -> set[tuple[int, int]]:
    """The set of consecutive ``(upper, lower)`` pairs over all paths.

    A path of length 1 (an unobstructed target) contributes nothing.
    """
    if len(paths) == 1:  # the common case, without the empty set and update
        path = paths[0]
        return set(zip(path, path[1:]))
    pairs: set[tuple[int, int]] = set()
    for path in paths:
        pairs.update(zip(path, path[1:]))
    return pairs


def _distance(p: Sequence[int], g: Sequence[int]) -> int:
    global _levenshtein
    if _levenshtein is None:
        from rapidfuzz.distance import Levenshtein

        _levenshtein = Levenshtein.distance
    return _levenshtein(p, g)


def ned(p: Sequence[int], g: Sequence[int]) -> float:
    """Normalised edit distance ``Levenshtein(p, g) / max(|p|, |g|)`` of two id lists.

    Two empty lists are at distance 0 (the released tools divide by zero there;
    no parser of ours emits an empty path, so this only keeps the function total).
    """
    if p == g:
        return 0.0
    size = max(len(p), len(g))
    if size == 0:
        return 0.0
    return _distance(p, g) / size


def _mp_ned_scipy(cost: list[list[float]]) -> float:
    """The assignment of a square cost matrix by scipy's Hungarian solver, as the released tools take it."""
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    matrix = np.array(cost, dtype=float)
    rows, cols = linear_sum_assignment(matrix)
    return float(matrix[rows, cols].sum() / len(cost))


# Up to this size numpy sums the picked costs one after the other in row order (a pairwise
# sum only starts at 8 values), which is what the hand solver below does.
_EXACT_MAX = 7


def mp_ned(pred_paths: Sequence[Sequence[int]], gt_paths: Sequence[Sequence[int]]) -> float:
    """Multi-path NED: the mean NED under the best one-to-one matching of paths.

    The cost matrix is square of size ``max(m, n)``; a path left without a
    partner costs 1. Two empty path lists score 0, one empty list scores 1.

    Up to seven paths a side the optimum is found exactly: each NED is the
    ratio of two small integers, so on a common denominator every cost is an
    integer and the minimum total is found by dynamic programming over sets
    of columns with no rounding at all. scipy's optimum is one of the
    assignments of that minimal total (any other is worse by at least one
    unit of the denominator, far beyond float rounding); the value returned is
    the float sum of the picked costs in row order, as numpy sums scipy's
    picks. Only when two optimal assignments differ in that float sum (a tie
    that rounding breaks) does scipy decide, as for larger matrices.

    Args:
        pred_paths: predicted paths (top first).
        gt_paths: ground-truth paths (top first).

    Returns:
        The summed matched cost divided by ``max(m, n)``, in [0, 1].
    """
    m, n = len(pred_paths), len(gt_paths)
    if m == 0 or n == 0:
        return 0.0 if m == n else 1.0
    if pred_paths == gt_paths:
        return 0.0  # the identity matching costs nothing
    size = max(m, n)
    if size == 1:
        return ned(pred_paths[0], gt_paths[0])
    # (distance, length) of every pair; a padding cell is 1 / 1.
    cells = [[(0, 1) if p == g else (_distance(p, g), max(len(p), len(g))) for g in gt_paths] + [(1, 1)] * (size - n)
             for p in pred_paths]
    cells += [[(1, 1)] * size] * (size - m)
    cost = [[d / k for d, k in row] for row in cells]
    if size > _EXACT_MAX:
        return _mp_ned_scipy(cost)
    denominator = lcm(*{k for row in cells for _, k in row})
    exact = [[d * (denominator // k) for d, k in row] for row in cells]
    sums = _optimal_sums(exact, cost) if size > 3 else _optimal_sums_small(exact, cost)
    if len(sums) > 1:
        return _mp_ned_scipy(cost)
    return sums.pop() / size


# Every assignment of a 2x2 or 3x3 matrix: trying all six is cheaper than the general search.
_PERMUTATIONS = {2: ((0, 1), (1, 0)), 3: ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))}


def _optimal_sums_small(exact: list[list[int]], cost: list[list[float]]) -> set[float]:
    """:func:`_optimal_sums` for two or three rows, by trying every assignment."""
    best, sums = None, set()
    if len(exact) == 2:
        (e0, e1), (c0, c1) = exact, cost
        tries = ((e0[a] + e1[b], c0[a] + c1[b]) for a, b in _PERMUTATIONS[2])
    else:
        (e0, e1, e2), (c0, c1, c2) = exact, cost
        tries = ((e0[a] + e1[b] + e2[c], c0[a] + c1[b] + c2[c]) for a, b, c in _PERMUTATIONS[3])
    for total, value in tries:
        if best is None or total < best:
            best, sums = total, {value}
        elif total == best:
            sums.add(value)
    return sums


def _optimal_sums(exact: list[list[int]], cost: list[list[float]]) -> set[float]:
    """The row-order float sums of ``cost`` over every assignment of minimal total in ``exact``.

    Stops early with two sums: then scipy decides.
    """
    size = len(exact)
    full = (1 << size) - 1
    # rest[mask]: the least exact cost of rows popcount(mask).. over the columns not in mask.
    rest = {full: 0}
    for mask in sorted(range(full), key=lambda x: -x.bit_count()):
        row = exact[mask.bit_count()]
        rest[mask] = min(row[j] + rest[mask | 1 << j] for j in range(size) if not mask >> j & 1)
    sums: set[float] = set()

    def walk(mask: int, row: int, left: int, total: float) -> None:
        # left: the exact cost still to be spent on rows row.. for the assignment to stay optimal
        if row == size:
            sums.add(total)
            return
        for j in range(size):
            bit = 1 << j
            if not mask & bit and exact[row][j] + rest[mask | bit] == left:
                walk(mask | bit, row + 1, left - exact[row][j], cost[row][j] if row == 0 else total + cost[row][j])
            if len(sums) > 1:
                return  # a tie that rounding breaks: the caller asks scipy

    walk(0, 0, rest[0], 0.0)
    return sums
