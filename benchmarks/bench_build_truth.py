"""Cost of `unograsp build --truth extraction` against the default image truth, per scene.

Usage (robot-ready scenes, e.g. `unograsp generate --robot-ready --scenes 10 --seed 8080 --out S`):
    nice -n 10 python benchmarks/bench_build_truth.py --scenes S [--workers 1] [--repeat 1]

Each repeat builds the scenes twice, back to back, into fresh folders: under
the image truth, then under the extraction truth (the same command line
otherwise). A build runs in a child process (`python -m unograsp.cli build`)
so the figures include the interpreter, the imports and MuJoCo; each is
given as CPU seconds of that child and its workers (user + system, from
`os.wait4`), which a shared machine does not inflate the way it does wall
time, and by wall time with the load average beside it. The extraction
build also reports the number of probes (one MuJoCo lift each).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _build(scenes: Path, out: Path, truth: str, workers: int) -> dict:
    """One build in a child process: its CPU seconds (children included), wall seconds and summary."""
    cmd = [sys.executable, "-m", "unograsp.cli", "build", "--scenes", str(scenes), "--out", str(out),
           "--truth", truth, "--workers", str(workers), "--quiet"]
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"build --truth {truth} failed: {err.strip().splitlines()[-1] if err.strip() else status}")
    summary = json.loads((out / "build_config.json").read_text())["summary"]
    return {"cpu_s": usage.ru_utime + usage.ru_stime, "wall_s": wall, "summary": summary}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", required=True, type=Path, help="folder of robot-ready scenes")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    n = sum(1 for d in args.scenes.iterdir() if (d / "DONE").is_file())
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-build-truth-") as tmp:
        for r in range(args.repeat):
            for truth in ("image", "extraction"):
                res = _build(args.scenes, Path(tmp) / f"{truth}{r}", truth, args.workers)
                probes = res["summary"].get("truth_agreement", {}).get("probes")
                rows.append((truth, res))
                print(f"{truth:10s} {n} scenes: {res['cpu_s']:.2f} CPU-s ({res['cpu_s'] / n:.2f} per scene), "
                      f"wall {res['wall_s']:.1f} s, load {os.getloadavg()[0]:.1f}"
                      + ("" if probes is None else f", {probes} probes ({res['cpu_s'] / probes:.3f} CPU-s each, "
                                                   f"image build included)"), flush=True)
    img = [res["cpu_s"] for t, res in rows if t == "image"]
    ext = [res["cpu_s"] for t, res in rows if t == "extraction"]
    print(f"extraction - image: {(sum(ext) - sum(img)) / len(ext) / n:.2f} CPU-s per scene "
          f"(workers {args.workers}, {args.repeat} repeat(s))")


if __name__ == "__main__":
    main()
