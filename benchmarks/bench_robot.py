"""Robot suite tables and timings: oracle and geometric, lift and grasp, paper and closed mode.

    python benchmarks/bench_robot.py [--scenes DIR] [--out DIR] [--n 30] [--workers 2]

Makes robot-ready scenes when DIR holds none (60 scenes, seed 1, primitives
and household, 10-22 objects, top view at 640x480), a suite of --n scenarios,
then runs the four (mode, executor) pairs with `unograsp robot run` in a
fresh process each and prints, per pair: the paper's table with the extra
columns, wall time, seconds per step, simulation seconds per execution and
per grasp attempt, and the peak RSS of a worker. Figures go to
benchmarks/RESULTS.md by hand, with the machine's load.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _cli(*argv: str) -> None:
    subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="/tmp/unograsp-bench-robot/scenes")
    ap.add_argument("--out", default="/tmp/unograsp-bench-robot")
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reasoners", default="oracle,geometric")
    ap.add_argument("--pairs", default="paper:lift,closed:lift,paper:grasp,closed:grasp")
    args = ap.parse_args()
    scenes, out = Path(args.scenes), Path(args.out)
    if not any(scenes.glob("scene_*/DONE")):
        _cli("generate", "--out", str(scenes), "--scenes", "60", "--seed", "1", "--robot-ready", "--assets",
             "primitives,household", "--objects", "10-22", "--views", "top", "--workers", str(args.workers), "--quiet")
    suite = out / "suite.json"
    _cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(suite), "--n", str(args.n))
    from unograsp.robot.results import markdown_table

    for pair in args.pairs.split(","):
        mode, executor = pair.split(":")
        run = out / f"{mode}_{executor}"
        t0 = time.perf_counter()
        _cli("robot", "run", "--suite", str(suite), *[x for r in args.reasoners.split(",") for x in ("--reasoner", r)],
             "--mode", mode, "--executor", executor, "--out", str(run), "--workers", str(args.workers), "--quiet",
             "--no-images")
        wall = time.perf_counter() - t0
        results = json.loads((run / "results.json").read_text())
        steps = [json.loads(x) for f in sorted((run / "steps").glob("*.jsonl")) for x in f.read_text().splitlines()]
        steps = [s for s in steps if "step" in s]
        sim = [s["seconds_sim"] for s in steps if s["executed"]]
        attempts = sum(max(1, s["outcome"]["attempts"]) for s in steps if s["executed"])
        # One observation per (episode, step), shared by the reasoners of a paper-mode step.
        observe = {(s["scenario"], s["episode"], s["step"]): s.get("seconds_observe", 0.0) for s in steps}
        rss = max(json.loads(x)["worker_peak_rss_mb"] for x in (run / "episodes.jsonl").read_text().splitlines())
        print(markdown_table(results))
        print(f"{mode}/{executor}: wall {wall:.1f} s for {results['scenarios']} scenarios on {args.workers} workers; "
              f"{len(steps)} reasoner steps, {wall * args.workers / max(1, len(steps)):.2f} worker-s per step; "
              f"simulation per execution mean {np.mean(sim) if sim else 0:.2f} s (max {max(sim, default=0):.2f}), "
              f"per attempt {sum(sim) / max(1, attempts):.2f} s; rendering per observation "
              f"{np.mean(list(observe.values())):.3f} s; peak worker RSS {rss:.0f} MB\n", flush=True)


if __name__ == "__main__":
    main()
