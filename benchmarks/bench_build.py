"""Speed of `unograsp build`: the per-view core (graphs, names, queries, records) and the full build.

Usage (one core, as the target):
    OMP_NUM_THREADS=1 python benchmarks/bench_build.py --views 200 --objects 20

Views are drawn piles (unograsp.testing.drawn) at 640x480. The core rate is
measured on views already in memory, without image encoding; the full rate is
`build()` from native scene folders on disk to the finished benchmark folder,
PNG decoding and encoding included.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def core_rate(views, cfg) -> dict[str, float]:
    """Views per second of each core stage and of all of them together."""
    from unograsp.bench import naming, records
    from unograsp.bench.build import process_view
    from unograsp.obstruction import compute_graph
    from unograsp.traces import STYLES

    t = {}
    t0 = time.perf_counter()
    for v in views:
        compute_graph(v, 0.0).filtered(cfg.min_edge_ratio)
    t["graph"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for v in views:
        pts = naming.label_points(v.instance_map, v.object_ids)
        naming.assign_names({i: (o.category, o.colour, o.shape) for i, o in v.objects.items()}, pts)
    t["label points + names"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    n_queries = 0
    for k, v in enumerate(views):
        res = process_view(v, cfg)
        for q in res.queries:
            tmpl = records.template_index(0, v.scene_id, v.view_id, q.target)
            for style in STYLES:
                records.som_record(k, q, tmpl, res.graph.edges, style, True)
            records.som_record(k, q, tmpl, res.graph.edges, cfg.style, True, think=False)
            records.nlp_record(k, q, tmpl, res.graph.edges, res.names, True)
            records.nlp_record(k, q, tmpl, res.graph.edges, res.names, True, think=False)
            q.to_gt_row(k, v.scene_id, v.view_id)
            n_queries += 1
    t["all (graph, filters, names, queries, records, GT)"] = time.perf_counter() - t0
    out = {name: len(views) / sec for name, sec in t.items()}
    out["queries per view"] = n_queries / len(views)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=200)
    ap.add_argument("--objects", type=int, default=20)
    ap.add_argument("--full-views", type=int, default=60, help="views for the full build with images")
    ap.add_argument("--max-paths", type=int, default=10_000)
    args = ap.parse_args()

    from unograsp.bench.build import BuildConfig, build
    from unograsp.scene import save_scene
    from unograsp.testing.drawn import random_scene

    scenes = [random_scene(s, n_objects=args.objects, shape_hw=(480, 640)) for s in range(args.views)]
    views = [sc.views[0] for sc in scenes]
    cfg = BuildConfig(scenes="", out="", images=False, max_paths=args.max_paths)
    print(f"core, {len(views)} views 640x480, {args.objects} objects, one process:")
    for name, rate in core_rate(views, cfg).items():
        print(f"  {name:52s} {rate:8.1f}" + ("" if name == "queries per view" else " views/s"))
    with tempfile.TemporaryDirectory() as tmp:
        for sc in scenes[: args.full_views]:
            save_scene(sc, Path(tmp) / "scenes" / sc.scene_id)
        for images in (False, True):
            out = Path(tmp) / f"bench_{images}"
            t0 = time.perf_counter()
            build(BuildConfig(scenes=str(Path(tmp) / "scenes"), out=str(out), images=images,
                              max_paths=args.max_paths))
            sec = time.perf_counter() - t0
            what = "with images (decode + SoM + PNG encode + write)" if images else "text only (--no-images)"
            print(f"full build from disk, {args.full_views} views, {what}: {args.full_views / sec:.1f} views/s")


if __name__ == "__main__":
    main()
