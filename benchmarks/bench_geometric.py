"""Quality and latency of the geometric reasoner on a built benchmark.

Quality: runs the reasoner over a split in both settings (in process, the
same requests `unograsp infer` builds) and prints official and strict
Balanced SR-F1 and Hard SR-F1 for SoM and NLP. Latency: per query on one
core, timing ``reason([request])`` with an empty image cache (the analysis
of the image included: what a robot pays for one fresh frame) and the
amortised cost when several queries share an image.

Tuning (``--tune``) grid-searches a few thresholds on the tuning split
(train by default) and prints the best setting by SoM Balanced SR-F1
(official); the defaults in ``GeometricParams`` come from such a run. The
split reported for quality must not be the one tuned on.

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_geometric.py --bench /tmp/shared200/bench --split test
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_geometric.py --bench B --tune --tune-split train
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


class _Memo:
    """A bench whose per-image arrays are read once (queries share images; tuning reruns them)."""

    def __init__(self, bench) -> None:
        self._bench, self._memo = bench, {}
        self.root = bench.root

    def __getattr__(self, name):
        fn = getattr(self._bench, name)
        if name not in ("depth", "instance_map", "names", "camera", "image"):
            return fn

        def memo(image_id, *a, **k):
            key = (name, image_id, a, tuple(sorted(k.items())))
            if key not in self._memo:
                self._memo[key] = fn(image_id, *a, **k)
            return self._memo[key]
        return memo


_REQUESTS: dict = {}


def requests_for(bench, split: str, setting: str, limit: int | None = None):
    """The requests `unograsp infer` would build for the geometric reasoner (kept for reuse)."""
    from unograsp.infer import build_request
    from unograsp.reasoners.geometric import GeometricReasoner

    key = (id(bench), split, setting, limit)
    if key not in _REQUESTS:
        memo = _Memo(bench)
        records = bench.records(split, setting)[:limit]
        # The bench is kept with its requests: while it lives no other object can take its id() (a
        # freed PerceivedBench of another perception would otherwise hit this entry).
        _REQUESTS[key] = ([build_request(memo, r, setting, GeometricReasoner.inputs) for r in records], records, bench)
    return _REQUESTS[key][:2]


def quality(bench, split: str, params: dict, limit: int | None = None, settings=("som", "nlp")) -> dict:
    """{(setting, protocol): evaluate() result} of the geometric reasoner on a split."""
    from unograsp.evaluation.evaluate import evaluate
    from unograsp.reasoners.failures import FailedOutput
    from unograsp.reasoners.geometric import GeometricReasoner

    gt = bench.gt(split)
    out = {}
    for setting in settings:
        reasoner = GeometricReasoner(cache_size=8, **params)
        reqs, records = requests_for(bench, split, setting, limit)
        preds = []
        for i, (req, rec) in enumerate(zip(reqs, records)):
            text = reasoner.reason([req])[0]
            preds.append({"index": i, "image_id": rec["image_id"], "query_object": rec["query_object"],
                          "model_output": "" if isinstance(text, FailedOutput) else str(text)})
        for proto in ("official", "strict"):
            out[(setting, proto)] = evaluate(gt, preds, setting, proto, instance_map_loader=bench.instance_map)
    return out


def latency(bench, split: str, params: dict, n: int) -> dict:
    """Per-query seconds: fresh (empty cache, one query per image) and amortised (all queries of the split)."""
    import cv2

    from unograsp.reasoners.geometric import GeometricReasoner

    cv2.setNumThreads(1)
    reqs, _ = requests_for(bench, split, "som")
    sizes = {r.instance_map.shape for r in reqs}
    by_image = {}
    for r in reqs:
        by_image.setdefault(r.image_id, r)
    fresh = []
    for req in list(by_image.values())[:n]:
        reasoner = GeometricReasoner(**params)
        t0 = time.perf_counter()
        reasoner.reason([req])
        fresh.append(time.perf_counter() - t0)
    reasoner = GeometricReasoner(**params)
    t0 = time.perf_counter()
    for req in reqs:
        reasoner.reason([req])
    amortised = (time.perf_counter() - t0) / max(len(reqs), 1)
    return {"sizes": sorted(sizes), "n_fresh": len(fresh), "median_ms": 1e3 * statistics.median(fresh),
            "p90_ms": 1e3 * sorted(fresh)[int(0.9 * (len(fresh) - 1))], "mean_ms": 1e3 * statistics.mean(fresh),
            "amortised_ms": 1e3 * amortised, "queries": len(reqs)}


def _print_quality(res: dict, title: str) -> None:
    print(f"\n{title}")
    print(f"{'setting':<8}{'protocol':<10}{'Balanced SR-F1':>16}{'Hard SR-F1':>12}{'No-Occ':>8}{'Easy':>8}"
          f"{'Medium':>8}  n (No-Occ/Easy/Medium/Hard)")
    for (setting, proto), r in sorted(res.items()):
        g = r["groups"]
        ns = "/".join(str(g[k]["n"]) for k in ("No-Occ", "Easy", "Medium", "Hard"))
        print(f"{setting:<8}{proto:<10}{100 * r['balanced_sr_f1']:>16.1f}{100 * (g['Hard']['SR-F1'] or 0):>12.1f}"
              f"{100 * (g['No-Occ']['SR-F1'] or 0):>8.1f}{100 * (g['Easy']['SR-F1'] or 0):>8.1f}"
              f"{100 * (g['Medium']['SR-F1'] or 0):>8.1f}  {ns}")


GRID = {  # the thresholds worth searching; the rest stay at their defaults
    "min_ratio": [0.007, 0.01, 0.013],
    "min_hull_pixels": [3, 5, 8],
    "min_consistency": [0.5, 0.6],
}


def tune(bench, split: str, limit: int | None) -> None:
    best = None
    keys = list(GRID)
    for values in itertools.product(*(GRID[k] for k in keys)):
        params = dict(zip(keys, values))
        res = quality(bench, split, params, limit, settings=("som",))
        score = res[("som", "official")]["balanced_sr_f1"]
        print(f"{params}  SoM Balanced SR-F1 {100 * score:.1f}", flush=True)
        if best is None or score > best[0]:
            best = (score, params)
    print(f"\nbest on {split}: {best[1]}  SoM Balanced SR-F1 {100 * best[0]:.1f}")


def main(argv: list[str] | None = None) -> int:
    from unograsp.unobench import UnoBench

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bench", required=True)
    p.add_argument("--split", default="test", help="split reported (default test)")
    p.add_argument("--limit", type=int, help="first N queries per setting only")
    p.add_argument("--latency-images", type=int, default=50, help="images timed one by one (default 50)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="GeometricParams override")
    p.add_argument("--tune", action="store_true", help="grid-search thresholds on --tune-split instead")
    p.add_argument("--tune-split", default="train")
    args = p.parse_args(argv)
    bench = UnoBench(args.bench)
    params = {k: float(v) if "." in v else int(v) for k, v in (s.split("=", 1) for s in args.set)}
    if args.tune:
        tune(bench, args.tune_split, args.limit)
        return 0
    n_scenes = len({bench.mapping[r["image_id"]][0] for r in bench.gt(args.split)})
    t0 = time.perf_counter()
    res = quality(bench, args.split, params, args.limit)
    _print_quality(res, f"geometric on {args.bench} split {args.split}: {n_scenes} scenes, "
                        f"{len(bench.gt(args.split))} queries ({time.perf_counter() - t0:.1f} s)")
    lat = latency(bench, args.split, params, args.latency_images)
    print(f"\nlatency per query, one core, image sizes {lat['sizes']} (HxW):")
    print(f"  fresh image (analysis included), {lat['n_fresh']} images: median {lat['median_ms']:.1f} ms, "
          f"p90 {lat['p90_ms']:.1f} ms, mean {lat['mean_ms']:.1f} ms")
    print(f"  amortised over the split's {lat['queries']} queries (image analysis cached): "
          f"{lat['amortised_ms']:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
