"""Qwen2.5-VL (e.g. a released UNOGrasp checkpoint) through transformers.

Batched ``generate`` with left padding. The processor resizes each image to
sides that are multiples of 28 within min/max pixels, and the model speaks
in absolute pixels of that resized image: the resized size of every query
image is read back from ``image_grid_thw`` and its points are mapped to the
original with ``x * W / w_resized``. ICL example answers go the other way.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError, require
from unograsp.reasoners import register
from unograsp.reasoners.base import DEFAULT_MAX_NEW_TOKENS, BaseReasoner, Request
from unograsp.reasoners.icl import Example, conversation, image_paths, image_size
from unograsp.reasoners.frames import from_resized, map_points, qwen_resized_size, to_resized


def chat_messages(system: str, turns: list[dict]) -> list[dict]:
    """Backend-neutral turns -> the message list of Qwen's chat template."""
    msgs = [{"role": "system", "content": [{"type": "text", "text": system}]}]
    for t in turns:
        msgs.append({"role": t["role"], "content": [{"type": "image"} if p["type"] == "image"
                                                    else {"type": "text", "text": p["text"]} for p in t["content"]]})
    return msgs


class QwenPrompter:
    """Prompts and coordinate frames of Qwen2.5-VL, shared by the transformers and vLLM reasoners.

    Args:
        min_pixels, max_pixels: the processor's resize bounds.
        factor: side multiple (patch size x merge size, 28 for Qwen2.5-VL).
        examples: ICL examples.
    """

    def __init__(self, min_pixels: int, max_pixels: int, factor: int = 28,
                 examples: list[Example] | None = None) -> None:
        self.min_pixels, self.max_pixels, self.factor = int(min_pixels), int(max_pixels), int(factor)
        self.examples = list(examples or [])

    def resized(self, path: str) -> tuple[int, int]:
        h, w = image_size(path)
        return qwen_resized_size(h, w, self.min_pixels, self.max_pixels, self.factor)

    def to_model(self, path: str):
        return to_resized(image_size(path), self.resized(path))

    def conversation(self, request: Request) -> tuple[list[dict], list[str]]:
        """Chat-template messages and the image files, in order."""
        system, turns = conversation(request, self.examples, self.to_model)
        return chat_messages(system, turns), image_paths(turns)

    def back(self, text: str, path: str, resized: tuple[int, int] | None = None) -> str:
        """Model-frame points of an answer about ``path`` -> original pixels."""
        return map_points(text, from_resized(image_size(path), resized or self.resized(path)))


def load_images(paths: list[str]):
    from PIL import Image

    out = []
    for p in paths:
        with Image.open(p) as im:
            out.append(im.convert("RGB"))
    return out


@dataclass(frozen=True)
class QwenSettings:
    """Settings of the transformers Qwen2.5-VL reasoner.

    Attributes:
        model: the model folder (or anything ``from_pretrained`` loads offline).
        temperature: 0 (default) decodes greedily; > 0 samples with ``top_p``.
        top_p: nucleus sampling mass when sampling.
        max_new_tokens: generation budget (default 8192, enough for long Hard traces).
        min_pixels, max_pixels: processor resize bounds (default: the processor's own).
        device: ``cuda``, ``cpu`` or None (cuda when available).
        dtype: ``auto``, ``bfloat16``, ``float16`` or ``float32``.
        attn_implementation: e.g. ``sdpa`` or ``flash_attention_2``.
        seed: sampling seed.
    """

    model: str | None = None
    temperature: float = 0.0
    top_p: float = 1.0
    max_new_tokens: int = DEFAULT_MAX_NEW_TOKENS
    min_pixels: int | None = None
    max_pixels: int | None = None
    device: str | None = None
    dtype: str = "auto"
    attn_implementation: str | None = None
    seed: int = 0


