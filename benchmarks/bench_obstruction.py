"""Speed of the obstruction graph: ms per 640x480 view with 20 objects, on one core.

Run:  OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_obstruction.py [--seeds 8] [--repeats 30]

Views are drawn random piles (unograsp.testing.drawn.random_scene), which
are dense: most of the 190 object pairs have overlapping boxes. Reported
per mode: the median over views of each view's median time over repeats,
and the worst view's median, both as wall time and as this process's CPU
time (less inflated when other jobs share the cores). The target is
<= 10 ms with per-object depth.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from unograsp.obstruction import compute_graph  # noqa: E402
from unograsp.testing.drawn import random_scene  # noqa: E402


def overlapping_pairs(view) -> int:
    boxes = [o.bbox for o in view.objects.values() if o.bbox]
    return sum(1 for i, a in enumerate(boxes) for b in boxes[i + 1:]
               if min(a[2], b[2]) > max(a[0], b[0]) and min(a[3], b[3]) > max(a[1], b[1]))


def time_view(view, use_depth: bool, repeats: int) -> tuple[float, float, int]:
    """Median wall and CPU milliseconds of compute_graph on one view, and its edge count."""
    compute_graph(view, use_object_depth=use_depth)  # warm caches and imports
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        g = compute_graph(view, use_object_depth=use_depth)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall) * 1e3, statistics.median(cpu) * 1e3, len(g.edges)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--objects", type=int, default=20)
    args = ap.parse_args()
    cv2.setNumThreads(1)  # one core, as the target is stated
    views = [random_scene(s, n_objects=args.objects, shape_hw=(480, 640)).views[0] for s in range(args.seeds)]
    print(f"{args.seeds} views, 640x480, {args.objects} objects, {args.repeats} repeats; "
          f"overlapping box pairs per view: {[overlapping_pairs(v) for v in views]}")
    for use_depth in (True, False):
        per_view = [time_view(v, use_depth, args.repeats) for v in views]
        wall, cpu = [t for t, _, _ in per_view], [c for _, c, _ in per_view]
        label = "with per-object depth" if use_depth else "visible masks only   "
        print(f"{label}: wall median {statistics.median(wall):6.2f} ms/view (worst view {max(wall):6.2f}), "
              f"CPU median {statistics.median(cpu):6.2f} ms/view (worst view {max(cpu):6.2f}), "
              f"edges/view {np.mean([e for _, _, e in per_view]):.0f}")

if __name__ == "__main__":
    main()
