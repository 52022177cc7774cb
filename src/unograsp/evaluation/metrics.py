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
    global _levenshtein
    if _levenshtein is None:
        from rapidfuzz.distance import Levenshtein

        _levenshtein = Levenshtein.distance
    return _levenshtein(p, g) / size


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

    Up to seven paths a side the optimum is found exactly, without scipy:
    each NED is the ratio of two small integers, so on a common denominator
    every cost is an integer and the least total is found with no rounding at
    all (by trying every assignment of up to three paths, where one total
    clearly below the others in floats needs no more; by dynamic programming
    over sets of columns beyond). scipy's optimum is one of the assignments
    of that least total (any other is worse by at least one unit of the
    denominator, far beyond float rounding); the value returned is the float
    sum of the picked costs in row order, as numpy sums scipy's picks. Only
    when two optimal assignments differ in that float sum (a tie that
    rounding breaks) does scipy decide, as for larger matrices.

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
    cost = [[ned(p, g) for g in gt_paths] + [1.0] * (size - n) for p in pred_paths]
    cost += [[1.0] * size] * (size - m)
    if size > _EXACT_MAX:
        return _mp_ned_scipy(cost)
    if size <= 3:
        # Every assignment tried in floats: rounding moves a sum by far less than _GAP, so the
        # exact optima are among those within _GAP of the least; near-ties of different floats
        # are decided exactly below.
        tries = _float_sums(cost)
        best = min(tries)
        near = [k for k, value in enumerate(tries) if value - best <= _GAP]
        if all(tries[k] == best for k in near):
            # Every optimal assignment is among these, and they all sum to the same float
            # (padding rows that swap, equal paths): that is scipy's value whichever it picks.
            return best / size
        perms = [_PERMUTATIONS[size][k] for k in near]
    else:
        perms = None
    exact = _exact_costs(pred_paths, gt_paths, cost)
    sums = _optimal_sums(exact, cost, perms)
    if len(sums) > 1:
        return _mp_ned_scipy(cost)
    return sums.pop() / size


# Far above the rounding of a sum of seven costs in [0, 1], far below a real gap between two
# totals of small ratios; only a sum this close to the least is looked at exactly.
_GAP = 1e-9
# Every assignment of a 2x2 or 3x3 matrix: trying all six is cheaper than the general search.
_PERMUTATIONS = {2: ((0, 1), (1, 0)), 3: ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))}


def _float_sums(cost: list[list[float]]) -> list[float]:
    """The row-order float sum of each assignment in ``_PERMUTATIONS`` of a 2x2 or 3x3 matrix."""
    if len(cost) == 2:
        (c0, c1) = cost
        return [c0[0] + c1[1], c0[1] + c1[0]]
    c0, c1, c2 = cost
    return [c0[a] + c1[b] + c2[c] for a, b, c in _PERMUTATIONS[3]]


def _exact_costs(pred_paths, gt_paths, cost: list[list[float]]) -> list[list[int]]:
    """The cost matrix on a common denominator, as integers: each NED is distance / length exactly."""
    size = len(cost)
    lengths = [[max(len(p), len(g)) or 1 for g in gt_paths] + [1] * (size - len(gt_paths)) for p in pred_paths]
    lengths += [[1] * size] * (size - len(pred_paths))
    denominator = lcm(*{k for row in lengths for k in row})
    # cost * length is the edit distance, a small integer that the division rounded by less than half
    return [[round(c * k) * (denominator // k) for c, k in zip(crow, krow)] for crow, krow in zip(cost, lengths)]


def _optimal_sums(exact: list[list[int]], cost: list[list[float]], perms=None) -> set[float]:
    """The row-order float sums of ``cost`` over every assignment of minimal total in ``exact``.

    ``perms``: the assignments that can be optimal, when known (the small case); else every one is
    searched by dynamic programming. Stops early with two sums: then scipy decides.
    """
    if perms is not None:
        totals = [sum(row[j] for row, j in zip(exact, perm)) for perm in perms]
        least = min(totals)
        return {_row_sum(cost, perm) for perm, total in zip(perms, totals) if total == least}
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


def _row_sum(cost: list[list[float]], perm) -> float:
    total = cost[0][perm[0]]
    for row, j in zip(cost[1:], perm[1:]):
        total += row[j]
    return total
