"""How the CPU reasoners hold up when the camera and the segmenter are not perfect.

Two commands:

``degrade`` copies a built benchmark and adds what a sensor and a segmenter
model observe of each image (observed_depth/, observed_annotations/,
meta_data/perception.json; :mod:`unograsp.unobench.perceive`). Labels, GT
and records are copied unchanged; ``unograsp infer`` on the copy feeds the
reasoners the observation. Use it to train or test on degraded copies::

    .venv/bin/python benchmarks/bench_robustness.py degrade --bench BENCH --out COPY --perception stereo+ragged

``table`` runs each reasoner on each perception's copy of one benchmark (SoM,
official protocol) and prints Balanced and Hard SR-F1 with 95 % bootstrap
intervals (images resampled with replacement, 1,000 draws, seeded) and the
number of queries; copies and predictions are kept under ``--work`` and
reused when their identity matches (infer's own resume checks)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_robustness.py table --bench BENCH --work DIR \\
        [--split test] [--perceptions ideal,stereo,structured_light,ragged,stereo+ragged] \\
        [--reasoners geometric,learned] [--json OUT] [--robot-suite SUITE.json]

With ``--robot-suite`` each perception also runs ``unograsp robot run``
(paper mode, lift executor, image truth, both reasoners in one run, the
robot degrading every frame with ``--sensor``/``--segmenter``) and reports
each reasoner's success: the mean over levels (the paper's Average) and the
plain share of episodes.

Bad input gives one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

DEFAULT_PERCEPTIONS = "ideal,stereo,structured_light,ragged,stereo+ragged"
GROUPS = ("No-Occ", "Easy", "Medium", "Hard")


def image_group_sums(per_query: list[dict], images: list) -> tuple:
    """Per image (in the order of ``images``) and group: the sum of SR-F1 and the count of its queries."""
    import numpy as np

    index = {iid: k for k, iid in enumerate(images)}
    g_of = {g: k for k, g in enumerate(GROUPS)}
    sums = np.zeros((len(images), 4))
    counts = np.zeros((len(images), 4))
    for q in per_query:
        if q["group"] in g_of and q["image_id"] in index:
            sums[index[q["image_id"]], g_of[q["group"]]] += q["SR-F1"]
            counts[index[q["image_id"]], g_of[q["group"]]] += 1
    return sums, counts


def group_figures(weights, sums, counts) -> tuple[float, float]:
    """Balanced and Hard SR-F1 of images weighted by ``weights`` (an empty group counts 0; Hard NaN)."""
    import numpy as np

    s, c = weights @ sums, weights @ counts
    means = np.divide(s, c, out=np.zeros(4), where=c > 0)
    return float(means.mean()), float(means[3]) if c[3] > 0 else float("nan")


def image_draws(n_images: int, draws: int, seed: int):
    """The weights of ``draws`` bootstrap resamples of ``n_images`` images (how often each is drawn), seeded."""
    import numpy as np

    rng = np.random.default_rng(seed)
    for _ in range(draws):
        yield np.bincount(rng.integers(0, n_images, n_images), minlength=n_images).astype(float)


def percentile_ci(xs) -> list[float]:
    """The 95 % percentile interval of bootstrap draws (NaN draws left out)."""
    import numpy as np

    return [float(np.nanpercentile(xs, 2.5)), float(np.nanpercentile(xs, 97.5))]


def bootstrap(per_query: list[dict], draws: int = 1000, seed: int = 0) -> dict:
    """Balanced and Hard SR-F1 with 95 % percentile intervals, resampling images (their queries stay together).

    Balanced SR-F1 is the mean over the four groups (an empty group counts 0, as
    in the official tool), so every draw recomputes the group means.
    """
    import numpy as np

    images = sorted({q["image_id"] for q in per_query})
    sums, counts = image_group_sums(per_query, images)
    balanced, hard = group_figures(np.ones(len(images)), sums, counts)
    got = [group_figures(w, sums, counts) for w in image_draws(len(images), draws, seed)]
    return {"balanced": balanced, "balanced_ci": percentile_ci([g[0] for g in got]), "hard": hard,
            "hard_ci": percentile_ci([g[1] for g in got]), "n": int(counts.sum()), "n_hard": int(counts[:, 3].sum()),
            "images": len(images)}


def _score(bench: Path, split: str, pred: Path) -> dict:
    from unograsp.evaluation.evaluate import evaluate
    from unograsp.evaluation.readers import load_gt, load_predictions
    from unograsp.unobench import layout

    gt = load_gt(str(bench / layout.gt_name(split)))
    loaded = load_predictions(str(pred))
    from unograsp.unobench.reader import UnoBench

    # Answers in a segmenter's ids are judged in object ids, as `unograsp eval` and the robot judge them.
    res = evaluate(gt, loaded.records, "som", "official", per_query=True, segments=UnoBench(bench).segments)
    out = bootstrap(res["queries"])
    out["balanced_official"] = res["balanced_sr_f1"]  # the evaluator's own figure (equals ``balanced``)
    return out


def table(args: argparse.Namespace) -> int:
    from unograsp import cli
    from unograsp.errors import UsageError
    from unograsp.sim.perception import parse_perception
    from unograsp.unobench.perceive import degrade_bench, is_current

    bench, work = Path(args.bench), Path(args.work)
    perceptions = [parse_perception(p) for p in args.perceptions.split(",")]
    reasoners = [r for r in args.reasoners.split(",") if r]
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for p in perceptions:
        copy = work / f"bench_{p.name.replace('+', '_')}"
        fresh = not is_current(copy, bench.resolve(), p.name)
        if fresh:
            print(f"degrading {bench} -> {copy} ({p.name})", flush=True)
            degrade_bench(bench, copy, p)
        for r in reasoners:
            pred = work / f"pred_{p.name.replace('+', '_')}_{r}.jsonl"
            # Predictions on an earlier copy are of other inputs: a new copy starts them again.
            again = ["--restart"] if fresh and pred.exists() else []
            code = cli.main(["infer", "--bench", str(copy), "--split", args.split, "--setting", "som",
                             "--reasoner", r, "--out", str(pred), "--no-progress", *again])
            if code != 0:
                raise UsageError(f"infer {r} on {copy} failed (exit {code})")
            fig = _score(copy, args.split, pred)
            fig.update(perception=p.name, reasoner=r)
            rows.append(fig)
            print(_line(fig), flush=True)
    robot_rows = []
    if args.robot_suite:
        for p in perceptions:
            run = work / f"robot_{p.name.replace('+', '_')}"
            argv = ["robot", "run", "--suite", args.robot_suite, "--mode", "paper", "--executor", "lift",
                    "--truth", "image", "--out", str(run), "--sensor", p.sensor, "--segmenter", p.segmenter,
                    "--no-images", "--quiet"]
            for r in reasoners:
                argv += ["--reasoner", r]
            code = cli.main(argv)
            if code != 0:
                raise UsageError(f"robot run under {p.name} failed (exit {code})")
            res = json.loads((run / "results.json").read_text())
            for r in reasoners:
                e = res["reasoners"][r]
                robot_rows.append({"perception": p.name, "reasoner": r, "average": e["Average"]["success"],
                                   "n": e["Average"]["n"], "step_validity": e.get("step_validity")})
                print(f"robot {p.name:>24} {r:>10}  Average success {e['Average']['success']}  "
                      f"n={e['Average']['n']}  step validity {e.get('step_validity')}", flush=True)
    print()
    print(markdown(rows))
    if robot_rows:
        print()
        print("| perception | " + " | ".join(f"{r} paper/lift success (Average)" for r in reasoners) + " |")
        print("|---|" + "---|" * len(reasoners))
        for p in perceptions:
            cells = [next(x for x in robot_rows if x["perception"] == p.name and x["reasoner"] == r) for r in reasoners]
            print(f"| {p.name} | " + " | ".join(f"{c['average']:.3f} (n={c['n']})" for c in cells) + " |")
    if args.json:
        from unograsp.runs import write_json_atomic

        write_json_atomic(args.json, {"bench": str(bench), "split": args.split, "rows": rows,
                                      "robot": robot_rows}, sort_keys=True)
    return 0


def _line(f: dict) -> str:
    b, h = f["balanced_ci"], f["hard_ci"]
    return (f"{f['perception']:>24} {f['reasoner']:>10}  Balanced {f['balanced']:.3f} [{b[0]:.3f}, {b[1]:.3f}]  "
            f"Hard {f['hard']:.3f} [{h[0]:.3f}, {h[1]:.3f}]  n={f['n']} (Hard {f['n_hard']}, {f['images']} images)")


def markdown(rows: list[dict]) -> str:
    """The table as markdown: one row per perception, one column pair per reasoner."""
    reasoners = list(dict.fromkeys(r["reasoner"] for r in rows))
    head = "| perception | " + " | ".join(f"{r} Balanced [95 % CI] | {r} Hard [95 % CI]" for r in reasoners) + " |"
    lines = [head, "|---|" + "---|---|" * len(reasoners)]
    for p in dict.fromkeys(r["perception"] for r in rows):
        cells = []
        for r in reasoners:
            f = next(x for x in rows if x["perception"] == p and x["reasoner"] == r)
            b, h = f["balanced_ci"], f["hard_ci"]
            cells += [f"{f['balanced']:.3f} [{b[0]:.3f}, {b[1]:.3f}]", f"{f['hard']:.3f} [{h[0]:.3f}, {h[1]:.3f}]"]
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    n = rows[0]
    lines.append(f"\nn = {n['n']} queries ({n['n_hard']} Hard) on {n['images']} images.")
    return "\n".join(lines)


def degrade(args: argparse.Namespace) -> int:
    from unograsp.unobench.perceive import degrade_bench

    result = degrade_bench(args.bench, args.out, args.perception)
    print(json.dumps(result, sort_keys=True))
    return 0


def main(argv: list[str] | None = None) -> int:
    from unograsp.errors import UsageError
    from unograsp.unobench.layout import UnoBenchError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("degrade", help="copy a bench with a perception's observation")
    d.add_argument("--bench", required=True)
    d.add_argument("--out", required=True)
    d.add_argument("--perception", required=True, help="e.g. stereo, ragged, stereo+ragged, structured_light+realistic")
    t = sub.add_parser("table", help="reasoners x perceptions on one bench")
    t.add_argument("--bench", required=True)
    t.add_argument("--work", required=True, help="folder for the degraded copies and predictions (reused)")
    t.add_argument("--split", default="test")
    t.add_argument("--perceptions", default=DEFAULT_PERCEPTIONS)
    t.add_argument("--reasoners", default="geometric,learned")
    t.add_argument("--json", default=None)
    t.add_argument("--robot-suite", default=None, help="also run the robot (paper, lift) on this suite per perception")
    args = ap.parse_args(argv)
    try:
        return degrade(args) if args.cmd == "degrade" else table(args)
    except (UsageError, UnoBenchError, ValueError) as exc:
        print(f"bench_robustness: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
