"""The CPU reasoners under perception models: Balanced and Hard SR-F1 with 95 % bootstrap intervals over queries.

Each bench's depth and instance maps are degraded offline
(:class:`unograsp.unobench.perceived.PerceivedBench`, the labels stay the
bench's), the SoM requests `unograsp infer` builds are answered in process,
and the official protocol scores them. Queries of all ``--bench`` folders are
pooled (and, with more than one, each bench is shown too); the interval resamples queries (1,000 draws,
seeded). Latency: per
fresh view (new reasoner, one query), one core, on views degraded beforehand
(the camera's work is not the reasoner's).

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_perception.py --bench B1 --bench B2 \\
        --perception ideal,stereo,structured_light,ragged,stereo+ragged --reasoner geometric \\
        --reasoner learned --reasoner learned=MODEL.json [--latency 60] [--json OUT]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

GROUPS = ("No-Occ", "Easy", "Medium", "Hard")


def bootstrap(queries: list[dict], draws: int = 1000, seed: int = 0) -> dict:
    """Balanced and Hard SR-F1 of per-query records, with 95 % percentile intervals over resampled queries."""
    import numpy as np

    g = np.array([q["group"] for q in queries])
    f = np.array([q["SR-F1"] for q in queries], float)

    def stat(idx):
        per = [f[idx][g[idx] == k].mean() if (g[idx] == k).any() else 0.0 for k in GROUPS]
        return float(np.mean(per)), per[3]

    point = stat(np.arange(len(f)))
    rng = np.random.default_rng(seed)
    boots = np.array([stat(rng.integers(0, len(f), len(f))) for _ in range(draws)])
    lo, hi = np.percentile(boots, [2.5, 97.5], axis=0)
    return {"balanced": point[0], "balanced_ci": [float(lo[0]), float(hi[0])], "hard": point[1],
            "hard_ci": [float(lo[1]), float(hi[1])], "n": int(len(f)), "n_hard": int((g == "Hard").sum())}


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_geometric import requests_for
    from bench_learned import latency, run_reasoner

    from unograsp.evaluation.evaluate import evaluate
    from unograsp.reasoners.geometric import GeometricReasoner
    from unograsp.reasoners.learned import LearnedReasoner
    from unograsp.runs import write_json_atomic
    from unograsp.unobench import UnoBench
    from unograsp.unobench.perceived import PerceivedBench

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bench", action="append", required=True, help="built bench (repeat: queries are pooled)")
    p.add_argument("--split", default="test")
    p.add_argument("--perception", default="ideal,stereo,structured_light,ragged,stereo+ragged")
    p.add_argument("--reasoner", action="append", default=None,
                   help="geometric, learned (the shipped model) or learned=MODEL.json; repeat")
    p.add_argument("--latency", type=int, default=0, help="fresh views timed per reasoner and perception (0: none)")
    p.add_argument("--json", default=None, help="write every figure here")
    args = p.parse_args(argv)
    benches = [UnoBench(b) for b in args.bench]
    out: dict = {"benches": [str(b.root) for b in benches], "split": args.split, "figures": {}}
    for perception in args.perception.split(","):
        for spec in args.reasoner or ["geometric", "learned"]:
            name, _, model = spec.partition("=")

            def make(name=name, model=model):
                if name == "geometric":
                    return GeometricReasoner(cache_size=8)
                return LearnedReasoner(model=model, cache_size=8)

            t0 = time.perf_counter()
            queries, reqs_all, per_bench = [], [], {}
            for bench in benches:
                seen = PerceivedBench(bench, perception, cache=1)
                reqs, records = requests_for(seen, args.split, "som")
                preds = run_reasoner(make(), reqs, records)
                res = evaluate(bench.gt(args.split), preds, "som", "official", instance_map_loader=bench.instance_map,
                               segments=seen.segments)  # segment ids judged as object ids (unograsp eval's rule)
                queries += res["queries"]
                reqs_all += reqs
                if len(benches) > 1:
                    per_bench[str(bench.root)] = bootstrap(res["queries"])
            fig = bootstrap(queries)
            if per_bench:
                fig["per_bench"] = per_bench
            if args.latency:
                fig["latency"] = latency(make, reqs_all, args.latency)
            out["figures"][f"{perception}|{spec}"] = fig
            lat = (f"  fresh median {fig['latency']['median_ms']:.1f} ms (CPU {fig['latency']['cpu_median_ms']:.1f} ms)"
                   if args.latency else "")
            print(f"{perception:<18}{spec:<34} Balanced {100 * fig['balanced']:.1f} "
                  f"[{100 * fig['balanced_ci'][0]:.1f}, {100 * fig['balanced_ci'][1]:.1f}]  Hard {100 * fig['hard']:.1f} "
                  f"[{100 * fig['hard_ci'][0]:.1f}, {100 * fig['hard_ci'][1]:.1f}]  n {fig['n']} (Hard {fig['n_hard']})"
                  f"{lat}  ({time.perf_counter() - t0:.0f} s)", flush=True)
            for root, f in fig.get("per_bench", {}).items():
                print(f"    {root}: Balanced {100 * f['balanced']:.1f} [{100 * f['balanced_ci'][0]:.1f}, "
                      f"{100 * f['balanced_ci'][1]:.1f}]  Hard {100 * f['hard']:.1f} [{100 * f['hard_ci'][0]:.1f}, "
                      f"{100 * f['hard_ci'][1]:.1f}]  n {f['n']} (Hard {f['n_hard']})", flush=True)
    if args.json:
        write_json_atomic(args.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
