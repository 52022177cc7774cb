"""Bootstrap intervals of group SR-F1 and Balanced SR-F1 (unograsp.evaluation.intervals), checked by hand."""

from __future__ import annotations

import time

import numpy as np
import pytest

from unograsp.evaluation.intervals import (
    bootstrap_means,
    group_intervals,
    percentile_interval,
    small_groups,
)

GROUPS = ("No-Occ", "Easy", "Medium", "Hard")


@pytest.mark.parametrize("values, want", [
    # every query scores the same: every resample's mean is that score, the interval is a point
    ([1.0, 1.0, 1.0], [1.0, 1.0]),
    ([0.25], [0.25, 0.25]),
    # two queries 0 and 1: a resample's mean is 0, 0.5 or 1 with chances 1/4, 1/2, 1/4, so the
    # 2.5 % and 97.5 % quantiles of 2,000 resamples are 0 and 1
    ([0.0, 1.0], [0.0, 1.0]),
])
def test_interval_by_hand(values, want):
    assert percentile_interval(bootstrap_means(values)) == want


def test_interval_of_a_large_sample_is_the_normal_width():
    # 400 queries, half right: the standard error is sqrt(0.25 / 400) = 0.025, so the 95 % interval
    # is about 0.5 ± 1.96 · 0.025 = [0.451, 0.549]; a percentile bootstrap lands within a point of it
    lo, hi = percentile_interval(bootstrap_means([0.0, 1.0] * 200))
    assert lo == pytest.approx(0.451, abs=0.01) and hi == pytest.approx(0.549, abs=0.01)


def test_seeded_and_independent_of_other_groups():
    a = group_intervals({"Easy": [0, 1, 1, 0.5], "Hard": [0, 0, 1]}, GROUPS, seed=3)
    # the same scores and seed: the same intervals, to the bit
    assert a == group_intervals({"Easy": [0, 1, 1, 0.5], "Hard": [0, 0, 1]}, GROUPS, seed=3)
    # Hard's interval does not change when Easy's scores do (each group has its own stream)
    b = group_intervals({"Easy": [1, 1, 0, 0, 0, 1], "Hard": [0, 0, 1]}, GROUPS, seed=3)
    assert a["groups"]["Hard"] == b["groups"]["Hard"]
    # another stream draws other resamples (an interval of so few values may still coincide)
    one = bootstrap_means([0, 1, 1, 0.5], rng=np.random.default_rng(3))
    other = bootstrap_means([0, 1, 1, 0.5], rng=np.random.default_rng(4))
    assert not np.array_equal(one, other)


@pytest.mark.parametrize("scores, balanced", [
    # three perfect groups, Hard empty: Balanced is 0.75 in every replicate (empty counts 0)
    ({"No-Occ": [1.0] * 5, "Easy": [1.0] * 3, "Medium": [1.0, 1.0]}, [0.75, 0.75]),
    # all four groups constant: Balanced is their mean, (1 + 0 + 0.5 + 0.5) / 4 = 0.5
    ({"No-Occ": [1.0], "Easy": [0.0, 0.0], "Medium": [0.5] * 4, "Hard": [0.5]}, [0.5, 0.5]),
])
def test_balanced_interval_by_hand(scores, balanced):
    out = group_intervals(scores, GROUPS)
    assert out["balanced"] == balanced
    # a group without queries has no interval
    assert all((out["groups"][g] is None) == (not scores.get(g)) for g in GROUPS)


def test_balanced_interval_holds_the_point_estimate():
    rng = np.random.default_rng(0)
    scores = {g: rng.random(n).tolist() for g, n in zip(GROUPS, (50, 40, 30, 8))}
    out = group_intervals(scores, GROUPS)
    point = sum(np.mean(v) for v in scores.values()) / 4
    lo, hi = out["balanced"]
    assert lo < point < hi
    # the 8-query group's interval is wider than the 50-query group's
    width = {g: out["groups"][g][1] - out["groups"][g][0] for g in GROUPS}
    assert width["Hard"] > width["No-Occ"]


def test_fast_on_a_large_bench():
    # 20,000 queries over four groups, 2,000 resamples each: well under two seconds on one core
    scores = {g: np.random.default_rng(1).random(5000).tolist() for g in GROUPS}
    start = time.perf_counter()
    group_intervals(scores, GROUPS)
    assert time.perf_counter() - start < 2.0


@pytest.mark.parametrize("counts, want", [
    ({"No-Occ": 40, "Easy": 29, "Medium": 0, "Hard": 5}, ["Easy", "Hard"]),  # 0 is empty, not small
    ({"No-Occ": 30, "Easy": 300}, []),  # 30 is enough
])
def test_small_groups(counts, want):
    assert small_groups(counts) == want


