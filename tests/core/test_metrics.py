"""Hand-computed cases for the pure metric functions of spec §5."""

from __future__ import annotations

from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from unograsp.evaluation.metrics import mp_ned, ned, pairs_of_paths, set_prf

E = 1e-8

SET_CASES = [
    # perfect single-element match, strict rule: exactly 1
    ([3], [3], 0.0, (1.0, 1.0, 1.0)),
    # one right, one wrong extra: P 1/2, R 1, F1 2/3
    ([3, 5], [3], 0.0, (0.5, 1.0, 2 / 3)),
    # one of two GT found: P 1, R 1/2, F1 2/3
    ([3], [3, 5], 0.0, (1.0, 0.5, 2 / 3)),
    # disjoint sets: all zero
    ([1], [2], 0.0, (0.0, 0.0, 0.0)),
    # empty prediction, strict: P has a zero denominator -> 0
    ([], [2], 0.0, (0.0, 0.0, 0.0)),
    # both empty, strict: every denominator is zero -> 0
    ([], [], 0.0, (0.0, 0.0, 0.0)),
    # duplicates in the prediction are one element (a set)
    ([3, 3, 3], [3], 0.0, (1.0, 1.0, 1.0)),
    # epsilon rule, 2 of 3 predicted right out of 4 GT: P 2/(3+e), R 2/(4+e)
    ([1, 2, 9], [1, 2, 3, 4], E, (2 / (3 + E), 2 / (4 + E), None)),
    # epsilon rule, both empty: 0/(0+e) = 0 and F1 0/(0+e) = 0
    ([], [], E, (0.0, 0.0, 0.0)),
]


@pytest.mark.parametrize("pred, gt, eps, expected", SET_CASES)
def test_set_prf(pred, gt, eps, expected):
    p, r, f1 = set_prf(pred, gt, eps)
    ep, er, ef = expected
    assert p == pytest.approx(ep, abs=1e-15)
    assert r == pytest.approx(er, abs=1e-15)
    if ef is None:  # the epsilon F1 follows from P and R by the official formula
        ef = 2 * ep * er / (ep + er + eps)
    assert f1 == pytest.approx(ef, abs=1e-15)


def test_epsilon_f1_of_perfect_match_is_exact():
    # P = R = 1/(1+e) and F1 = 2P^2/(2P+e), computed in exact rationals:
    # 0.999999985000000124999999125...
    e = Fraction(1, 10**8)
    p = 1 / (1 + e)
    exact = 2 * p * p / (2 * p + e)
    _, _, f1 = set_prf([7], [7])
    assert abs(Fraction(f1) - exact) < Fraction(1, 10**15)
    assert f"{f1:.9f}" == "0.999999985"


PAIR_CASES = [
    # one path of three: two consecutive pairs
    ([[5, 4, 2]], {(5, 4), (4, 2)}),
    # two paths sharing the lower pair: the set holds it once
    ([[6, 3], [7, 3]], {(6, 3), (7, 3)}),
    # an unobstructed target contributes no pair
    ([[1]], set()),
    # no paths at all
    ([], set()),
    # repeated pair across two paths counts once
    ([[1, 2, 3], [4, 2, 3]], {(1, 2), (2, 3), (4, 2)}),
]


@pytest.mark.parametrize("paths, expected", PAIR_CASES)
def test_pairs_of_paths(paths, expected):
    assert pairs_of_paths(paths) == expected


def test_pair_prf_hand_computed():
    # GT pairs {(5,4),(4,2)}; prediction [[5,2]] + [[4,2]] -> pairs {(5,2),(4,2)}: tp 1, fp 1, fn 1
    p, r, f1 = set_prf(pairs_of_paths([[5, 2], [4, 2]]), pairs_of_paths([[5, 4, 2]]), 0.0)
    assert (p, r, f1) == (0.5, 0.5, 0.5)


NED_CASES = [
    # identical
    ([1, 2, 3], [1, 2, 3], 0.0),
    # one deletion out of three
    ([1, 3], [1, 2, 3], 1 / 3),
    # one substitution out of two
    ([5, 2], [4, 2], 1 / 2),
    # nothing in common, different lengths: 3 edits / 3
    ([7], [1, 2, 3], 1.0),
    # both empty is defined as 0
    ([], [], 0.0),
    # ids above 255 are ids, not characters
    ([1000, 2], [1001, 2], 1 / 2),
]