@register("qwen")
class QwenHFReasoner(BaseReasoner):
    """Qwen2.5-VL from a local folder, via transformers.

    Args:
        examples: ICL examples.
        **settings: fields of :class:`QwenSettings`.
    """

    name = "qwen"
    Settings = QwenSettings
    model_help = "a local Qwen2.5-VL folder"

    def __init__(self, examples: list[Example] | None = None, **settings: Any) -> None:
        c = self.configure(settings)
        torch = require("torch", "hf")
        transformers = require("transformers", "hf")
        # A hub id is "org/name"; anything else path-like must be an existing folder.
        looks_local = c.model.startswith((".", "/", "~")) or c.model.count("/") > 1
        if looks_local and not Path(c.model).expanduser().is_dir():
            raise UsageError(f"--model {c.model}: no such model folder")
        try:
            self.processor = transformers.AutoProcessor.from_pretrained(c.model)
            kwargs: dict[str, Any] = {"dtype": c.dtype if c.dtype == "auto" else getattr(torch, c.dtype)}
            if c.attn_implementation:
                kwargs["attn_implementation"] = c.attn_implementation
            self.model = transformers.Qwen2_5_VLForConditionalGeneration.from_pretrained(c.model, **kwargs)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--model {c.model}: cannot load a Qwen2.5-VL model ({exc})") from None
        ip = self.processor.image_processor
        # Defaults resolved here are recorded, so the settings reproduce the run on another machine.
        c = self.config = replace(c, device=c.device or ("cuda" if torch.cuda.is_available() else "cpu"),
                                  min_pixels=int(c.min_pixels or ip.size.shortest_edge),
                                  max_pixels=int(c.max_pixels or ip.size.longest_edge))
        self.model.to(c.device).eval()
        self.processor.tokenizer.padding_side = "left"  # batched generation continues from the right edge
        self.patch = int(ip.patch_size)
        self.prompter = QwenPrompter(c.min_pixels, c.max_pixels, self.patch * int(ip.merge_size), examples)

    @property
    def min_pixels(self) -> int:
        return self.config.min_pixels

    @property
    def max_pixels(self) -> int:
        return self.config.max_pixels

    def recorded(self) -> dict[str, Any]:
        return {"do_sample": self.config.temperature > 0, "padding_side": "left",
                "icl": [e.image_path for e in self.prompter.examples]}

    def prepare(self, requests: list[Request]):
        """Processor inputs of a batch, and per request the query image's resized (h, w)."""
        texts, images, last_image = [], [], []
        for req in requests:
            msgs, paths = self.prompter.conversation(req)
            texts.append(self.processor.apply_chat_template(msgs, tokenize=False, add_generation_prompt=True))
            images.extend(load_images(paths))
            last_image.append(len(images) - 1)
        inputs = self.processor(text=texts, images=images, padding=True, return_tensors="pt",
                                size={"shortest_edge": self.min_pixels, "longest_edge": self.max_pixels})
        grid = inputs["image_grid_thw"].tolist()
        resized = [(int(grid[k][1]) * self.patch, int(grid[k][2]) * self.patch) for k in last_image]
        return inputs, resized

    def reason(self, requests: list[Request]) -> list[str]:
        import torch

        inputs, resized = self.prepare(requests)
        c = self.config
        inputs = inputs.to(c.device)
        gen: dict[str, Any] = {"max_new_tokens": c.max_new_tokens, "do_sample": c.temperature > 0}
        if c.temperature > 0:
            torch.manual_seed(c.seed)
            gen.update(temperature=c.temperature, top_p=c.top_p)
        else:
            gen.update(temperature=None, top_p=None, top_k=None)
        with torch.inference_mode():
            out = self.model.generate(**inputs, **gen)
        new = out[:, inputs["input_ids"].shape[1]:]
        texts = self.processor.batch_decode(new, skip_special_tokens=True)
        return [self.prompter.back(t, r.image_path, rs) for t, r, rs in zip(texts, requests, resized)]
