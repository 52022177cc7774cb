"""What SFT and GRPO share: trainer arguments, model and processor, the run record, the final evaluation.

Order matters under DeepSpeed ZeRO-3: the TRL config (which registers the
DeepSpeed config) is built before the model is loaded, so ``from_pretrained``
shards the weights as it reads them.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError, require
from unograsp.train import config as cfgmod

log = logging.getLogger("unograsp.train")
RECORD_NAME = "unograsp_train.json"


def trainer_args(mode: str, cfg: dict[str, Any]):
    """TRL config from a resolved recipe; bf16/fp16 are turned off on a CPU-only machine."""
    torch = require("torch", "train")
    own, kwargs = cfgmod.split(mode, cfg)
    if not torch.cuda.is_available():
        for key in ("bf16", "fp16", "tf32"):
            if kwargs.get(key):
                log.warning("no CUDA device: %s turned off for this CPU run", key)
                kwargs[key] = False
        # TRL turns bf16 on when a recipe leaves it out, and transformers then stops with a GPU error.
        kwargs.setdefault("bf16", False)
        if kwargs.get("deepspeed"):
            raise UsageError("DeepSpeed needs CUDA GPUs; drop --deepspeed for a CPU run")
    kwargs.pop("resume_from_checkpoint", None)  # passed to train(), the config field is unused by Trainer
    try:
        return cfgmod.trainer_config_class(mode)(**kwargs)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"invalid {mode} option: {exc}") from None


def load_processor(cfg: dict[str, Any]):
    """The model's processor with the recipe's min/max pixels (the inference values)."""
    transformers = require("transformers", "train")
    processor = transformers.AutoProcessor.from_pretrained(cfg["model_name_or_path"])
    processor.image_processor.size = {"shortest_edge": int(cfg["min_pixels"]),
                                      "longest_edge": int(cfg["max_pixels"])}
    return processor


def load_model(cfg: dict[str, Any], args):
    """The VLM, vision tower frozen when asked (TRL has no switch for it).

    Resuming is the trainer's job: it loads the checkpoint's weights into this
    model (see :mod:`unograsp.train.checkpoints` for why that needs help).
    """
    torch = require("torch", "train")
    transformers = require("transformers", "train")
    dtype = cfg.get("model_dtype") or "float32"  # fp32 master weights; AMP / DeepSpeed cast to bf16
    kwargs: dict[str, Any] = {"dtype": getattr(torch, dtype)}
    if cfg.get("attn_implementation"):
        kwargs["attn_implementation"] = cfg["attn_implementation"]
    source = cfg["model_name_or_path"]
    model = transformers.AutoModelForImageTextToText.from_pretrained(source, **kwargs)
    if cfg.get("freeze_vision"):
        visual = vision_tower(model)
        visual.requires_grad_(False)
    if getattr(args, "gradient_checkpointing", False) or getattr(args, "activation_checkpointing", False):
        # Frozen embeddings give checkpointed blocks inputs without grad; this keeps the graph alive.
        model.enable_input_require_grads()
    return model


def vision_tower(model):
    """``model.model.visual`` in transformers 5 (``model.visual`` in 4.x), also under a peft wrapper."""
    inner = model.get_base_model() if hasattr(model, "get_base_model") else model
    for path in (("model", "visual"), ("visual",)):
        obj = inner
        for name in path:
            obj = getattr(obj, name, None)
        if obj is not None:
            return obj
    raise UsageError(f"{type(inner).__name__} has no vision tower at model.model.visual")


# Module names under the vision tower (transformers 5: model.visual.*); its MLPs reuse the
# language model's gate/up/down_proj names, so target names alone would put adapters there.
VISION_MODULES = r"(.*\.)?visual(\..*)?"


def peft_config(cfg: dict[str, Any]):
    """A LoRA config when ``use_lora`` is on, else None; no adapters in a frozen vision tower."""
    if not cfg.get("use_lora"):
        return None
    peft = require("peft", "train")
    return peft.LoraConfig(r=int(cfg["lora_r"]), lora_alpha=int(cfg["lora_alpha"]),
                           lora_dropout=float(cfg["lora_dropout"]), target_modules=list(cfg["lora_target_modules"]),
                           exclude_modules=VISION_MODULES if cfg.get("freeze_vision") else None,
                           task_type="CAUSAL_LM")


def versions() -> dict[str, str | None]:
    """Versions of the stack this run used (installed packages only)."""
    from unograsp.versions import versions as package_versions

    return package_versions(("unograsp", "torch", "transformers", "trl", "accelerate", "datasets", "peft",
                             "deepspeed"), with_missing=False)


def build_trainer(mode: str, cfg: dict[str, Any], trainer_name: str, train_dataset, **extra: Any):
    """A TRL trainer (``SFTTrainer``, ``GRPOTrainer``) ready to ``train()``: the one builder of both recipes.

    The trainer arguments come first, then the model (ZeRO-3 shards while
    loading), then ``train_dataset(cfg)``. Its ``train(resume_from_checkpoint=...)``
    restores the checkpoint's weights too (:mod:`unograsp.train.checkpoints`),
    not only optimizer and step.

    Args:
        mode: "sft" or "grpo" (the recipe's trainer arguments).
        cfg: the resolved config.
        trainer_name: the TRL class name.
        train_dataset: ``cfg -> datasets.Dataset``.
        **extra: further trainer arguments (GRPO's ``reward_funcs``).
    """
    from unograsp.train.checkpoints import with_resume

    trl = require("trl", "train")
    args = trainer_args(mode, cfg)
    processor = load_processor(cfg)
    model = load_model(cfg, args)
    trainer_class = with_resume(getattr(trl, trainer_name))
    return trainer_class(model=model, args=args, train_dataset=train_dataset(cfg), processing_class=processor,
                         peft_config=peft_config(cfg), **extra)


def write_record(mode: str, cfg: dict[str, Any], output_dir: str | Path, argv: list[str] | None = None) -> Path:
    """Resolved config + versions beside the checkpoints (rerun with ``--config`` on its ``config``)."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RECORD_NAME
    record = {"mode": mode, "config": cfg, "versions": versions(), "argv": argv or []}
    from unograsp.runs import write_text_atomic

    write_text_atomic(path, json.dumps(record, indent=2, default=str))
    write_text_atomic(out / f"resolved_{mode}.yaml", _yaml(cfg))
    return path


def _yaml(cfg: dict[str, Any]) -> str:
    import yaml

    return yaml.safe_dump(json.loads(json.dumps(cfg, default=str)), sort_keys=False)


def resume_arg(cfg: dict[str, Any]) -> str | None:
    """The checkpoint folder to resume from (``"latest"``/true: the newest in output_dir), or None."""
    value = cfg.get("resume_from_checkpoint")
    if value in (None, False, "", "false", "no"):
        return None
    if value is True or str(value).lower() in ("true", "last", "latest", "yes"):
        out = Path(cfg["output_dir"])
        found = sorted((p for p in out.glob("checkpoint-*") if p.name[11:].isdigit()), key=lambda p: int(p.name[11:]))
        if not found:
            raise UsageError(f"--resume: no checkpoint-* folder in {out}")
        return str(found[-1])
    if not Path(value).is_dir():
        raise UsageError(f"--resume: no checkpoint folder {value}")
    return str(value)


def finish(trainer, cfg: dict[str, Any]) -> dict[str, Any] | None:
    """Save the final model, evaluate ``eval_split`` and merge a LoRA adapter (main process only).

    With several processes the main one reloads the saved full model (sharded
    ZeRO-3 weights cannot generate on one rank) and the others return at once:
    no barrier is held while it generates, since a barrier waiting through a
    long evaluation would trip the collective timeout (``ddp_timeout``).
    """
    trainer.save_model(cfg["output_dir"])  # collective under DeepSpeed: every rank takes part
    accelerator = trainer.accelerator
    if not accelerator.is_main_process:
        return None
    trainer.processing_class.save_pretrained(cfg["output_dir"])
    result = None
    if cfg.get("eval_at_end"):
        from unograsp.train.evaluate import evaluate_model, load_saved

        if accelerator.num_processes == 1:
            result = evaluate_model(accelerator.unwrap_model(trainer.model), trainer.processing_class, cfg)
        else:
            model, processor = load_saved(cfg)
            result = evaluate_model(model, processor, cfg)
    if cfg.get("use_lora") and cfg.get("merge_lora"):
        merge_adapter(cfg)
    return result


MERGED_DIR = "merged"


def merge_adapter(cfg: dict[str, Any]) -> Path:
    """Base model + the saved LoRA adapter as one plain model in ``output_dir/merged``.

    Read back from disk (not the live, possibly sharded trainer model), so it is
    exactly what was saved; the result loads without peft, e.g. as the
    ``model_name_or_path`` of a GRPO run or of ``unograsp infer``.
    """
    from unograsp.train.evaluate import load_saved

    model, processor = load_saved(cfg)
    merged = model.merge_and_unload()
    out = Path(cfg["output_dir"]) / MERGED_DIR
    merged.save_pretrained(out)
    processor.save_pretrained(out)
    return out


def train_and_evaluate(kind: str, build_trainer, cfg: dict[str, Any], argv: list[str] | None) -> dict[str, Any]:
    """The run shared by SFT and GRPO: record the config, train (or resume), save, evaluate val."""
    resume = resume_arg(cfg)  # checked before the model loads
    trainer = build_trainer(cfg)
    if trainer.accelerator.is_main_process:
        write_record(kind, cfg, cfg["output_dir"], argv)
    result = trainer.train(resume_from_checkpoint=resume)
    evaluation = finish(trainer, cfg)
    return {"train": result.metrics, "eval": evaluation}


__all__ = ["build_trainer", "trainer_args", "load_processor", "load_model", "vision_tower", "peft_config", "versions",
           "write_record", "resume_arg", "finish", "train_and_evaluate", "merge_adapter", "MERGED_DIR", "RECORD_NAME"]
