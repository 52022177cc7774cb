"""Speed of `unograsp build`: the per-view core (graphs, names, queries, records) and the full build.

Usage (one core, as the target; the script pins its own threads to one):
    python benchmarks/bench_build.py --views 200 --objects 20
    python benchmarks/bench_build.py --scenes /tmp/shared200/scenes --views 200   # generated scenes instead

Views are drawn piles (unograsp.testing.drawn) at 640x480 with --objects
objects, or the views of generated scene folders (--scenes). The core rate is
measured on views already in memory, without image encoding; the full rate is
`build()` from native scene folders on disk to the finished benchmark folder,
PNG decoding and encoding included.
"""

from __future__ import annotations

import argparse
import os
import shutil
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
    t0, c0 = time.perf_counter(), time.process_time()
    n_queries = n_paths = 0
    t_records = 0.0
    for k, v in enumerate(views):
        res = process_view(v, cfg)
        t1 = time.perf_counter()
        for q in res.queries:
            tmpl = records.template_index(0, v.scene_id, v.view_id, q.target)
            for style in STYLES:
                records.som_record(k, q, tmpl, res.graph.edges, style, True)
            records.som_record(k, q, tmpl, res.graph.edges, cfg.style, True, think=False)
            records.nlp_record(k, q, tmpl, res.graph.edges, res.names, True)
            records.nlp_record(k, q, tmpl, res.graph.edges, res.names, True, think=False)
            q.to_gt_row(k, v.scene_id, v.view_id)
            n_queries += 1
            n_paths += q.num_paths
        t_records += time.perf_counter() - t1
    t["all (graph, filters, names, queries, records, GT)"] = time.perf_counter() - t0
    # CPU seconds of this process: on a shared machine, close to what one quiet core would take.
    cpu = time.process_time() - c0
    t["  of which graph, filters, names, queries"] = t["all (graph, filters, names, queries, records, GT)"] - t_records
    t["  of which records and GT rows (9 texts a query)"] = t_records
    out = {name: len(views) / sec for name, sec in t.items()}
    out["all, by CPU time instead of wall time"] = len(views) / cpu
    out["queries per view"] = n_queries / len(views)
    out["paths per query"] = n_paths / max(1, n_queries)
    return out


def _pin_one_core() -> None:
    """One thread for every library, before they are imported: the target is per core."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    import cv2

    cv2.setNumThreads(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=200, help="views for the core rate")
    ap.add_argument("--objects", type=int, default=20, help="objects per drawn view")
    ap.add_argument("--scenes", default=None, help="generated native scene folders to use instead of drawn views")
    ap.add_argument("--full-views", type=int, default=60, help="views for the full build with images")
    ap.add_argument("--max-paths", type=int, default=10_000)
    args = ap.parse_args()
    _pin_one_core()

    from unograsp.bench.build import BuildConfig, build
    from unograsp.scene import iter_scene_dirs, load_scene, save_scene
    from unograsp.testing.drawn import random_scene

    cfg = BuildConfig(scenes="", out="", images=False, max_paths=args.max_paths)
    with tempfile.TemporaryDirectory(prefix="build_bench_") as tmp:
        scene_root = Path(tmp) / "scenes"
        if args.scenes:
            dirs = iter_scene_dirs(args.scenes)
            views, n_full = [], 0
            for d in dirs:
                views.extend(load_scene(d).views)
                if len(views) >= args.views:
                    break
            views = views[: args.views]
            for d in dirs:  # whole scenes, until about --full-views views
                if n_full >= args.full_views:
                    break
                shutil.copytree(d, scene_root / d.name)
                n_full += len(load_scene(d, with_rgb=False).views)
            h, w = views[0].instance_map.shape
            per_view = sum(len(v.objects) for v in views) / len(views)
            what = f"{len(views)} generated views {w}x{h}, {per_view:.1f} objects"
        else:
            scenes = [random_scene(s, n_objects=args.objects, shape_hw=(480, 640)) for s in range(args.views)]
            views = [sc.views[0] for sc in scenes]
            for sc in scenes[: args.full_views]:
                save_scene(sc, scene_root / sc.scene_id)
            n_full = min(args.full_views, len(scenes))
            what = f"{len(views)} drawn views 640x480, {args.objects} objects"
        print(f"core, {what} on average, one process:")
        for name, rate in core_rate(views, cfg).items():
            unit = "" if name.startswith(("queries", "paths")) else " views/s"
            print(f"  {name:52s} {rate:8.1f}{unit}")
        for images in (False, True):
            out = Path(tmp) / f"bench_{images}"
            t0, c0 = time.perf_counter(), time.process_time()
            build(BuildConfig(scenes=str(scene_root), out=str(out), images=images, max_paths=args.max_paths))
            sec, cpu = time.perf_counter() - t0, time.process_time() - c0
            label = "with images (decode + SoM + PNG encode + write)" if images else "text only (--no-images)"
            print(f"full build from disk, {n_full} views, {label}: {n_full / sec:.1f} views/s "
                  f"({n_full / cpu:.1f} by CPU time)")


if __name__ == "__main__":
    main()
