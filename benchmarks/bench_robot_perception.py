"""The robot's success under a degraded perception against ideal perception, paired by scenario.

Runs ``unograsp robot run`` (paper mode, lift executor) on one suite twice:
ideal perception (one seed: the lift and the reasoners are deterministic, so
more seeds repeat it) and the degraded one over ``--seeds`` run seeds (each
seed draws its own observation of every bin state). For each reasoner it
prints the share of episodes that succeeded with a Wilson 95 % interval, and
the difference (degraded minus ideal) with a 95 % interval from a paired
bootstrap over scenarios (4,000 draws, seeded; a scenario's degraded success
is its mean over the seeds), and whether the difference lies within
``--within`` points. Runs are kept under ``--work`` and resumed by the robot
command's own checks::

    python benchmarks/bench_robot_perception.py --suite SUITE.json [--suite SUITE2.json ...] --work DIR \\
        --truth image --perception stereo+ragged --seeds 3 [--reasoner geometric --reasoner learned] \\
        [--model MODEL.json] [--json OUT]

With several suites the figures pool their scenarios (the bootstrap draws scenarios of every suite);
each suite's own figure is printed first. ``--model`` hands a learned model file to every reasoner
(so name only ``learned`` then).

Bad input gives one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

DRAWS = 4000


def episodes(run: Path) -> dict[tuple[int, str, str], bool]:
    """{(seed, scenario, reasoner): success} of a run folder (one seed, or seedS/ folders)."""
    files = sorted(run.glob("seed*/episodes.jsonl")) or [run / "episodes.jsonl"]
    out = {}
    for f in files:
        seed = int(f.parent.name[4:]) if f.parent.name.startswith("seed") else 0
        for line in f.read_text().splitlines():
            row = json.loads(line)
            out[(seed, row["scenario"], row["reasoner"])] = bool(row["result"]["success"])
    return out


def paired(ideal: dict[str, bool], degraded: dict[str, list[bool]], seed: int = 0) -> dict:
    """Shares, their Wilson intervals and the paired bootstrap interval of the difference (points)."""
    import numpy as np

    from unograsp.evaluation.intervals import wilson

    scs = sorted(ideal)
    a = np.array([float(ideal[s]) for s in scs])
    b = np.array([float(np.mean(degraded[s])) for s in scs])
    k_b, n_b = sum(sum(degraded[s]) for s in scs), sum(len(degraded[s]) for s in scs)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(scs), size=(DRAWS, len(scs)))
    diffs = 100.0 * (b[picks] - a[picks]).mean(axis=1)
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return {"n": len(scs), "ideal": float(100.0 * a.mean()), "ideal_ci": wilson(int(a.sum()), len(scs)),
            "degraded": 100.0 * k_b / n_b, "degraded_ci": wilson(int(k_b), int(n_b)), "degraded_episodes": int(n_b),
            "diff": float(100.0 * (b.mean() - a.mean())), "diff_ci": [float(lo), float(hi)]}


def main(argv: list[str] | None = None) -> int:
    from unograsp import cli
    from unograsp.errors import UsageError
    from unograsp.sim.perception import parse_perception

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", action="append", required=True, help="scenario suite (repeat: scenarios pooled)")
    p.add_argument("--work", required=True, help="folder for the runs (resumed when they match)")
    p.add_argument("--truth", default="image", choices=("image", "extraction", "physics"))
    p.add_argument("--perception", default="stereo+ragged")
    p.add_argument("--seeds", type=int, default=3, help="run seeds of the degraded runs (0..K-1)")
    p.add_argument("--reasoner", action="append", default=None, help="default: geometric and learned")
    p.add_argument("--within", type=float, default=5.0, help="the target: points of ideal success")
    p.add_argument("--limit", type=int, default=None, help="only the first N scenarios (a quick check)")
    p.add_argument("--model", default=None, help="learned model file handed to the reasoners (default: shipped)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    try:
        perception = parse_perception(args.perception)
        if args.seeds < 1:
            raise UsageError(f"--seeds {args.seeds}: must be at least 1")
        reasoners = args.reasoner or ["geometric", "learned"]
        work = Path(args.work)
        runs = {"ideal": (parse_perception("ideal"), 1), "degraded": (perception, args.seeds)}
        got = {"ideal": {}, "degraded": {}}
        for k, suite in enumerate(args.suite):
            # One folder per suite (the first keeps the layout of a single-suite work folder).
            base = work if k == 0 else work / f"suite{k}"
            for key, (per, seeds) in runs.items():
                out = base / f"{args.truth}_{per.name.replace('+', '_')}"
                argv_run = ["robot", "run", "--suite", suite, "--mode", "paper", "--executor", "lift", "--truth",
                            args.truth, "--sensor", per.sensor, "--segmenter", per.segmenter, "--out", str(out),
                            "--no-images", "--quiet"] + (["--seeds", str(seeds)] if seeds > 1 else [])
                if args.limit:
                    argv_run += ["--limit", str(args.limit)]
                if args.model:
                    argv_run += ["--model", args.model]
                for r in reasoners:
                    argv_run += ["--reasoner", r]
                code = cli.main(argv_run)
                if code != 0:
                    raise UsageError(f"robot run of {suite} under {per.name} failed (exit {code})")
                got[key].update({(seed, (k, sc), name): ok for (seed, sc, name), ok in episodes(out).items()})
    except (UsageError, ValueError) as exc:
        print(f"bench_robot_perception: {exc}", file=sys.stderr)
        return 2
    print(f"paper/lift, {args.truth} truth, ideal vs {perception.name} ({args.seeds} seeds), success % of episodes")
    per_suite = {}
    if len(args.suite) > 1:
        for k, suite in enumerate(args.suite):
            part = {key: {i: ok for i, ok in v.items() if i[1][0] == k} for key, v in got.items()}
            per_suite[suite] = _table(part, reasoners, args.within, perception.name, f"suite {suite}")
    rows = _table(got, reasoners, args.within, perception.name, "pooled" if len(args.suite) > 1 else None)
    if args.json:
        from unograsp.runs import write_json_atomic

        write_json_atomic(args.json, {"suite": args.suite, "truth": args.truth, "perception": perception.name,
                                      "seeds": args.seeds, "model": args.model, "reasoners": rows,
                                      "per_suite": per_suite}, sort_keys=True)
    return 0


def _table(got: dict, reasoners: list[str], within: float, perception: str, title: str | None) -> dict:
    """Per reasoner the paired figures of ``got`` ({"ideal"|"degraded": {(seed, scenario, reasoner): ok}}), printed."""
    if title:
        print(title)
    rows = {}
    for r in reasoners:
        ideal = {sc: ok for (_, sc, name), ok in got["ideal"].items() if name == r}
        degraded: dict[str, list[bool]] = {}
        for (_, sc, name), ok in got["degraded"].items():
            if name == r:
                degraded.setdefault(sc, []).append(ok)
        fig = paired(ideal, degraded)
        fig["within_target"] = (abs(fig["diff"]) <= within, fig["diff_ci"][0] >= -within)
        rows[r] = fig
        print(f"{r:>10}  ideal {fig['ideal']:.1f} {[round(x * 100, 1) for x in fig['ideal_ci']]} n={fig['n']}  "
              f"{perception} {fig['degraded']:.1f} {[round(x * 100, 1) for x in fig['degraded_ci']]} "
              f"n={fig['degraded_episodes']}  diff {fig['diff']:+.1f} [{fig['diff_ci'][0]:+.1f}, "
              f"{fig['diff_ci'][1]:+.1f}]  within {within:g}: point {fig['within_target'][0]}, "
              f"beyond the interval {fig['within_target'][1]}")
    return rows


if __name__ == "__main__":
    sys.exit(main())
