"""Bootstrap intervals over queries for a group's mean score and for Balanced SR-F1.

A benchmark figure on a small bench (a demo's five Hard queries) says little
without its spread. Each group's SR-F1 gets a percentile bootstrap interval:
the group's per-query scores are resampled with replacement ``resamples``
times and the middle ``level`` share of the resampled means is reported.
Balanced SR-F1 (the mean of the four group means, an empty group counting 0)
gets a stratified interval from the same replicates: each replicate of it
averages the four groups' replicate means, so the groups are resampled
independently, as their sizes are fixed by the bench.

Pure numpy and seeded: the same scores and seed give the same interval, and a
group's interval does not depend on the other groups (each draws from its own
stream, spawned from the seed by the group's position).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is imported where it is used: the eval tables import this module's constants
    import numpy as np

RESAMPLES = 2000
SEED = 0
LEVEL = 0.95
SMALL_GROUP = 30  # below this many queries a group's figure is flagged as resting on few queries
# Resampled index matrices are drawn in blocks of about this many entries, so 20,000 queries
# times 2,000 resamples never hold 40 M indexes at once.
_BLOCK = 4_000_000
_FEW_VALUES = 256  # up to this many distinct scores a resample is drawn as counts per score


def bootstrap_means(values: Sequence[float], resamples: int = RESAMPLES,
                    rng: np.random.Generator | None = None) -> np.ndarray:
    """Means of ``resamples`` resamples (with replacement, same size) of ``values``.

    Args:
        values: per-query scores, at least one.
        resamples: how many resamples.
        rng: the random stream (default: a fresh one seeded with :data:`SEED`).

    Returns:
        A float array of ``resamples`` means.
    """
    import numpy as np

    x = np.asarray(values, dtype=float)
    if x.ndim != 1 or x.size == 0:
        raise ValueError("bootstrap_means needs a non-empty 1-d sequence of scores")
    rng = np.random.default_rng(SEED) if rng is None else rng
    n = x.size
    values, counts = np.unique(x, return_counts=True)
    if values.size <= _FEW_VALUES:
        # Per-query scores take few distinct values (SR-F1 is mostly 0, 1 or a few fractions): a resample is
        # then the same as drawing how often each value occurs, one multinomial row, whatever n is.
        drawn = rng.multinomial(n, counts / n, size=resamples)
        return drawn @ values / n
    rows = max(1, _BLOCK // n)
    out = np.empty(resamples)
    for start in range(0, resamples, rows):
        stop = min(resamples, start + rows)
        idx = rng.integers(0, n, size=(stop - start, n))
        out[start:stop] = x[idx].mean(axis=1)
    return out


def percentile_interval(replicates: np.ndarray, level: float = LEVEL) -> list[float]:
    """The ``[lo, hi]`` percentile interval holding the middle ``level`` share of ``replicates``."""
    import numpy as np

    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(replicates, [tail, 1.0 - tail])
    return [float(lo), float(hi)]


def group_intervals(scores: Mapping[str, Sequence[float]], groups: Sequence[str],
                    resamples: int = RESAMPLES, seed: int = SEED, level: float = LEVEL) -> dict:
    """Intervals of each group's mean score and of their balanced mean (empty groups count 0).

    Args:
        scores: per-query scores of each group (a group may be missing or empty).
        groups: the groups in order; Balanced is the mean over all of them.
        resamples: bootstrap resamples.
        seed: the seed; group ``k`` draws from the ``k``-th stream spawned from it.
        level: the interval's coverage, e.g. 0.95.

    Returns:
        ``{"groups": {g: [lo, hi] or None}, "balanced": [lo, hi]}``; a group
        without scores has no interval (None) and adds 0 to every Balanced
        replicate, as it adds 0 to Balanced itself.
    """
    import numpy as np

    streams = np.random.SeedSequence(seed).spawn(len(groups))
    total = np.zeros(resamples)
    out: dict[str, list[float] | None] = {}
    for g, stream in zip(groups, streams):
        vals = scores.get(g) or []
        if len(vals) == 0:
            out[g] = None
            continue
        reps = bootstrap_means(vals, resamples, np.random.default_rng(stream))
        out[g] = percentile_interval(reps, level)
        total += reps
    balanced = percentile_interval(total / len(groups), level) if groups else None
    return {"groups": out, "balanced": balanced}


def small_groups(counts: Mapping[str, int], threshold: int = SMALL_GROUP) -> list[str]:
    """The groups with at least one but fewer than ``threshold`` queries (their figures are shaky)."""
    return [g for g, n in counts.items() if 0 < n < threshold]


def wilson(successes: int, trials: int, z: float = 1.959963984540054) -> list[float] | None:
    """The Wilson score interval ``[lo, hi]`` of a success rate (95 % by default); None without trials.

    For the few episodes of a robot run, where a bootstrap of 0/1 outcomes
    collapses to a point at 0 % or 100 %, Wilson's interval stays honest.
    """
    import math

    if trials <= 0:
        return None
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return [max(0.0, centre - half), min(1.0, centre + half)]