@pytest.mark.parametrize("p, g, expected", NED_CASES)
def test_ned(p, g, expected):
    assert ned(p, g) == pytest.approx(expected, abs=1e-15)


MP_NED_CASES = [
    # identical single path
    ([[5, 4, 2]], [[5, 4, 2]], 0.0),
    # identical two paths, permuted: the assignment pairs them up
    ([[7, 3], [6, 3]], [[6, 3], [7, 3]], 0.0),
    # three paths permuted (general Hungarian path)
    ([[3, 1], [2, 1], [4, 5, 1]], [[4, 5, 1], [3, 1], [2, 1]], 0.0),
    # one GT path missing from the prediction: padding cost 1, / 2
    ([[6, 3]], [[6, 3], [7, 3]], 0.5),
    # one extra predicted path: padding cost 1, / 2
    ([[6, 3], [7, 3], [8, 3]], [[6, 3], [7, 3]], 1 / 3),
    # empty prediction: every GT path padded -> 1
    ([], [[6, 3], [7, 3]], 1.0),
    # empty GT (never in released data, still total): 1
    ([[6, 3]], [], 1.0),
    # both empty: 0
    ([], [], 0.0),
    # one substitution in one of two paths: (1/2 + 0) / 2
    ([[6, 3], [9, 3]], [[6, 3], [7, 3]], 0.25),
]


@pytest.mark.parametrize("pred, gt, expected", MP_NED_CASES)
def test_mp_ned(pred, gt, expected):
    assert mp_ned(pred, gt) == pytest.approx(expected, abs=1e-15)


def _scipy_mp_ned(pred, gt):
    """The released tools' MP_NED: a padded square matrix, scipy's assignment, numpy's sum of its picks."""
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    size = max(len(pred), len(gt))
    cost = np.ones((size, size))
    for i, p in enumerate(pred):
        for j, g in enumerate(gt):
            cost[i, j] = ned(p, g)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].sum() / size)


_path = st.lists(st.integers(1, 6), min_size=1, max_size=5)


@settings(max_examples=1000, deadline=None)
@given(st.lists(_path, max_size=4), st.lists(_path, min_size=1, max_size=4))
def test_mp_ned_equals_scipys_assignment(pred, gt):
    # the exact hand solver must return scipy's value to the bit
    if pred:
        assert mp_ned(pred, gt) == _scipy_mp_ned(pred, gt)


# Path sets where many assignments tie, some of them only in exact arithmetic, and sizes past the hand solver.
TIE_CASES = [
    # every pair at 1/3 or 2/3: totals that tie exactly but may round apart
    ([[1, 2, 3], [4, 5, 6], [7, 8, 9]], [[1, 2, 0], [0, 5, 6], [7, 0, 0]]),
    # 1/3 + 1/6 against 1/2: equal in exact arithmetic
    ([[1, 2, 3], [1, 2, 3, 4, 5, 6]], [[1, 2, 9], [1, 2, 3, 4, 5, 9]]),
    # seven paths, the largest the hand solver takes
    ([[k, 9] for k in range(7)], [[k + 1, 9] for k in range(7)]),
    # eight paths: scipy decides
    ([[k, 9] for k in range(8)], [[k, 9] for k in range(1, 9)]),
    # padding rows that tie with each other (all cost 1)
    ([[1]], [[2], [3], [4], [5]]),
]


@pytest.mark.parametrize("pred, gt", TIE_CASES)
def test_mp_ned_ties_and_large_cases_equal_scipy(pred, gt):
    assert mp_ned(pred, gt) == _scipy_mp_ned(pred, gt)


def test_mp_ned_equals_scipy_on_many_random_ties():
    # short paths over few ids make costs of 0, 1/3, 1/2, 2/3 and 1 that tie often
    import random

    rng = random.Random(5)
    for _ in range(3000):
        size = rng.randint(2, 7)
        pred = [[rng.randint(1, 3) for _ in range(rng.randint(1, 3))] for _ in range(rng.randint(1, size))]
        gt = [[rng.randint(1, 3) for _ in range(rng.randint(1, 3))] for _ in range(rng.randint(1, size))]
        assert mp_ned(pred, gt) == _scipy_mp_ned(pred, gt), (pred, gt)
