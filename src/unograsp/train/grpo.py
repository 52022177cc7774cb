"""GRPO of Qwen2.5-VL on UNOBench questions with TRL's GRPOTrainer.

Two reward functions, weighted by the recipe's ``reward_weights`` (TRL sums
``w_i * r_i``): the format reward and the set-IoU task reward of
:mod:`unograsp.train.rewards`, both parsed by ``unograsp.traces`` like the
evaluator. The GT rides along as dataset columns (``top_objects``,
``query_object``, ``setting``, ``annotation``, ``point_scale``).
"""

from __future__ import annotations

from typing import Any

from unograsp.train import data as datamod
from unograsp.train import rewards, runner


def train_dataset(cfg: dict[str, Any]):
    """The GRPO dataset: prompts and images, no completion (the policy writes its own)."""
    return datamod.recipe_dataset(cfg, completion=False)


def reward_funcs(cfg: dict[str, Any]) -> list:
    """[format, task]: the order of ``reward_weights`` (l_fmt, l_task)."""
    return [rewards.format_reward, rewards.make_task_reward(cfg.get("reward_protocol", "official"))]


def build_trainer(cfg: dict[str, Any]):
    """A GRPOTrainer ready to ``train()`` (see :func:`unograsp.train.runner.build_trainer`)."""
    return runner.build_trainer("grpo", cfg, "GRPOTrainer", train_dataset, reward_funcs=reward_funcs(cfg))


def run(cfg: dict[str, Any], argv: list[str] | None = None) -> dict[str, Any]:
    """Train, save, evaluate; returns the train metrics and the evaluation."""
    return runner.train_and_evaluate("grpo", build_trainer, cfg, argv)


__all__ = ["build_trainer", "reward_funcs", "run", "train_dataset"]
