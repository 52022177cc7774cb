"""The CPU reasoners under perception models, in memory: SR-F1 with 95 % intervals, and latency per fresh view.

Quality: each bench is seen through each perception in memory
(:class:`unograsp.unobench.perceived.PerceivedBench`; the one per-image step
:func:`unograsp.unobench.perceived.observe_image`, which
``bench_robustness.py degrade`` writes to disk too, so both scripts score the
same bytes). The SoM requests ``unograsp infer`` builds are answered in
process and the official protocol scores them. Each reasoner and perception
gets Balanced and Hard SR-F1 pooled over every ``--bench`` and on each bench
alone, with the interval of ``bench_robustness.bootstrap`` (images
resampled, their queries together, 1,000 seeded draws; an image is its bench
and its id).

Latency (``--latency N``): ``bench_learned.latency`` on the views of the
first bench under each perception: one reasoner built once, as a robot
builds it, then N images it never saw, each one query timed alone (wall
``perf_counter`` and CPU ``process_time``; the view was degraded beforehand,
which is the camera's work). Run it on one core::

    OMP_NUM_THREADS=1 taskset -c 0 .venv/bin/python benchmarks/bench_perception.py --bench B1 --bench B2 \\
        --perception ideal,stereo,structured_light,ragged,stereo+ragged --reasoner geometric \\
        --reasoner learned --reasoner learned=MODEL.json [--latency 60] [--json OUT]

Two models that cannot run in one process (e.g. of two feature sets, from two checkouts) are compared
on the same queries from their ``--json`` files: the paired difference of Balanced and Hard SR-F1 (B
minus A) per perception and reasoner, with a 95 % interval from one bootstrap over images applied to
both::

    python benchmarks/bench_perception.py compare A.json B.json [--reasoner-a learned --reasoner-b learned]

Bad input gives one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def make_reasoner(spec: str):
    """``geometric``, ``learned`` (the shipped model) or ``learned=MODEL.json``, built once."""
    from unograsp.reasoners.geometric import GeometricReasoner
    from unograsp.reasoners.learned import LearnedReasoner

    name, _, model = spec.partition("=")
    if name == "geometric" and not model:
        return GeometricReasoner(cache_size=8)
    if name == "learned":
        return LearnedReasoner(model=model, cache_size=8)
    raise ValueError(f"--reasoner {spec!r}: geometric, learned or learned=MODEL.json")


def per_query(bench, perception: str, spec: str, split: str) -> tuple[list[dict], list]:
    """The official protocol's per-query records of one reasoner on one bench seen through ``perception``."""
    from bench_geometric import requests_for
    from bench_learned import run_reasoner

    from unograsp.evaluation.evaluate import evaluate
    from unograsp.unobench.perceived import PerceivedBench

    seen = PerceivedBench(bench, perception, cache=1)
    reqs, records = requests_for(seen, split, "som")
    preds = run_reasoner(make_reasoner(spec), reqs, records)
    res = evaluate(bench.gt(split), preds, "som", "official", instance_map_loader=bench.instance_map,
                   segments=seen.segments)  # segment ids judged as object ids (unograsp eval's rule)
    return res["queries"], reqs


def paired_difference(a: list, b: list, draws: int = 1000, seed: int = 0) -> dict:
    """B minus A, Balanced and Hard SR-F1, on the queries both scored, resampling images (seeded).

    ``a`` and ``b`` are the ``queries`` of two ``--json`` rows ([bench, image, group, SR-F1] each). Only
    images both scored count, and in them only the groups with as many queries on both sides; one draw of
    images weights both, as :func:`bench_robustness.bootstrap` draws them.
    """
    import numpy as np

    from bench_robustness import group_figures, image_draws, image_group_sums, percentile_ci

    runs = [[{"image_id": (q[0], q[1]), "group": q[2], "SR-F1": q[3]} for q in rows] for rows in (a, b)]
    images = sorted({q["image_id"] for q in runs[0]} & {q["image_id"] for q in runs[1]})
    (sa, ca), (sb, cb) = (image_group_sums(r, images) for r in runs)
    same = ca == cb  # a cell where the two runs scored different queries is left out
    sa, sb, counts = sa * same, sb * same, ca * same

    def figures(w: np.ndarray) -> tuple[float, float]:
        (bal_a, hard_a), (bal_b, hard_b) = group_figures(w, sa, counts), group_figures(w, sb, counts)
        return bal_b - bal_a, hard_b - hard_a

    bal, hard = figures(np.ones(len(images)))
    got = [figures(w) for w in image_draws(len(images), draws, seed)]
    return {"balanced": bal, "balanced_ci": percentile_ci([g[0] for g in got]), "hard": hard,
            "hard_ci": percentile_ci([g[1] for g in got]), "n": int(counts.sum()), "images": len(images)}


