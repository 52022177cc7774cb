"""Resume full-model checkpoints whose weight names differ from the live model's.

transformers 5 builds Qwen2.5-VL as ``model.visual.*`` / ``model.language_model.*``
but ``save_pretrained`` writes the hub's legacy names (``visual.*``,
``model.layers.*``) so that released checkpoints keep one layout.
``from_pretrained`` renames them back through the model's conversion mapping;
``Trainer._load_from_checkpoint`` does not (it calls ``load_state_dict`` with
``strict=False``), so a resumed run silently kept its starting weights while
restoring the optimizer, scheduler and step counter of the checkpoint
(transformers issue #43701). :class:`ResumeMixin` reads the checkpoint's
safetensors, renames every key with the same mapping ``from_pretrained`` uses,
and refuses to go on unless every weight of the model was restored.

DeepSpeed resumes from its own engine files (native names) and peft runs from
their adapter files, so both keep Trainer's paths.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError

SAFE_WEIGHTS = "model.safetensors"
SAFE_INDEX = "model.safetensors.index.json"


def checkpoint_state_dict(folder: str | Path) -> dict[str, Any] | None:
    """All tensors of a checkpoint's safetensors (single file or shards), or None when it has none."""
    from safetensors.torch import load_file

    folder = Path(folder)
    if (folder / SAFE_WEIGHTS).is_file():
        return load_file(folder / SAFE_WEIGHTS, device="cpu")
    if (folder / SAFE_INDEX).is_file():
        index = json.loads((folder / SAFE_INDEX).read_text(encoding="utf-8"))
        state: dict[str, Any] = {}
        for shard in sorted(set(index["weight_map"].values())):
            state.update(load_file(folder / shard, device="cpu"))
        return state
    return None


def to_model_names(model, state_dict: dict[str, Any]) -> dict[str, Any]:
    """``state_dict`` renamed into ``model``'s parameter names, as ``from_pretrained`` would.

    Raises:
        UsageError: When the mapping needs a tensor conversion (fused or split
            weights), which a plain rename cannot undo.
    """
    from transformers.conversion_mapping import get_model_conversion_mapping
    from transformers.core_model_loading import WeightConverter, WeightRenaming, rename_source_key

    conversions = getattr(model, "_weight_conversions", None)
    if conversions is None:  # built without from_pretrained: the registered mapping of its class
        conversions = get_model_conversion_mapping(model)
    renamings = [c for c in conversions if isinstance(c, WeightRenaming)]
    converters = [c for c in conversions if isinstance(c, WeightConverter)]
    expected = model.state_dict()
    out = {}
    for key, tensor in state_dict.items():
        if key in expected:  # already the model's own name (a checkpoint saved without reverting)
            out[key] = tensor
            continue
        name, converted = rename_source_key(key, renamings, converters, model.base_model_prefix, expected)
        if converted is not None:
            raise UsageError(f"checkpoint weight {key} needs a tensor conversion; resume this model with DeepSpeed "
                             "or start a new run from the checkpoint (--model_name_or_path)")
        out[name] = tensor
    return out


def load_full_checkpoint(model, folder: str | Path) -> bool:
    """Load a full-model checkpoint into ``model`` in place; False when the folder holds no safetensors.

    Raises:
        UsageError: A weight of the model is missing from the checkpoint, or
            the checkpoint holds weights the model does not have.
    """
    state = checkpoint_state_dict(folder)
    if state is None:
        return False
    mapped = to_model_names(model, state)
    result = model.load_state_dict(mapped, strict=False)
    tied = set(getattr(model, "all_tied_weights_keys", None) or {})  # tied copies are not saved
    missing = [k for k in result.missing_keys if k not in tied]
    if missing or result.unexpected_keys:
        raise UsageError(f"checkpoint {folder} does not match the model: {len(missing)} weights missing "
                         f"({', '.join(missing[:3])}), {len(result.unexpected_keys)} unexpected "
                         f"({', '.join(result.unexpected_keys[:3])})")
    model.tie_weights()
    return True


class ResumeMixin:
    """Put before a TRL trainer class: resumes full-model checkpoints with their weights."""

    def _load_from_checkpoint(self, resume_from_checkpoint: str, model=None) -> None:
        from transformers.trainer_utils import _is_peft_model

        target = self.model if model is None else model
        if self.is_deepspeed_enabled or self.is_fsdp_enabled or _is_peft_model(target):
            return super()._load_from_checkpoint(resume_from_checkpoint, model)
        if not load_full_checkpoint(target, resume_from_checkpoint):
            super()._load_from_checkpoint(resume_from_checkpoint, model)  # .bin checkpoints: Trainer's path


def with_resume(trainer_class):
    """``trainer_class`` with :class:`ResumeMixin` (built lazily: TRL is an optional import)."""
    return type(trainer_class.__name__, (ResumeMixin, trainer_class), {"__module__": __name__})


__all__ = ["ResumeMixin", "checkpoint_state_dict", "load_full_checkpoint", "to_model_names", "with_resume"]
