"""The grasp executor with the floating jaw and with the UR5e (`--arm none|ur5e`): success, reasons, timings.

    python benchmarks/bench_robot_arm.py [--scenes DIR] [--out DIR] [--n 15] [--mode paper] [--workers 1]

Makes robot-ready scenes when DIR holds none (--n-scenes scenes, seed 1,
primitives and household, 10-22 objects, top view at 640x480, as
bench_robot.py), a suite of --n scenarios, then runs the oracle with
`unograsp robot run --executor grasp` once per arm in a fresh process each
and prints, per arm: the paper's table, the grasp failures by reason (the
arm's "unreachable" and "arm collides with the bin" among them), wall time,
and the wall seconds per execution and per grasp attempt (simulation and
planning: the IK and collision checks are inside). ``--plan-pass`` instead
plans (no physics) every visible object's candidates on each scene's first
observation and counts how often the UR5e can execute the best one, a later
one, or none (by reason). Figures go to benchmarks/RESULTS.md by hand, with
the machine's load.
"""

from __future__ import annotations

import argparse
import collections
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
    ap.add_argument("--scenes", default="/tmp/unograsp-bench-arm/scenes")
    ap.add_argument("--out", default="/tmp/unograsp-bench-arm")
    ap.add_argument("--n-scenes", type=int, default=30)
    ap.add_argument("--n", type=int, default=15)
    ap.add_argument("--mode", choices=("paper", "closed"), default="paper")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--arms", default="none,ur5e")
    ap.add_argument("--plan-pass", action="store_true", help="only the planning pass over the scenes")
    args = ap.parse_args()
    scenes, out = Path(args.scenes), Path(args.out)
    if not any(scenes.glob("scene_*/DONE")):
        _cli("generate", "--out", str(scenes), "--scenes", str(args.n_scenes), "--seed", "1", "--robot-ready",
             "--assets", "primitives,household", "--objects", "10-22", "--views", "top", "--workers",
             str(args.workers), "--quiet")
    if args.plan_pass:
        plan_pass(scenes)
        return
    suite = out / "suite.json"
    _cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(suite), "--n", str(args.n))
    from unograsp.robot.results import markdown_table

    for arm in args.arms.split(","):
        run = out / f"{args.mode}_grasp_{arm}"
        t0 = time.perf_counter()
        _cli("robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--mode", args.mode, "--executor", "grasp",
             "--arm", arm, "--out", str(run), "--workers", str(args.workers), "--quiet", "--no-images")
        wall = time.perf_counter() - t0
        results = json.loads((run / "results.json").read_text())
        steps = [json.loads(x) for f in sorted((run / "steps").glob("*.jsonl")) for x in f.read_text().splitlines()]
        done = [s for s in steps if "step" in s and s["executed"]]
        sim = [s["seconds"]["execute"] if "seconds" in s else s["seconds_sim"] for s in done]
        attempts = sum(max(1, s["outcome"]["attempts"]) for s in done)
        # Physical misses ("rose 3 mm, not held ...") are counted together; planning failures by their words.
        reasons = collections.Counter("slipped or missed" if (s["outcome"]["reason"] or "").startswith("rose")
                                      else s["outcome"]["reason"] for s in done if not s["outcome"]["success"])
        print(markdown_table(results))
        print(f"--arm {arm}: wall {wall:.1f} s for {results['scenarios']} scenarios; {len(done)} executions, "
              f"{attempts} attempts, {sum(s['outcome']['success'] for s in done)} succeeded; "
              f"failures: {dict(reasons)}; "
              f"seconds per execution mean {np.mean(sim) if sim else 0:.2f} (max {max(sim, default=0):.2f}), "
              f"per attempt {sum(sim) / max(1, attempts):.2f}\n", flush=True)


def plan_pass(scenes: Path) -> None:
    """Can the UR5e execute the sampler's best candidate, a later one, or none? Per visible object, no physics."""
    from unograsp.robot import arm, grasp
    from unograsp.robot.sim import SimRobot, close_renderers

    counts: collections.Counter = collections.Counter()
    t0 = time.perf_counter()
    for scene in sorted(p.parent for p in scenes.glob("scene_*/DONE")):
        robot = SimRobot(scene, executor="grasp", arm="ur5e")
        obs = robot.observe()
        half = (robot.world.bin_spec.half_x, robot.world.bin_spec.half_y)
        for oid in sorted(set(np.unique(obs.instance_map).tolist()) - {0}):
            cands = grasp.candidates(obs, oid, half, np.random.default_rng(0))
            first = None
            for k, c in enumerate(cands):
                opening = min(grasp.STROKE_M, c.width + 2 * grasp.PRESHAPE_M)
                try:
                    robot.hand.plan(c.x, c.y, c.z_tip + grasp.FINGER_L + arm.APPROACH_M, c.yaw,
                                    (grasp.STROKE_M - opening) / 2)
                except arm.Unplannable as e:
                    first = first or str(e)
                    continue
                counts["best" if k == 0 else "a later one"] += 1
                break
            else:
                counts[f"none: {first}" if cands else "no candidate"] += 1
    close_renderers()
    print(f"plan pass: {dict(counts)}; {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
