"""Scene generation speed and memory: scenes/hour, per-stage seconds, peak RSS per worker.

Usage (from the repository root):

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_generate.py --scenes 200 --workers 2              # the target: 640x480, 2 views, 5-25 objects, every installed source
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_generate.py --scenes 100 --workers 2 --size 1280x720
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_generate.py --scenes 200 --workers 2 --assets primitives,pybullet   # untextured
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_generate.py --scenes 100 --workers 2 --sensor stereo --segmenter realistic

Writing the scenes (PNG + npz) is included; output goes to a temporary folder
(deleted afterwards) unless --out is given. Prints the configuration, the
throughput (wall clock including worker start-up, and the steady state from
the workers' busy time), failures and retries, the peak resident memory of
any worker, and the seconds per scene of each stage.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from collections import defaultdict

os.environ.setdefault("OMP_NUM_THREADS", "1")

from unograsp.sim.assets import parse_sources  # noqa: E402
from unograsp.sources.synthetic.runner import parse_range, parse_size, parse_views  # noqa: E402
from unograsp.sources.synthetic.executor import run_local, run_ray  # noqa: E402
from unograsp.sim.gl import check_gl  # noqa: E402
from unograsp.sim.household import household_models  # noqa: E402
from unograsp.sources.synthetic.plan import GenConfig  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenes", type=int, default=20)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--size", default="640x480")
    p.add_argument("--objects", default="5-25")
    p.add_argument("--views", default="top,tilt")
    p.add_argument("--assets", default=None)
    p.add_argument("--no-shadows", action="store_true")
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--out", default=None)
    p.add_argument("--sensor", default="ideal", help="sensor model whose observation each view also stores")
    p.add_argument("--segmenter", default="ideal", help="segmenter model whose map each view also stores")
    a = p.parse_args(argv)
    w, h = parse_size(a.size)
    cfg = GenConfig(seed=a.seed, objects=parse_range(a.objects), views=parse_views(a.views), width=w, height=h,
                    sources=tuple(parse_sources(a.assets)), shadows=not a.no_shadows, sensor=a.sensor,
                    segmenter=a.segmenter)
    check_gl()
    if "household" in cfg.sources:
        household_models()  # the one-time preparation is not part of the steady state
    out = a.out or tempfile.mkdtemp(prefix="bench-generate-")
    rows = []
    t0 = time.perf_counter()
    try:
        if a.backend == "ray":
            run_ray(cfg, range(a.scenes), out, a.workers, None, rows.append)
        else:
            run_local(cfg, range(a.scenes), out, a.workers, rows.append)
    finally:
        if a.out is None:
            shutil.rmtree(out, ignore_errors=True)
    wall = time.perf_counter() - t0
    ok = [r for r in rows if r["ok"]]
    busy = [r.get("seconds", 0.0) + r.get("timings", {}).get("save", 0.0) for r in ok]
    steady = 3600 * a.workers / (sum(busy) / len(busy)) if busy and sum(busy) > 0 else 0.0
    stages = defaultdict(float)
    for r in ok:
        for k, v in r.get("timings", {}).items():
            stages[k] += v / max(1, len(ok))
    rss = max((r.get("peak_rss_mb", 0.0) for r in rows), default=0.0)
    objs = sum(r["objects"] for r in ok) / max(1, len(ok))
    load = os.getloadavg()
    print(f"config: {a.size}, views {','.join(cfg.views)}, objects {a.objects} (mean {objs:.1f}), "
          f"assets {','.join(cfg.sources)}, shadows {cfg.shadows}, workers {a.workers} ({a.backend}), "
          f"perception {a.sensor}+{a.segmenter}")
    print(f"scenes {len(ok)}/{a.scenes}, failures {len(rows) - len(ok)}, "
          f"retries {sum(max(0, r['attempts'] - 1) for r in rows)}, wall {wall:.1f} s (incl. worker start-up), "
          f"{3600 * len(ok) / wall:.0f} scenes/hour, steady state {steady:.0f} scenes/hour "
          f"(busy {sum(busy) / max(1, len(busy)):.2f} s/scene/worker), "
          f"peak RSS per worker {rss:.0f} MB, load average {load[0]:.1f} on {os.cpu_count()} CPUs")
    print("stage seconds/scene: " + ", ".join(f"{k} {v:.3f}" for k, v in sorted(stages.items(), key=lambda kv: -kv[1])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
