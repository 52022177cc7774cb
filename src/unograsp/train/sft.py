"""Supervised fine-tuning of Qwen2.5-VL on UNOBench traces with TRL's SFTTrainer.

Loss on the completion only (prompt-completion data, ``completion_only_loss``),
vision tower frozen, images at the inference min/max pixels. ``max_length``
(the paper's 8192) truncates the joined prompt + completion from the right,
so image placeholders in the prompt survive whenever the prompt is shorter;
``max_length: null`` (STACK.md's advice) turns truncation off altogether.
"""

from __future__ import annotations

from typing import Any

from unograsp.errors import require
from unograsp.train import data as datamod
from unograsp.train import runner
from unograsp.train.checkpoints import with_resume


def train_dataset(cfg: dict[str, Any]):
    """The SFT dataset of a resolved config."""
    return datamod.build_dataset(
        cfg["bench"], cfg["train_split"], cfg["setting"], keep_completion=True, style=cfg.get("style"),
        answer_only=bool(cfg.get("answer_only")), min_pixels=int(cfg["min_pixels"]),
        max_pixels=int(cfg["max_pixels"]), point_frame=cfg.get("point_frame", "resized"),
        limit=cfg.get("train_limit"))


def build_trainer(cfg: dict[str, Any]):
    """An SFTTrainer ready to ``train()`` (config first, then model: ZeRO-3 shards while loading).

    Its ``train(resume_from_checkpoint=...)`` restores the checkpoint's weights
    too (:mod:`unograsp.train.checkpoints`), not only optimizer and step.
    """
    trl = require("trl", "train")
    args = runner.trainer_args("sft", cfg)
    processor = runner.load_processor(cfg)
    model = runner.load_model(cfg, args)
    trainer_class = with_resume(trl.SFTTrainer)
    return trainer_class(model=model, args=args, train_dataset=train_dataset(cfg), processing_class=processor,
                         peft_config=runner.peft_config(cfg))


def run(cfg: dict[str, Any], argv: list[str] | None = None) -> dict[str, Any]:
    """Train, save, evaluate; returns the train metrics and the evaluation."""
    return runner.train_and_evaluate("sft", build_trainer, cfg, argv)


__all__ = ["build_trainer", "run", "train_dataset"]
