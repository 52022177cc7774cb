"""Scene-level train/val/test splits and the No-Occ test sampling (spec §4)."""

from __future__ import annotations

import random
from collections.abc import Sequence

from unograsp.unobench.layout import SPLITS


def parse_ratio(text: str) -> tuple[float, float, float]:
    """'7:1:2' -> (7.0, 1.0, 2.0).

    Raises:
        ValueError: not three finite non-negative numbers with a positive sum (nan and inf are refused).
    """
    parts = text.split(":")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"split {text!r} is not three numbers like 7:1:2") from None
    import math

    # The sum too: three finite 1e308 add up to infinity, and the split sizes to NaN.
    if len(vals) != 3 or not all(math.isfinite(v) and v >= 0 for v in vals) or not 0 < sum(vals) < math.inf:
        raise ValueError(f"split {text!r} must be three non-negative numbers with a positive sum, like 7:1:2")
    return vals  # type: ignore[return-value]


def split_scenes(scene_ids: Sequence[str], ratio: Sequence[float] = (7, 1, 2), seed: int = 0) -> dict[str, list[str]]:
    """Assign whole scenes to splits.

    The scenes are shuffled with the seed and cut by largest-remainder counts,
    so the split sizes are as close to the ratio as whole scenes allow and the
    same seed always gives the same split.

    Returns:
        {split: sorted scene ids}; every scene in exactly one split.
    """
    ids = sorted(set(scene_ids))
    random.Random(seed).shuffle(ids)
    total = float(sum(ratio))
    exact = [len(ids) * r / total for r in ratio]
    counts = [int(e) for e in exact]
    for k in sorted(range(3), key=lambda k: (-(exact[k] - counts[k]), k))[: len(ids) - sum(counts)]:
        counts[k] += 1
    out, start = {}, 0
    for name, n in zip(SPLITS, counts):
        out[name] = sorted(ids[start:start + n])
        start += n
    return out


def sample_no_occ(keys: Sequence, limit: int | None, seed: int) -> set:
    """The No-Occ test queries to keep: all of them, or `limit` drawn with the seed."""
    if limit is None or len(keys) <= limit:
        return set(keys)
    return set(random.Random(f"no-occ|{seed}").sample(sorted(keys), limit))
