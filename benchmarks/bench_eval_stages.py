"""Where the CPU time of one `unograsp eval --protocol official` goes, stage by stage, on a case folder.

Times (``time.process_time``, best of ``--repeat``) what the command does, in its
order: the imports (ours, numpy, rich, rapidfuzz), reading GT and predictions,
``prepare_gt``, opening the instance maps (NLP), parsing every output that is
scored (through the one parser, as ``evaluate`` calls it: one NLP reader per map),
scoring, and the whole ``evaluate`` (the rest of it, joining and averaging, is
the difference). The interpreter's own start is not in here (``python -c pass``).

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_eval_stages.py --case DIR [--repeat 3]
     (DIR as written by bench_eval_vs_released.py --case DIR)
"""

from __future__ import annotations

import time

T = time.process_time
_t0 = T()
import argparse  # noqa: E402
import gc  # noqa: E402

from unograsp import cli as _cli  # noqa: E402, F401 - the command's own imports, timed
from unograsp.commands import eval as _eval_cli  # noqa: E402, F401
from unograsp.evaluation import evaluate as E  # noqa: E402
from unograsp.evaluation.readers import load_gt, load_predictions  # noqa: E402

_t1 = T()
import numpy as np  # noqa: E402

_t2 = T()
import rich.console  # noqa: E402, F401
import rich.table  # noqa: E402, F401

_t3 = T()
import rapidfuzz.distance  # noqa: E402, F401

_t4 = T()

from unograsp import traces  # noqa: E402
from unograsp.unobench.masks import MaskLoader  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", required=True)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    gc.disable()  # as the command runs
    best: dict[str, float] = {}

    def keep(name: str, seconds: float) -> None:
        best[name] = min(best.get(name, float("inf")), seconds)

    for setting in ("som", "nlp"):
        best.clear()
        for _ in range(args.repeat):
            t = T()
            gt = load_gt(f"{args.case}/GT.json")
            keep("read GT", T() - t)
            t = T()
            records = load_predictions(f"{args.case}/{setting}.jsonl").records
            keep("read predictions", T() - t)
            t = T()
            queries, index, _ = E.prepare_gt(gt, setting, E.OFFICIAL)
            keep("prepare_gt", T() - t)
            chosen = {}
            for rec in records:  # the official join: last duplicate wins
                k = index.get((rec.get("image_id"), rec.get("query_object")))
                if k is not None:
                    chosen[k] = rec
            pairs = sorted(chosen.items(), key=lambda kv: (queries[kv[0]].image_id, kv[0]))
            loader = MaskLoader(f"{args.case}/annotations", max_cached=4, by_pixel=True)
            maps = {}
            t = T()
            if setting == "nlp":
                for qi, _rec in pairs:
                    image = queries[qi].image_id
                    if image not in maps:
                        maps[image] = loader(image)
            keep("open maps", T() - t)
            miss = np.zeros((1, 1), np.uint8)
            t = T()
            parsed, last, reader = [], None, None
            for qi, rec in pairs:
                text = rec.get("model_output")
                text = text if isinstance(text, str) else ""
                if setting == "som":
                    parsed.append(traces.parse_som(text, queries[qi].target))
                    continue
                m = maps[queries[qi].image_id]
                m = miss if m is None else m
                if m is not last:
                    last, reader = m, traces.nlp_reader(m)
                parsed.append(reader(text))
            keep("parse (NLP: with point lookups)", T() - t)
            t = T()
            for (qi, _rec), p in zip(pairs, parsed):
                E._score(queries[qi], p.answer, p.paths, E.OFFICIAL.eps)
            keep("score", T() - t)
            loader = MaskLoader(f"{args.case}/annotations", max_cached=4, by_pixel=True) if setting == "nlp" else None
            t = T()
            E.evaluate(gt, records, setting, "official", instance_map_loader=loader, per_query=False)
            keep("evaluate (all of it)", T() - t)
        print(f"[{setting}] " + ", ".join(f"{k} {v:.3f}" for k, v in best.items()))
    print(f"imports: ours {_t1 - _t0:.3f}, numpy {_t2 - _t1:.3f}, rich {_t3 - _t2:.3f}, rapidfuzz {_t4 - _t3:.3f}")


if __name__ == "__main__":
    main()
