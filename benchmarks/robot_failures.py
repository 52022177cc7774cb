"""Why a robot run's steps were invalid: which edge the answer got wrong, read from the run's step rows.

Each invalid step of a ``unograsp robot run`` output (its ``steps/*.jsonl``, every seed) is sorted by
what the answer named that the step's truth does not hold as a top:

- ``invented``: an object that obstructs nothing on the target's path (an edge the reasoner invented);
- ``covered``: an obstructor of the target that is itself still covered (an edge above it missed);
- ``target``: the target while it is still covered (an edge above it missed);
- ``empty``: no object named.

A step that names objects of two kinds counts once for each. Per reasoner it prints the counts, the
count per episode and the mean confidence of the answers of each kind::

    python benchmarks/robot_failures.py RUN [RUN ...]

Bad input (a folder without step rows) gives one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

KINDS = ("invented", "covered", "target", "empty")


def target_of(scenario: str) -> int:
    """The target id a scenario name ends with (``..._t12`` -> 12)."""
    return int(scenario.rsplit("_t", 1)[1])


def kinds_of(step: dict) -> set[str]:
    """The kinds of error of one invalid step row (empty set for a valid one)."""
    if step.get("valid") is not False:
        return set()
    truth = step["truth"]
    tops, ancestors = set(truth["tops"]), set(truth["ancestors"])
    named = {int(v) for v in step.get("predicted") or []}
    if not named:
        return {"empty"}
    target = target_of(step["scenario"])
    return {"target" if x == target else "covered" if x in ancestors else "invented" for x in named - tops}


def tally(runs: list[Path]) -> dict[str, dict]:
    """Per reasoner: episodes, and per kind the count and the confidences of the steps of that kind."""
    out: dict[str, dict] = defaultdict(lambda: {"episodes": 0, **{k: [] for k in KINDS}})
    for run in runs:
        files = sorted(run.glob("steps/*.jsonl")) + sorted(run.glob("seed*/steps/*.jsonl"))
        if not files:
            raise ValueError(f"{run}: no steps/*.jsonl (not a robot run output folder)")
        for f in files:
            for line in f.read_text(encoding="utf-8").splitlines():
                row = json.loads(line)
                if "episode_done" in row:
                    out[row["episode_done"].split(":", 1)[1]]["episodes"] += 1
                elif "step" in row:
                    for k in kinds_of(row):
                        out[row["reasoner"]][k].append(float(row.get("confidence") or 0.0))
    return dict(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", nargs="+", type=Path, help="robot run output folder(s); pooled")
    args = p.parse_args(argv)
    try:
        table = tally(args.run)
    except (OSError, ValueError, KeyError, IndexError) as exc:
        print(f"robot_failures: {exc}", file=sys.stderr)
        return 2
    for name, row in sorted(table.items()):
        n = max(row["episodes"], 1)
        parts = [f"{k} {len(row[k])} ({len(row[k]) / n:.2f}/ep, conf {sum(row[k]) / max(len(row[k]), 1):.2f})"
                 for k in KINDS]
        print(f"{name:>10}  episodes {row['episodes']}  " + "  ".join(parts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
