"""Pure metric functions of spec §5 on plain types (sets and int lists).

Nothing here knows about files, protocols or difficulty groups; the official
and strict protocols differ only in the ``eps`` passed to :func:`set_prf`.
The small-case path of :func:`mp_ned` returns bit-for-bit what the general
Hungarian path returns (the tests check this on random inputs); it only
skips numpy and scipy for the common cases of up to three paths.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from itertools import permutations

OFFICIAL_EPS = 1e-8
_levenshtein = None  # rapidfuzz's Levenshtein.distance, imported on the first NED of two unequal paths


def mean(values: Sequence[float]) -> float:
    """``float(np.mean(values))`` to the bit, without numpy, for a non-empty list of floats.

    numpy sums a contiguous float64 array pairwise (blocks of up to 128
    values summed in eight interleaved partial sums, longer runs split in
    halves rounded down to a multiple of 8) and divides by the count; this
    is the same order of additions, so the rounding is the same (the tests
    compare the two on random lists of many lengths). Importing numpy only
    for this costs a tenth of a second of start-up.
    """
    values = values if isinstance(values, list) else list(values)
    # The reduction starts from add's identity 0.0 (so -0.0 sums to 0.0).
    return (0.0 + _pairwise_sum(values, 0, len(values))) / len(values)


def _pairwise_sum(a: list[float], lo: int, n: int) -> float:
    if n < 8:
        s = -0.0  # numpy's start value of a short block
        for i in range(lo, lo + n):
            s += a[i]
        return s
    if n <= 128:
        r0, r1, r2, r3, r4, r5, r6, r7 = a[lo:lo + 8]
        stop = lo + n - n % 8
        for j in range(lo + 8, stop, 8):
            r0 += a[j]
            r1 += a[j + 1]
            r2 += a[j + 2]
            r3 += a[j + 3]
            r4 += a[j + 4]
            r5 += a[j + 5]
            r6 += a[j + 6]
            r7 += a[j + 7]
        s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        for j in range(stop, lo + n):
            s += a[j]
        return s
    half = n // 2
    half -= half % 8
    return _pairwise_sum(a, lo, half) + _pairwise_sum(a, lo + half, n - half)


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


def _mp_ned_hungarian(pred_paths: Sequence[Sequence[int]], gt_paths: Sequence[Sequence[int]]) -> float:
    """The general MP_NED: padded square cost matrix and the Hungarian assignment."""
    # Imported here: scipy.optimize costs half a second of start-up, and most
    # queries never get here (up to three paths a side are solved by hand).
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    m, n = len(pred_paths), len(gt_paths)
    size = max(m, n)
    # Padding rows/columns cost 1: an unmatched path is wholly wrong.
    cost = np.ones((size, size))
    for i, p in enumerate(pred_paths):
        for j, g in enumerate(gt_paths):
            cost[i, j] = ned(p, g)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].sum() / size)


# Every assignment of a small square matrix; 3! = 6 is cheaper than one scipy call.
_PERMUTATIONS = {k: tuple(permutations(range(k))) for k in (2, 3)}


def mp_ned(pred_paths: Sequence[Sequence[int]], gt_paths: Sequence[Sequence[int]]) -> float:
    """Multi-path NED: the mean NED under the best one-to-one matching of paths.

    The cost matrix is square of size ``max(m, n)``; a path left without a
    partner costs 1. Two empty path lists score 0, one empty list scores 1.
    Up to three paths a side the best matching is found by trying all of
    them, summing each in row order as numpy sums the Hungarian picks, so
    the value is the same to the bit; larger cases call scipy.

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
        # The identity matching costs nothing. (Equal paths in containers of other
        # types get 0.0 below as well: every NED of equal paths is 0.)
        return 0.0
    size = max(m, n)
    if size == 1:
        return ned(pred_paths[0], gt_paths[0])
    if size > 3:
        return _mp_ned_hungarian(pred_paths, gt_paths)
    cost = [[ned(p, g) for g in gt_paths] + [1.0] * (size - n) for p in pred_paths]
    cost += [[1.0] * size] * (size - m)
    if size == 2:
        sums = (cost[0][0] + cost[1][1], cost[0][1] + cost[1][0])
    else:
        sums = tuple(cost[0][a] + cost[1][b] + cost[2][c] for a, b, c in _PERMUTATIONS[3])
    best = min(sums)
    # Two assignments equal in exact arithmetic may differ in the last bit
    # once summed in floats; which one scipy picks is its business, so a
    # near-tie is left to scipy itself.
    if any(s != best and s - best < _TIE for s in sums):
        return _mp_ned_hungarian(pred_paths, gt_paths)
    return best / size


# Far below any real gap between assignments (NEDs are ratios of small
# integers), far above float rounding of a sum of three.
_TIE = 1e-9
