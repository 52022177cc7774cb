"""Speed of `unograsp build`: the per-view core (graphs, names, queries, records) and the full build.

Usage (one core, as the target; the script pins its own threads to one):
    OMP_NUM_THREADS=1 taskset -c 0 python benchmarks/bench_build.py --views 100 --objects 20
    OMP_NUM_THREADS=1 taskset -c 0 python benchmarks/bench_build.py --scenes /tmp/buildspeed_scenes --views 100

Drawn piles (unograsp.testing.drawn, 640x480, --objects objects) are always
measured; with --scenes the views of generated native scene folders are
measured beside them. The core rate is taken on views already in memory,
without image encoding; the full rate is `build()` from native scene folders
on disk to the finished benchmark folder, PNG decoding and encoding included.
Every rate is given by CPU seconds of this process (close to one quiet core
on a shared machine) and by wall time, with the load average beside them.

--check compares every query of the per-view ViewQueries with target_query;
--save DIR keeps each full build (DIR/<set>_images, DIR/<set>_text) so that
two versions of the code can be compared file by file (`diff -r`).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path


class _Clock:
    """Wall and CPU seconds of one stage."""

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def core_rate(views, cfg) -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    """Views per second (by CPU, by wall) of each core stage, and the per-view counts."""
    from unograsp.builder import naming
    from unograsp.unobench.marks import label_points
    from unograsp.unobench import records
    from unograsp.builder.build import process_view
    from unograsp.obstruction import compute_graph
    from unograsp.traces import STYLES

    secs: dict[str, tuple[float, float]] = {}
    with _Clock() as c:
        for v in views:
            compute_graph(v, 0.0).filtered(cfg.min_edge_ratio)
    secs["graph"] = (c.cpu, c.wall)
    with _Clock() as c:
        for v in views:
            pts = label_points(v.instance_map, v.object_ids)
            naming.assign_names({i: (o.category, o.colour, o.shape) for i, o in v.objects.items()}, pts)
    secs["label points + names"] = (c.cpu, c.wall)
    n_queries = n_paths = 0
    stage = {"view": [0.0, 0.0], "records": [0.0, 0.0]}
    for k, v in enumerate(views):
        with _Clock() as c:
            res = process_view(v, cfg)
        stage["view"][0] += c.cpu
        stage["view"][1] += c.wall
        with _Clock() as c:
            # What assemble() writes per query: every SoM style, SoM answer-only, NLP both ways, GT.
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
        stage["records"][0] += c.cpu
        stage["records"][1] += c.wall
    secs["all (graph, filters, names, queries, records, GT)"] = (
        stage["view"][0] + stage["records"][0], stage["view"][1] + stage["records"][1])
    secs["  of which graph, filters, names, queries"] = tuple(stage["view"])
    secs["  of which records and GT rows (9 texts a query)"] = tuple(stage["records"])
    rates = {name: (len(views) / max(cpu, 1e-9), len(views) / max(wall, 1e-9)) for name, (cpu, wall) in secs.items()}
    counts = {"queries per view": n_queries / len(views), "paths per query": n_paths / max(1, n_queries)}
    return rates, counts


def check_queries(views, cfg) -> int:
    """Compare ViewQueries with target_query on every target of every view; returns the mismatches."""
    from unograsp.obstruction import compute_graph
    from unograsp.query import ViewQueries, target_query

    bad = 0
    for v in views:
        graph = compute_graph(v, 0.0).filtered(cfg.min_edge_ratio)
        adj = graph.obstructed_by_map()
        shared = ViewQueries(adj, cfg.max_paths)
        for t in graph.nodes:
            answers = []
            for one in (lambda: target_query(adj, t, cfg.max_paths), lambda: shared.query(t)):
                try:
                    answers.append(one())
                except ValueError as exc:
                    answers.append(str(exc))
            bad += answers[0] != answers[1]
    return bad


def _pin_one_core() -> None:
    """One thread for every library, before they are imported: the target is per core."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    import cv2

    cv2.setNumThreads(1)


def _drawn_set(args, scene_root: Path):
    from unograsp.scene import save_scene
    from unograsp.testing.drawn import random_scene

    scenes = [random_scene(s, n_objects=args.objects, shape_hw=(480, 640)) for s in range(args.views)]
    for sc in scenes[: args.full_views]:
        save_scene(sc, scene_root / sc.scene_id)
    views = [sc.views[0] for sc in scenes]
    return views, min(args.full_views, len(scenes)), f"{len(views)} drawn views 640x480, {args.objects} objects"


def _generated_set(args, scene_root: Path):
    from unograsp.errors import UsageError
    from unograsp.scene import iter_scene_dirs, load_scene

    dirs = iter_scene_dirs(args.scenes)
    if not dirs:
        raise UsageError(f"--scenes {args.scenes}: no complete native scene folders")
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
    return views, n_full, f"{len(views)} generated views {w}x{h}, {per_view:.1f} objects"


def run_set(name: str, make, args, tmp: Path) -> None:
    """Print the core and full-build rates of one set of views."""
    from unograsp.builder.build import BuildConfig, build

    cfg = BuildConfig(scenes="", out="", images=False, max_paths=args.max_paths)
    scene_root = tmp / name / "scenes"
    scene_root.mkdir(parents=True)
    views, n_full, what = make(args, scene_root)
    print(f"core, {what} on average, one process (views/s by CPU time, by wall time):")
    rates, counts = core_rate(views, cfg)
    for stage, (cpu, wall) in rates.items():
        print(f"  {stage:52s} {cpu:8.1f} {wall:8.1f}")
    for stage, value in counts.items():
        print(f"  {stage:52s} {value:8.1f}")
    if args.check:
        print(f"  ViewQueries vs target_query mismatches: {check_queries(views, cfg)}")
    for images in (False, True):
        out = (Path(args.save) if args.save else tmp / name) / f"{name}_{'images' if images else 'text'}"
        if args.save and out.exists():
            shutil.rmtree(out)
        with _Clock() as c:
            build(BuildConfig(scenes=str(scene_root), out=str(out), images=images, max_paths=args.max_paths))
        label = "with images (decode + SoM + PNG encode + write)" if images else "text only (--no-images)"
        print(f"full build from disk, {n_full} views, {label}: {n_full / c.cpu:.1f} views/s by CPU time "
              f"({n_full / c.wall:.1f} by wall time)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=200, help="views for the core rate (each set)")
    ap.add_argument("--objects", type=int, default=20, help="objects per drawn view")
    ap.add_argument("--scenes", default=None, help="generated native scene folders, measured beside the drawn piles")
    ap.add_argument("--full-views", type=int, default=60, help="views for the full builds")
    ap.add_argument("--max-paths", type=int, default=10_000)
    ap.add_argument("--check", action="store_true", help="compare ViewQueries with target_query on every view")
    ap.add_argument("--save", default=None, help="keep the full builds under this folder")
    args = ap.parse_args()
    _pin_one_core()
    sets = [("drawn", _drawn_set)] + ([("generated", _generated_set)] if args.scenes else [])
    with tempfile.TemporaryDirectory(prefix="build_bench_") as tmp:
        for name, make in sets:
            print(f"load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
            run_set(name, make, args, Path(tmp))
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
