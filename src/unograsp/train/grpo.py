"""GRPO of Qwen2.5-VL on UNOBench questions with TRL's GRPOTrainer.

Two reward functions, weighted by the recipe's ``reward_weights`` (TRL sums
``w_i * r_i``): the format reward and the set-IoU task reward of
:mod:`unograsp.train.rewards`, both parsed by ``unograsp.traces`` like the
evaluator. The GT rides along as dataset columns (``top_objects``,
``query_object``, ``setting``, ``annotation``, ``point_scale``).
"""

from __future__ import annotations

from typing import Any

from unograsp.errors import require
from unograsp.train import data as datamod
from unograsp.train import rewards, runner
from unograsp.train.checkpoints import with_resume


def train_dataset(cfg: dict[str, Any]):
    """The GRPO dataset: prompts and images, no completion (the policy writes its own)."""
    return datamod.build_dataset(
        cfg["bench"], cfg["train_split"], cfg["setting"], keep_completion=False, need_completion=False,
        style=cfg.get("style"), min_pixels=int(cfg["min_pixels"]), max_pixels=int(cfg["max_pixels"]),
        point_frame=cfg.get("point_frame", "resized"), limit=cfg.get("train_limit"))


def reward_funcs(cfg: dict[str, Any]) -> list:
    """[format, task]: the order of ``reward_weights`` (l_fmt, l_task)."""
    return [rewards.format_reward, rewards.make_task_reward(cfg.get("reward_protocol", "official"))]


def build_trainer(cfg: dict[str, Any]):
    """A GRPOTrainer ready to ``train()``; resuming restores the checkpoint's weights too."""
    trl = require("trl", "train")
    args = runner.trainer_args("grpo", cfg)
    processor = runner.load_processor(cfg)
    model = runner.load_model(cfg, args)
    trainer_class = with_resume(trl.GRPOTrainer)
    return trainer_class(model=model, reward_funcs=reward_funcs(cfg), args=args, train_dataset=train_dataset(cfg),
                         processing_class=processor, peft_config=runner.peft_config(cfg))


def run(cfg: dict[str, Any], argv: list[str] | None = None) -> dict[str, Any]:
    """Train, save, evaluate; returns the train metrics and the evaluation."""
    return runner.train_and_evaluate("grpo", build_trainer, cfg, argv)


__all__ = ["build_trainer", "reward_funcs", "run", "train_dataset"]
