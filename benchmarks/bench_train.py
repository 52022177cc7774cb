"""Throughput of SFT and GRPO steps on the tiny offline Qwen2.5-VL (a sanity figure, not the paper's).

Writes the tiny model and the three-image bench of ``unograsp.train.smoke``
into a temporary folder, runs ``--steps`` optimizer steps of each recipe
(``sft_tiny.yaml``, ``grpo_tiny.yaml``; on a GPU with bf16, on a CPU in fp32)
and prints samples per second measured between the end of the first step and
the end of the last, so start-up and the first step's warm-up are left out.
SFT counts training sequences; GRPO counts completions (prompts x group size),
generation included. Not a test: it prints figures.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_train.py [--steps 10] [--modes sft,grpo]
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path


def _timer():
    from transformers import TrainerCallback

    class StepTimer(TrainerCallback):
        """Wall time at the end of every optimizer step."""

        def __init__(self) -> None:
            self.ends: list[float] = []

        def on_step_end(self, args, state, control, **kwargs):
            self.ends.append(time.perf_counter())

    return StepTimer()


def measure(mode: str, model: Path, bench: Path, out: Path, steps: int) -> dict:
    """Samples per second of ``steps`` steps of one tiny recipe."""
    from unograsp.train import config, grpo, sft

    raw = {"model_name_or_path": str(model), "bench": str(bench), "output_dir": str(out / mode),
           "max_steps": str(steps), "save_strategy": "no", "eval_at_end": "false", "logging_steps": str(steps)}
    cfg = config.resolve(mode, config.load_recipe(f"{mode}_tiny.yaml"), raw)
    trainer = (sft if mode == "sft" else grpo).build_trainer(cfg)
    timer = _timer()
    trainer.add_callback(timer)
    trainer.train()
    args = trainer.args
    per_step = args.per_device_train_batch_size * args.gradient_accumulation_steps * args.world_size
    span = timer.ends[-1] - timer.ends[0]
    return {"mode": mode, "steps": len(timer.ends), "samples_per_step": per_step,
            "samples_per_s": (len(timer.ends) - 1) * per_step / span if span > 0 else float("nan"),
            "device": str(args.device), "bf16": bool(args.bf16)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10, help="optimizer steps per mode (at least 2)")
    parser.add_argument("--modes", default="sft,grpo", help="comma-separated: sft, grpo")
    args = parser.parse_args()
    if args.steps < 2:
        parser.error("--steps must be at least 2 (the first step is warm-up)")
    logging.getLogger("unograsp.train").setLevel(logging.ERROR)
    from unograsp.train.tiny_qwen import build_tiny_qwen
    from unograsp.train.smoke import write_tiny_bench

    with tempfile.TemporaryDirectory(prefix="bench_train_") as tmp:
        root = Path(tmp)
        model = build_tiny_qwen(root / "tiny_qwen")
        bench = write_tiny_bench(root / "bench")
        for mode in args.modes.split(","):
            r = measure(mode.strip(), model, bench, root / "runs", args.steps)
            unit = "sequences" if r["mode"] == "sft" else "completions"
            print(f"{r['mode']:5s} {r['samples_per_s']:8.2f} {unit}/s  ({r['steps']} steps x {r['samples_per_step']}"
                  f" {unit}, device {r['device']}, bf16 {r['bf16']})")


if __name__ == "__main__":
    main()