def test_bad_input_is_refused():
    with pytest.raises(ValueError):
        bootstrap_means([])


def _result(n_hard: int) -> dict:
    groups = {g: {"n": 40, "SR-F1": 0.9, "ci95": [0.8, 0.97]} for g in GROUPS}
    groups["Hard"] = {"n": n_hard, "SR-F1": 1.0, "ci95": [1.0, 1.0]}
    return {"groups": groups, "balanced_sr_f1": 0.925, "balanced_sr_f1_ci95": [0.87, 0.96],
            "coverage": {"scored": 120 + n_hard, "gt": 120 + n_hard},
            "small_groups": small_groups({g: v["n"] for g, v in groups.items()})}


@pytest.mark.parametrize("n_hard, warned", [
    (5, True),    # the demo's five Hard queries: the summary says the figures rest on few queries
    (30, False),  # thirty are enough: no warning
])
def test_demo_summary_shows_intervals_and_small_groups(n_hard, warned):
    from unograsp.demo import summary_table

    text = summary_table({("geometric", "som", "official"): _result(n_hard)})
    assert "100.0 [100.0–100.0] (n=%d)" % n_hard in text and "92.5 [87.0–96.0]" in text
    assert ("Fewer than 30 queries in Hard (n=%d)" % n_hard in text) == warned


@pytest.mark.parametrize("k, n, want", [
    # 0 of 10: lo 0, hi = z² / (n + z²) = 3.8415 / 13.8415 = 0.2775
    (0, 10, [0.0, 0.2775]),
    # 5 of 10: centre 0.5, half = z·sqrt(0.025 + z²/400) / (1 + z²/10) = 1.96 · 0.18601 / 1.38415 = 0.2634
    (5, 10, [0.2366, 0.7634]),
    # 10 of 10: mirror of 0 of 10
    (10, 10, [0.7225, 1.0]),
])
def test_wilson_by_hand(k, n, want):
    from unograsp.evaluation.intervals import wilson

    assert wilson(k, n) == pytest.approx(want, abs=1e-4)


def test_wilson_without_trials():
    from unograsp.evaluation.intervals import wilson

    assert wilson(0, 0) is None


@pytest.mark.parametrize("conf, correct, want", [
    # two bins used of ten: 0.04 and 0.08 in bin 0 (mean 0.06, one right of two), 1.0 in the last bin
    ([0.04, 0.08, 1.0], [1, 0, 1], [(0.0, 2, 0.06, 0.5), (0.9, 1, 1.0, 1.0)]),
    # 0.1 lands in bin 1 (0.1 <= p < 0.2)
    ([0.1], [0], [(0.1, 1, 0.1, 0.0)]),
])
def test_reliability_bins_by_hand(conf, correct, want):
    from unograsp.evaluation.plots import reliability_bins

    got = [(r["lo"], r["n"], r["confidence"], r["accuracy"]) for r in reliability_bins(conf, correct)]
    assert got == [pytest.approx(w) for w in want]


def test_interval_of_many_distinct_scores():
    # 400 distinct scores evenly over [0, 1] (resampled by index, not by counts): sd 0.2887 / 20 = 0.01443,
    # so the interval is about 0.5 ± 1.96 · 0.01443 = [0.4717, 0.5283]
    lo, hi = percentile_interval(bootstrap_means(np.linspace(0, 1, 400)))
    assert lo == pytest.approx(0.4717, abs=0.006) and hi == pytest.approx(0.5283, abs=0.006)


def test_difficulty_chart_of_epsilon_scores(tmp_path):
    # the official protocol's perfect score is 0.99999998..., whose resampled means can round a hair above
    # the group's own mean: the chart still draws (error bars are never negative)
    pytest.importorskip("matplotlib")
    from unograsp.evaluation.plots import difficulty_chart

    value = 2 * (1 / (1 + 1e-8)) ** 2 / (2 / (1 + 1e-8) + 1e-8)
    scores = {g: [value] * 7 for g in GROUPS}
    ci = group_intervals(scores, GROUPS)
    res = {"groups": {g: {"n": 7, "SR-F1": float(np.mean(scores[g])), "ci95": ci["groups"][g]} for g in GROUPS},
           "balanced_sr_f1": float(np.mean([np.mean(v) for v in scores.values()])), "balanced_sr_f1_ci95": ci["balanced"]}
    names = difficulty_chart([("perfect", res)], tmp_path)
    assert names == ["difficulty.png", "difficulty.svg"] and all((tmp_path / n).stat().st_size > 1000 for n in names)
