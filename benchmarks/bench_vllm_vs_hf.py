"""Throughput of the vLLM engine against the one-at-a-time transformers loop, same model, one run.

Both reasoners get the same requests (the first ``--queries`` of a split,
built as `unograsp infer` builds them) and the same decoding settings
(greedy, ``--max-new-tokens``). The transformers loop answers one request per
call (``batch 1``), as a plain generate loop does; vLLM gets the whole list
in one call and batches it itself. Prints queries per second of each, the
ratio, and how many outputs agree exactly (greedy decoding on the same
weights should mostly agree; kernels differ, so not always).

Needs a GPU, transformers and vllm; on a CPU-only machine ``--hf-only``
times the transformers half (e.g. with the tiny test model), which checks
the script, not the ratio.

Usage::

    python benchmarks/bench_vllm_vs_hf.py --bench BENCH --model /models/UNOGrasp-3B --queries 64
    python benchmarks/bench_vllm_vs_hf.py --bench BENCH --model TINY --queries 4 --max-new-tokens 8 --hf-only
"""

from __future__ import annotations

import argparse
import gc
import sys
import time


def _requests(bench_dir: str, split: str, setting: str, n: int):
    from unograsp.infer import build_request
    from unograsp.unobench import UnoBench

    bench = UnoBench(bench_dir)
    records = bench.records(split, setting)[:n]
    return [build_request(bench, r, setting, frozenset()) for r in records]


def _time(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    from unograsp.reasoners import make

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bench", required=True)
    p.add_argument("--model", required=True, help="a Qwen2.5-VL model folder both backends load")
    p.add_argument("--split", default="test")
    p.add_argument("--setting", default="som", choices=("som", "nlp"))
    p.add_argument("--queries", type=int, default=64)
    p.add_argument("--max-new-tokens", type=int, default=1024)
    p.add_argument("--hf-device", default=None, help="transformers device (default cuda when available)")
    p.add_argument("--hf-only", action="store_true", help="time the transformers loop only (no vLLM)")
    args = p.parse_args(argv)
    reqs = _requests(args.bench, args.split, args.setting, args.queries)
    print(f"{len(reqs)} {args.setting} queries of {args.bench} ({args.split}), model {args.model}, "
          f"greedy, max_new_tokens {args.max_new_tokens}")

    hf = make("qwen", model=args.model, max_new_tokens=args.max_new_tokens, device=args.hf_device)
    hf.reason(reqs[:1])  # warm-up: kernels, caches
    hf_out, hf_s = _time(lambda: [hf.reason([r])[0] for r in reqs])
    print(f"transformers, one at a time: {len(reqs) / hf_s:.2f} queries/s ({hf_s:.1f} s)")
    if args.hf_only:
        return 0
    del hf
    gc.collect()
    try:
        import torch

        torch.cuda.empty_cache()  # leave the GPU memory to vLLM
    except Exception:  # noqa: BLE001 - CPU-only torch
        pass

    engine = make("vllm", model=args.model, max_new_tokens=args.max_new_tokens)
    engine.reason(reqs[:1])
    vl_out, vl_s = _time(lambda: engine.reason(reqs))
    same = sum(a == b for a, b in zip(hf_out, vl_out))
    print(f"vLLM, one batched call:      {len(reqs) / vl_s:.2f} queries/s ({vl_s:.1f} s)")
    print(f"ratio vLLM / transformers:   {hf_s / vl_s:.1f}x   (identical outputs: {same}/{len(reqs)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
