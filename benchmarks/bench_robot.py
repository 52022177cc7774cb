"""Robot suite tables and timings: oracle and geometric, lift and grasp, paper and closed mode, each truth.

    python benchmarks/bench_robot.py [--scenes DIR] [--out DIR] [--n 30] [--workers 2] [--seeds 3]
                                     [--truths extraction,image,physics] [--md OUT.md] [--defer-below P]
                                     [--suite SUITE.json] [--reasoners oracle,geometric] [--pairs paper:lift,...]

Makes robot-ready scenes when DIR holds none (60 scenes, seed 1, primitives
and household, 10-22 objects, top view at 640x480), a suite of --n scenarios
(with the image/physics agreement), then runs every (mode, executor) pair
under each truth with `unograsp robot run --seeds K` in a fresh process each
and prints, per run: the paper's table with the extra columns and the
over-seeds table, wall and CPU time (the children's user + system) with the
load average before and after, the per-step time split, and the truths'
CPU seconds per reasoner step apart from the rest (the loop's own process
time of the truths, probes included, against the whole command's CPU).
``--suite`` plays an existing suite instead (no scenes made). ``--md`` writes
the same as the markdown section of benchmarks/RESULTS.md. ``--defer-below P``
is passed to every run (docs/ROBOT.md, "Deferring").
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path


def _cli(*argv: str) -> None:
    subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], check=True)


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def _lv(counts: dict | None) -> str:
    return " / ".join(f"{k} {v}" for k, v in (counts or {}).items())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="/tmp/unograsp-bench-robot/scenes")
    ap.add_argument("--out", default="/tmp/unograsp-bench-robot")
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--reasoners", default="oracle,geometric")
    ap.add_argument("--pairs", default="paper:lift,closed:lift,paper:grasp,closed:grasp")
    ap.add_argument("--truths", default="extraction,image,physics")
    ap.add_argument("--md", help="write the markdown section here")
    ap.add_argument("--defer-below", default="0", help="robot run --defer-below P for every run (default 0: never)")
    ap.add_argument("--suite", help="an existing suite JSON to play (its scenes as it names them)")
    args = ap.parse_args()
    scenes, out = Path(args.scenes), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.suite:
        suite = Path(args.suite)
        made = f"Suite: {suite} ({len(json.loads(suite.read_text())['scenarios'])} scenarios)."
    else:
        if not any(scenes.glob("scene_*/DONE")):
            _cli("generate", "--out", str(scenes), "--scenes", "60", "--seed", "1", "--robot-ready", "--assets",
                 "primitives,household", "--objects", "10-22", "--views", "top", "--workers", str(args.workers),
                 "--quiet")
        suite = out / "suite.json"
        t0, c0, l0 = time.perf_counter(), _cpu(), _load()
        _cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(suite), "--n", str(args.n))
        made = (f"Suite: {args.n} scenarios from {scenes} (`robot scenarios`: {time.perf_counter() - t0:.1f} s "
                f"wall, {_cpu() - c0:.1f} s CPU, load {l0}).")
    agreement = json.loads(suite.read_text()).get("agreement", {})
    md = [made, "",
          "Image against physics on the suite's first states: "
          f"{agreement.get('image_edges_unconfirmed')} of {agreement.get('image_edges')} image edges "
          f"(overlap >= {agreement.get('min_overlap')}) not confirmed by physics; "
          f"{agreement.get('supports_missed')} of {agreement.get('supports')} supports missed by the image; "
          f"levels by removals: image {_lv(agreement.get('levels', {}).get('image'))}, "
          f"physics {_lv(agreement.get('levels', {}).get('physics'))} ({agreement.get('levels_differ')} differ); "
          f"{agreement.get('removals_over_k_max')} targets need more removals than their k_max.", ""]
    from unograsp.robot.results import markdown_table

    timing = ["| run | wall s | CPU s | load before / after | reasoner steps | CPU s per step | "
              "truths' CPU s per step / the rest | "
              "wall split per step (render / truth / reason / execute / reset / settle / build) |",
              "|---|---|---|---|---|---|---|---|"]
    for truth in args.truths.split(","):
        for pair in args.pairs.split(","):
            mode, executor = pair.split(":")
            run = out / f"{mode}_{executor}_{truth}"
            t0, c0, l0 = time.perf_counter(), _cpu(), _load()
            _cli("robot", "run", "--suite", str(suite),
                 *[x for r in args.reasoners.split(",") for x in ("--reasoner", r)], "--mode", mode,
                 "--executor", executor, "--truth", truth, "--seeds", str(args.seeds), "--out", str(run),
                 "--workers", str(args.workers), "--quiet", "--no-images", "--defer-below", args.defer_below)
            wall, cpu, l1 = time.perf_counter() - t0, _cpu() - c0, _load()
            results = json.loads((run / "results.json").read_text())
            table = markdown_table(results)
            print(table, flush=True)
            md += [f"#### {mode} / {executor}, truth {truth}", "", table]
            subs = [run / p for p in results.get("per_seed", [])] or [run]
            steps = 0
            split: dict[str, float] = {}
            for sub in subs:
                for line in (sub / "episodes.jsonl").read_text().splitlines():
                    res = json.loads(line)["result"]
                    steps += res["steps"]
                    for k, v in res["seconds"].items():
                        if isinstance(v, (int, float)):  # "planning" is the per-step list
                            split[k] = split.get(k, 0.0) + v
            per = {k: v / max(1, steps) for k, v in split.items()}
            truth_cpu = per.get("truth_cpu", 0.0)
            line = (f"| {mode} / {executor} / {truth} ({len(subs)} seeds) | {wall:.1f} | {cpu:.1f} | {l0} / {l1} | "
                    f"{steps} | {cpu / max(1, steps):.2f} | {truth_cpu:.3f} / {cpu / max(1, steps) - truth_cpu:.3f} | "
                    + " / ".join(f"{per.get(k, 0):.3f}" for k in ("render", "truth", "reason", "execute", "reset",
                                                                  "settle", "build")) + " |")
            print(line, flush=True)
            timing.append(line)
    md += ["#### Time", "", f"{platform.node()}: {os.cpu_count()} cores, {args.workers} workers; wall and CPU are "
           "for the whole command (every seed); the truths' CPU is the loop's process time of the truths (every "
           "truth logged, the extraction probes included) per reasoner step, the rest is the command's CPU per step "
           "less it; the wall split is the loop's own per-step accounting (mean over reasoner steps, shared work "
           "split between those sharing it).", "", *timing, ""]
    if args.md:
        Path(args.md).write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
