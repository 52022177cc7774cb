"""Quality, calibration and latency of the learned reasoner beside the geometric one, on a built benchmark.

Quality: both reasoners over a split in both settings (the requests `unograsp
infer` builds, in process), official and strict Balanced SR-F1 and Hard
SR-F1. Calibration: ECE, NLL and Brier of the answer confidences and edge
probabilities, and the coverage/accuracy curve
(:mod:`unograsp.evaluation.confidence`, what `unograsp eval` prints).
Latency: per fresh 640x480 view on one core, wall and CPU time, of a reasoner
built once (what a robot pays per new frame; the method is in
:func:`latency`'s docstring), and amortised over the queries of those views.

Usage::

    OMP_NUM_THREADS=1 taskset -c 0 .venv/bin/python benchmarks/bench_learned.py --bench TEST_BENCH --split test \\
        [--model MODEL.json] [--latency 100] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def run_reasoner(reasoner, reqs, records) -> list[dict]:
    """Prediction records as `unograsp infer` writes them (with confidences where the reasoner gives them)."""
    from unograsp.reasoners.failures import FailedOutput

    preds = []
    for i, (req, rec) in enumerate(zip(reqs, records)):
        out = reasoner.reason([req])[0]
        p = {"index": i, "image_id": rec["image_id"], "query_object": rec["query_object"],
             "model_output": "" if isinstance(out, FailedOutput) else str(out)}
        if hasattr(out, "fields"):
            p.update(out.fields())
        preds.append(p)
    return preds


def latency(make, reqs, n: int, warm: int = 2) -> dict:
    """Milliseconds per fresh view, wall and CPU, of one reasoner built once, as a robot builds it.

    Method: the requests are grouped by image, in order. One reasoner is made
    (its model loaded) before any timing. The first ``warm`` images are
    answered untimed (one-off costs of a first call: lazy imports, the
    allocator's first pages). Then each of the next ``n`` images has its first
    query timed alone: a new 640x480 depth and instance map the reasoner has
    never seen, so its analysis is computed (the view cache is keyed by
    content, and no two images share it), and the answer is formatted. Wall
    time is ``time.perf_counter``; CPU time is ``time.process_time`` (the
    figure to read on a loaded machine; ``OMP_NUM_THREADS=1`` and one OpenCV
    thread keep it one core's). The requests carry arrays already in memory,
    as a camera hands them over: reading files and degrading the view (the
    camera's work) are outside the timing. Amortised: the same reasoner on
    every query of the timed images, views analysed once, per query.

    Args:
        make: builds the reasoner (called once).
        reqs: requests, e.g. :func:`bench_geometric.requests_for`'s.
        n: images timed.
        warm: images answered untimed first.

    Returns:
        {"n_fresh", "median_ms", "p90_ms", "cpu_median_ms", "cpu_p90_ms", "amortised_ms", "sizes"}.
    """
    import cv2

    cv2.setNumThreads(1)
    by_image: dict = {}
    for r in reqs:
        by_image.setdefault(r.image_id, []).append(r)
    groups = list(by_image.values())
    reasoner = make()
    for group in groups[:warm]:
        reasoner.reason(group[:1])
    timed = groups[warm:warm + n]
    wall, cpu = [], []
    for group in timed:
        w0, c0 = time.perf_counter(), time.process_time()
        reasoner.reason(group[:1])
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    rest = [r for group in timed for r in group]
    reasoner = make()
    t0 = time.perf_counter()
    for req in rest:
        reasoner.reason([req])
    amortised = (time.perf_counter() - t0) / max(len(rest), 1)

    def p90(xs):
        return 1e3 * sorted(xs)[int(0.9 * (len(xs) - 1))] if xs else float("nan")

    return {"n_fresh": len(wall), "median_ms": 1e3 * statistics.median(wall) if wall else float("nan"),
            "p90_ms": p90(wall), "cpu_median_ms": 1e3 * statistics.median(cpu) if cpu else float("nan"),
            "cpu_p90_ms": p90(cpu), "amortised_ms": 1e3 * amortised,
            "sizes": sorted({r.instance_map.shape for r in rest})}


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_geometric import requests_for

    from unograsp.evaluation.confidence import confidence_report
    from unograsp.evaluation.evaluate import evaluate
    from unograsp.reasoners.geometric import GeometricReasoner
    from unograsp.reasoners.learned import LearnedReasoner
    from unograsp.unobench import UnoBench

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bench", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--model", default=None, help="learned model file (default: the shipped one)")
    p.add_argument("--latency", type=int, default=100, help="fresh images timed (0: no latency)")
    p.add_argument("--json", default=None, help="write every figure here")
    args = p.parse_args(argv)

    bench = UnoBench(args.bench)
    gt = bench.gt(args.split)
    makers = {"geometric": lambda: GeometricReasoner(cache_size=8),
              "learned": lambda: LearnedReasoner(model=args.model or "", cache_size=8)}
    out: dict = {"bench": str(bench.root), "split": args.split}
    for name, make in makers.items():
        out[name] = {}
        for setting in ("som", "nlp"):
            reqs, records = requests_for(bench, args.split, setting)
            preds = run_reasoner(make(), reqs, records)
            for proto in ("official", "strict"):
                res = evaluate(gt, preds, setting, proto, instance_map_loader=bench.instance_map,
                               per_query=proto == "official")
                g = res["groups"]
                fig = {"balanced_sr_f1": res["balanced_sr_f1"], "hard_sr_f1": g["Hard"]["SR-F1"],
                       "n": {k: g[k]["n"] for k in g}}
                if proto == "official":
                    fig["confidence"] = confidence_report(gt, preds, res["queries"])
                out[name][f"{setting}/{proto}"] = fig
                print(f"{name:<10}{setting:<5}{proto:<9} Balanced SR-F1 {100 * fig['balanced_sr_f1']:.1f}  "
                      f"Hard {100 * (fig['hard_sr_f1'] or 0):.1f}", flush=True)
                c = fig.get("confidence") or {}
                for what in ("answer", "edges"):
                    if what in c:
                        s = c[what]
                        print(f"    {what}: ECE {s['ece']:.4f} NLL {s['nll']:.4f} Brier {s['brier']:.4f} (n {s['n']})")
                if "answer" in c:
                    print("    coverage/accuracy: " + ", ".join(
                        f"{100 * k['coverage']:.0f}%:{100 * k['accuracy']:.1f}" for k in c["answer"]["curve"]))
        if args.latency:
            reqs, _ = requests_for(bench, args.split, "som")
            out[name]["latency"] = lat = latency(make, reqs, args.latency)
            print(f"    latency: median {lat['median_ms']:.1f} ms, p90 {lat['p90_ms']:.1f} ms wall; median "
                  f"{lat['cpu_median_ms']:.1f} ms, p90 {lat['cpu_p90_ms']:.1f} ms CPU (fresh, n {lat['n_fresh']}, "
                  f"{lat['sizes']}), amortised {lat['amortised_ms']:.2f} ms", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
