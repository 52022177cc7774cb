"""The paper's difficulty levels (Sec. 3.1): their names, their order and the rule that assigns them.

One home for the four names that the builder writes into ``new_difficulty``,
the evaluator groups by and the reports print. It imports nothing, so any
layer may use it, down to ``unograsp eval --help``.
"""

from __future__ import annotations

NO_OCC, EASY, MEDIUM, HARD = "No-Occ", "Easy", "Medium", "Hard"
LEVELS = (NO_OCC, EASY, MEDIUM, HARD)  # easiest first: the order of every table


def difficulty(k_min: int, num_paths: int) -> str:
    """The difficulty level of a query.

    Args:
        k_min: edges on the shortest path (0 for an unobstructed target).
        num_paths: number of paths (1 for an unobstructed target).

    Raises:
        ValueError: k_min < 0 or num_paths < 1.
    """
    if k_min < 0 or num_paths < 1:
        raise ValueError(f"need k_min >= 0 and num_paths >= 1, got {k_min}, {num_paths}")
    if k_min == 0:
        return NO_OCC
    if k_min == 1:
        return EASY if num_paths == 1 else MEDIUM
    if k_min == 2:
        return MEDIUM if num_paths <= 2 else HARD
    return HARD