def compare(argv: list[str]) -> int:
    """``compare A.json B.json``: paired differences of matching rows of two ``--json`` files."""
    import json

    p = argparse.ArgumentParser(prog="bench_perception.py compare", description="B minus A, paired over images")
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--reasoner-a", default=None, help="the row of A to compare (default: each reasoner of A)")
    p.add_argument("--reasoner-b", default=None, help="the row of B it is compared with (default: the same name)")
    args = p.parse_args(argv)
    try:
        runs = [json.loads(open(f, encoding="utf-8").read()) for f in (args.a, args.b)]
        if runs[0]["benches"] != runs[1]["benches"] or runs[0]["split"] != runs[1]["split"]:
            raise ValueError("the two files score different benches or splits")
        rows = [{(r["perception"], r["reasoner"]): r for r in run["rows"]} for run in runs]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"bench_perception: {exc}", file=sys.stderr)
        return 2
    print("| perception | A | B | Balanced B - A [95 %] | Hard B - A [95 %] | n |")
    print("|---|---|---|---|---|---|")
    for (perception, ra), row_a in rows[0].items():
        if args.reasoner_a and ra != args.reasoner_a:
            continue
        row_b = rows[1].get((perception, args.reasoner_b or ra))
        if row_b is None or "queries" not in row_a or "queries" not in row_b:
            continue
        d = paired_difference(row_a["queries"], row_b["queries"])
        print(f"| {perception} | {ra} | {row_b['reasoner']} | {100 * d['balanced']:+.1f} "
              f"[{100 * d['balanced_ci'][0]:+.1f}, {100 * d['balanced_ci'][1]:+.1f}] | {100 * d['hard']:+.1f} "
              f"[{100 * d['hard_ci'][0]:+.1f}, {100 * d['hard_ci'][1]:+.1f}] | {d['n']} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["compare"]:
        return compare(argv[1:])
    from bench_learned import latency
    from bench_robustness import _line, bootstrap, markdown

    from unograsp.errors import UsageError
    from unograsp.runs import write_json_atomic
    from unograsp.sim.perception import parse_perception
    from unograsp.unobench import UnoBench
    from unograsp.unobench.layout import UnoBenchError

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bench", action="append", required=True, help="built bench (repeat: queries are pooled)")
    p.add_argument("--split", default="test")
    p.add_argument("--perception", default="ideal,stereo,structured_light,ragged,stereo+ragged")
    p.add_argument("--reasoner", action="append", default=None,
                   help="geometric, learned (the shipped model) or learned=MODEL.json; repeat")
    p.add_argument("--latency", type=int, default=0, help="fresh views timed per reasoner and perception (0: none)")
    p.add_argument("--json", default=None, help="write every figure here")
    args = p.parse_args(argv)
    specs = args.reasoner or ["geometric", "learned"]
    try:
        perceptions = [parse_perception(x).name for x in args.perception.split(",")]
        benches = [UnoBench(b) for b in args.bench]
        for bench in benches:
            if args.split not in bench.splits:
                raise ValueError(f"--bench {bench.root}: no {args.split} split (it has {', '.join(bench.splits) or 'none'})")
        for spec in specs:
            make_reasoner(spec)
    except (ValueError, UsageError, UnoBenchError, OSError) as exc:
        print(f"bench_perception: {exc}", file=sys.stderr)
        return 2
    out: dict = {"benches": [str(b.root) for b in benches], "split": args.split, "rows": [], "each": []}
    for perception in perceptions:
        for spec in specs:
            t0 = time.process_time()
            pooled, first_reqs = [], None
            for k, bench in enumerate(benches):
                queries, reqs = per_query(bench, perception, spec, args.split)
                first_reqs = reqs if first_reqs is None else first_reqs
                if len(benches) > 1:
                    one = bootstrap(queries)
                    one.update(perception=perception, reasoner=spec, bench=str(bench.root))
                    out["each"].append(one)
                    print("  " + _line(one) + f"  {bench.root.name}", flush=True)
                pooled += [dict(q, image_id=(k, q["image_id"])) for q in queries]  # ids are per bench
            fig = bootstrap(pooled)
            fig.update(perception=perception, reasoner=spec)
            # Per query (bench, image, group, SR-F1): what `compare` pairs with another run.
            fig["queries"] = [[q["image_id"][0], q["image_id"][1], q["group"], q["SR-F1"]] for q in pooled]
            lat = ""
            if args.latency:
                fig["latency"] = t = latency(lambda: make_reasoner(spec), first_reqs, args.latency)
                lat = (f"  fresh median {t['median_ms']:.1f} ms wall, {t['cpu_median_ms']:.1f} ms CPU "
                       f"(p90 {t['p90_ms']:.1f} / {t['cpu_p90_ms']:.1f}, n {t['n_fresh']})")
            out["rows"].append(fig)
            print(_line(fig) + lat + f"  ({time.process_time() - t0:.0f} CPU s)", flush=True)
    print()
    print(markdown(out["rows"]))
    if args.latency:
        print()
        print("| perception | reasoner | fresh view median wall (p90) | median CPU (p90) | n |")
        print("|---|---|---|---|---|")
        for f in out["rows"]:
            t = f["latency"]
            print(f"| {f['perception']} | {f['reasoner']} | {t['median_ms']:.1f} ms ({t['p90_ms']:.1f}) | "
                  f"{t['cpu_median_ms']:.1f} ms ({t['cpu_p90_ms']:.1f}) | {t['n_fresh']} |")
    if args.json:
        write_json_atomic(args.json, out, sort_keys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
