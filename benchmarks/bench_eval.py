"""Speed of `unograsp eval` on synthetic data: queries per second after loading.

Makes a GT file, SoM and NLP prediction files (written with the traces
writers, a share of them perturbed so scores are not all perfect) and
640x480 instance maps in a temporary folder, then times the readers and
``evaluate`` separately under both protocols. Not a test: it prints figures.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_eval.py [--queries 10000] [--images 500]
"""

from __future__ import annotations

import argparse
import json
import random
import tempfile
import time
from pathlib import Path

import numpy as np

from unograsp.evaluation.evaluate import evaluate
from unograsp.evaluation.readers import MaskLoader, load_gt, load_predictions
from unograsp.traces import write_nlp, write_som

H, W = 480, 640
DIFF = {0: "No-Occ", 1: "Easy", 2: "Medium", 3: "Hard"}
N_OBJ = 16  # objects per map, vertical bands; each is queried once per image


def _random_paths(rng: random.Random, target: int, others: list[int]) -> list[list[int]]:
    """1-3 paths of 1-4 objects ending at the target, top first."""
    if rng.random() < 0.3:
        return [[target]]
    paths = []
    for _ in range(rng.randint(1, 3)):
        above = rng.sample(others, rng.randint(1, min(3, len(others))))
        paths.append(above + [target])
    return [list(p) for p in dict.fromkeys(tuple(p) for p in paths)]


def make_bench(root: Path, n_queries: int, n_images: int, seed: int = 0, dtype: str = "int32") -> None:
    """Write ``test_GT.json``, ``test_som_pred.jsonl``, ``test_nlp_pred.jsonl`` and ``annotations/``.

    ``dtype`` is that of the instance maps (uint8 keeps 4,000 maps at 1.2 GB).
    """
    rng = random.Random(seed)
    (root / "annotations").mkdir()
    per_image = -(-n_queries // n_images)
    if per_image > N_OBJ:
        raise SystemExit(f"--images must be at least {-(-n_queries // N_OBJ)} ({N_OBJ} queries per image)")
    gt, som, nlp = [], [], []
    grid_w = W // N_OBJ
    for image_id in range(1, n_images + 1):
        imap = np.zeros((H, W), dtype=dtype)
        for k in range(N_OBJ):
            imap[40:440, k * grid_w + 4:(k + 1) * grid_w - 4] = k + 1
        np.save(root / "annotations" / f"image_{image_id:06d}.npy", imap)
        names = {k + 1: (f"object {k + 1} box", (k * grid_w + grid_w // 2, 240)) for k in range(N_OBJ)}
        relations = {(b, o): (rng.uniform(0.02, 0.9), (k, 100)) for k, (b, o) in
                     enumerate((b, o) for b in range(1, N_OBJ + 1) for o in range(1, N_OBJ + 1) if b != o)}
        for target in range(1, min(per_image, n_queries - len(gt)) + 1):
            paths = _random_paths(rng, target, [i for i in range(1, N_OBJ + 1) if i != target])
            k_min = min(len(p) for p in paths) - 1
            gt.append({"image_id": image_id, "scene_id": f"scene{image_id}", "view_id": 0, "query_object": target,
                       "occlusion_paths": paths, "top_objects": sorted({p[0] for p in paths}),
                       "depends_on": sorted({p[-2] for p in paths if len(p) > 1}), "k_min": k_min,
                       "k_max": max(len(p) for p in paths) - 1, "num_paths": len(paths),
                       "new_difficulty": DIFF[min(k_min, 3)]})
            pred_paths = paths if rng.random() < 0.6 else paths[:1] + [[rng.randint(1, N_OBJ), target]]
            pred_paths = [list(dict.fromkeys(p)) for p in pred_paths]
            base = {"index": len(gt) - 1, "image_id": image_id, "query_object": target, "human": "<image>\nq"}
            som.append({**base, "image": f"images_som/image_{image_id:06d}.png",
                        "model_output": write_som(pred_paths, relations, style="ratio_point")})
            nlp.append({**base, "image": f"images/image_{image_id:06d}.png",
                        "model_output": write_nlp(pred_paths, relations, names)})
    (root / "test_GT.json").write_text(json.dumps(gt))
    (root / "test_som_pred.jsonl").write_text("".join(json.dumps(r) + "\n" for r in som))
    (root / "test_nlp_pred.jsonl").write_text("".join(json.dumps(r) + "\n" for r in nlp))


def _time(fn, repeat: int = 3) -> tuple[float, float, object]:
    """Best wall and best CPU seconds of ``repeat`` runs (CPU time is what a shared machine leaves honest)."""
    wall = cpu = float("inf")
    out = None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return wall, cpu, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--queries", type=int, default=10_000)
    ap.add_argument("--images", type=int, default=625)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t = time.perf_counter()
        make_bench(root, args.queries, args.images)
        print(f"synthetic bench: {args.queries} queries over {args.images} 640x480 maps, "
              f"written in {time.perf_counter() - t:.1f} s")
        _, t_gt, gt = _time(lambda: load_gt(root / "test_GT.json"))
        for setting in ("som", "nlp"):
            _, t_pred, loaded = _time(lambda: load_predictions(root / f"test_{setting}_pred.jsonl"))
            print(f"[{setting}] load (CPU) GT {t_gt * 1e3:.0f} ms, predictions {t_pred * 1e3:.0f} ms")
            for protocol in ("official", "strict"):
                def run():
                    # A fresh loader each time: map loading is part of the timed NLP work.
                    loader = MaskLoader(root / "annotations") if setting == "nlp" else None
                    return evaluate(gt, loaded.records, setting, protocol, instance_map_loader=loader)
                wall, cpu, res = _time(run)
                n = res["coverage"]["scored"]
                if setting == "nlp":
                    # The target is per map loaded once: check that the evaluator honours it.
                    loader = MaskLoader(root / "annotations")
                    evaluate(gt, loaded.records, setting, protocol, instance_map_loader=loader)
                    print(f"[nlp] {protocol:8s} instance maps loaded {loader.loads} times for {args.images} images")
                print(f"[{setting}] {protocol:8s} evaluate: CPU {cpu * 1e3:5.0f} ms = {n / cpu:7,.0f} queries/s, "
                      f"wall {wall * 1e3:5.0f} ms = {n / wall:7,.0f} queries/s; balanced SR-F1 "
                      f"{100 * res['balanced_sr_f1']:.1f}, parse failures {res['parse_failures']}")


if __name__ == "__main__":
    main()
