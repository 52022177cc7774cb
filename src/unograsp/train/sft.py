"""Supervised fine-tuning of Qwen2.5-VL on UNOBench traces with TRL's SFTTrainer.

Loss on the completion only (prompt-completion data, ``completion_only_loss``),
vision tower frozen, images at the inference min/max pixels. ``max_length``
(the paper's 8192) truncates the joined prompt + completion from the right,
so image placeholders in the prompt survive whenever the prompt is shorter;
``max_length: null`` turns truncation off altogether (images are thousands of tokens).
"""

from __future__ import annotations

from typing import Any

from unograsp.train import data as datamod
from unograsp.train import runner


def train_dataset(cfg: dict[str, Any]):
    """The SFT dataset of a resolved config."""
    return datamod.recipe_dataset(cfg, completion=True)


def build_trainer(cfg: dict[str, Any]):
    """An SFTTrainer ready to ``train()`` (see :func:`unograsp.train.runner.build_trainer`)."""
    return runner.build_trainer("sft", cfg, "SFTTrainer", train_dataset)


def run(cfg: dict[str, Any], argv: list[str] | None = None) -> dict[str, Any]:
    """Train, save, evaluate; returns the train metrics and the evaluation."""
    return runner.train_and_evaluate("sft", build_trainer, cfg, argv)


__all__ = ["build_trainer", "run", "train_dataset"]
