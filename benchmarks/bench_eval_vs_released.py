"""Whole-process speed of `unograsp eval` against the released evaluators, side by side.

Builds a realistic messy case with :func:`unograsp.testing.messy.make_case`
(default 4,000 images of 640x480 with 5 objects each, every object queried:
20,000 GT queries and about 19,000 predictions, with one to three paths per
answer, mangled tags, case and spacing variants, degree words, repeated and
non-linking relations, junk parts, points off the objects, duplicates and
unknown keys; ``safe``, so that the released scripts read every line), then runs,
as separate processes with start-up included, the released
``evaluate_som.py`` / ``evaluate_nlp.py`` and ``unograsp eval`` with
``--protocol official`` and with ``--protocol both`` (official and strict in
one process) on the same files, alternating the tools, and prints per
setting the best wall and CPU (user+sys) seconds of each and each ratio
against the released script. It also checks that the official figures equal
the released ones, and prints the machine's load average. The released scripts are found as
:mod:`unograsp.testing.released` finds them (a local mirror of
tev-fbk/UnoGrasp or ``$UNOGRASP_RELEASED_EVAL``) and need numpy, scipy and
editdistance.

On a shared machine the CPU ratio is the steadier figure; both tools run in
the same session, one after the other, so they see the same load.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_eval_vs_released.py [--images 4000] [--objects 5]
     [--seed 2026] [--repeat 3] [--case DIR]   (--case keeps the generated case in DIR and reuses it when it is there)
     [--baseline-src DIR]   (also times another tree's sources, e.g. ``git archive COMMIT src | tar -x -C DIR/..``)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from unograsp.testing import messy, released


def _timed(cmd: list[str], src: str | None = None) -> tuple[float, float, str]:
    """Wall and CPU seconds of one child process, and its stdout; ``src``: the unograsp sources it runs."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    if src:
        env["PYTHONPATH"] = src
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--images", type=int, default=4_000)
    ap.add_argument("--objects", type=int, default=5, help="objects per image, each queried once (default 5)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each tool; the best is kept (default 3)")
    ap.add_argument("--case", default=None, help="folder for the case: made there if absent, else reused")
    ap.add_argument("--settings", default="som,nlp", help="comma-separated: som, nlp (default both)")
    ap.add_argument("--baseline-src", default=None, metavar="DIR",
                    help="also time `unograsp eval --protocol official` from the sources in DIR (a 'src' folder of "
                         "another tree, e.g. from git archive), in the same alternation: before/after in one run")
    args = ap.parse_args()
    if released.why_not_runnable():
        raise SystemExit(released.why_not_runnable())
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.case) if args.case else Path(tmp) / "case"
        folder = released.find_scripts(Path(tmp) / "released")
        if folder is None:
            raise SystemExit("the released evaluators were not found (set UNOGRASP_RELEASED_EVAL to their folder)")
        gt = root / "GT.json"
        if not gt.is_file():
            root.mkdir(parents=True, exist_ok=True)
            t = time.perf_counter()
            case = messy.make_case(args.seed, args.images, n_obj=args.objects, size=(640, 480), dtype="uint8")
            case.write(root)
            print(f"case: {len(case.gt)} GT queries, {len(case.som)} predictions a setting, {args.images} 640x480 "
                  f"maps ({len(case.missing_maps)} left out), written in {time.perf_counter() - t:.0f} s")
            del case
        print(f"case: {root}; load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
              f"on {os.cpu_count()} CPUs")
        ours_cmd = [sys.executable, "-m", "unograsp.cli", "eval", "--gt", str(gt)]
        for setting in args.settings.split(","):
            pred = root / f"{setting}.jsonl"
            tools = {"released": released.command(folder, setting, pred, gt, root / "annotations")}
            for protocol in ("official", "both"):
                tools[f"unograsp {protocol}"] = ours_cmd + [
                    "--pred", str(pred), "--setting", setting, "--masks", str(root / "annotations"),
                    "--protocol", protocol, "--json", str(root / f"{setting}_{protocol}.json")]
            if args.baseline_src:
                tools["baseline official"] = tools["unograsp official"][:-1] + [str(root / f"{setting}_baseline.json")]
            best = {name: [float("inf")] * 2 for name in tools}
            printed: dict[str, str] = {}
            for _ in range(args.repeat):
                for name, cmd in tools.items():  # alternating, so that all see the same load
                    wall, cpu, out = _timed(cmd, args.baseline_src if name == "baseline official" else None)
                    best[name] = [min(best[name][0], wall), min(best[name][1], cpu)]
                    if name == "released":
                        figures = released.released_figures(out)
                    printed[name] = out
            rw, rc = best["released"]
            print(f"[{setting}] released: wall {rw:6.2f} s, CPU {rc:6.2f} s")
            for protocol in ("official", "both", "baseline"):
                if protocol == "baseline" and not args.baseline_src:
                    continue
                ow, oc = best["baseline official" if protocol == "baseline" else f"unograsp {protocol}"]
                mine = released.our_figures(json.loads((root / f"{setting}_{protocol}.json").read_text()))
                diff = released.differences(mine, figures)
                label = "baseline --protocol official" if protocol == "baseline" else f"--protocol {protocol:8s}"
                print(f"[{setting}] unograsp eval {label}: wall {ow:6.2f} s, CPU {oc:6.2f} s | "
                      f"ratio wall {rw / ow:5.1f}x, CPU {rc / oc:5.1f}x | official figures equal: "
                      f"{len(figures) - len(diff)}/{len(figures)}")
                for line in diff:
                    print("   differs:", line)
            if args.baseline_src:
                same = printed["baseline official"] == printed["unograsp official"]
                js = [json.loads((root / f"{setting}_{n}.json").read_text()) for n in ("official", "baseline")]
                print(f"[{setting}] --protocol official against the baseline: printed output identical: {same}, "
                      f"--json identical: {js[0] == js[1]}")
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
