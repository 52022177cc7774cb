"""How often the grasp sampler finds no candidate for a well-visible object, by object size.

    python benchmarks/bench_grasp_candidates.py --suite SUITE.json [--visible 0.8]

For every scene of a ``robot scenarios`` suite (its first state, rebuilt in
MuJoCo and observed from the top camera) and every object of which at least
``--visible`` of its amodal mask is seen, the grasp executor's sampler
(``robot.grasp.candidates``, seed 0) is asked for candidates. Objects are
binned by their width across their long axis in the picture (4 standard
deviations of their visible points' world x, y across it); the table gives
per bin the objects, those without a candidate and the share, then the
sampler's reasons for the lines it did not keep.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

BINS = ((0, 30), (30, 45), (45, 60), (60, 81), (81, 10_000))  # mm across; 81 mm is the jaw's widest grasp


def main() -> None:
    from unograsp.robot import grasp
    from unograsp.robot.sim import SimRobot

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", required=True, help="suite JSON from `unograsp robot scenarios`")
    ap.add_argument("--visible", type=float, default=0.8, help="least visible share of an object (default 0.8)")
    args = ap.parse_args()
    suite = json.loads(Path(args.suite).read_text())
    rows, reasons = [], {}
    for scene in sorted({s["scene"] for s in suite["scenarios"]}):
        robot = SimRobot(Path(suite["scenes"]) / scene, executor="grasp")
        obs = robot.observe()
        xyz, _ = grasp._world_maps(obs)
        half = (robot.world.bin_spec.half_x, robot.world.bin_spec.half_y)
        for oid in sorted(obs.view.objects):
            pts = xyz[obs.instance_map == oid]
            pts = pts[np.isfinite(pts).all(1)]
            if obs.view.visible_fraction(oid) < args.visible or len(pts) < 4:
                continue
            spread = np.linalg.eigvalsh(np.cov((pts[:, :2] - pts[:, :2].mean(0)).T))
            n = len(grasp.candidates(obs, oid, half, np.random.default_rng(0), why=reasons))
            rows.append((1000 * 4 * float(np.sqrt(max(spread[0], 0.0))), n, scene, oid, robot.words[oid][0]))
    print(f"{len(rows)} objects at least {args.visible:.0%} visible in {suite['scenes']}")
    print("| width across | objects | no candidate | share |\n|---|---|---|---|")
    for lo, hi in BINS:
        sel = [r for r in rows if lo <= r[0] < hi]
        none = [r for r in sel if r[1] == 0]
        print(f"| {lo}-{hi if hi < 10_000 else ''} mm | {len(sel)} | {len(none)} | "
              f"{100 * len(none) / max(1, len(sel)):.0f} % |")
    print("finger lines not kept, by reason:", json.dumps(dict(sorted(reasons.items()))))


if __name__ == "__main__":
    main()
