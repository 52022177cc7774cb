"""Qwen2.5-VL through vLLM's offline engine: the fast batched path on a GPU.

Prompts are the same chat-template text as the transformers reasoner
(:class:`~unograsp.reasoners.qwen_hf.QwenPrompter`); vLLM gets the images of
each prompt (several with ICL: ``limit_mm_per_prompt``) and the same
min/max pixels (``mm_processor_kwargs``), so the model's resized frame,
and the mapping of its points back, are the transformers one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from unograsp.errors import require
from unograsp.reasoners import register
from unograsp.reasoners.base import DEFAULT_MAX_NEW_TOKENS, BaseReasoner, Request
from unograsp.reasoners.icl import Example
from unograsp.reasoners.frames import QWEN_MAX_PIXELS, QWEN_MIN_PIXELS
from unograsp.reasoners.qwen_hf import QwenPrompter, load_images


def vllm_inputs(processor: Any, prompter: QwenPrompter, requests: list[Request]) -> list[dict]:
    """The ``llm.generate`` prompt dicts of a batch: chat-template text plus its images."""
    out = []
    for req in requests:
        msgs, paths = prompter.conversation(req)
        text = processor.apply_chat_template(msgs, tokenize=False, add_generation_prompt=True)
        out.append({"prompt": text, "multi_modal_data": {"image": load_images(paths)}})
    return out


@dataclass(frozen=True)
class VLLMSettings:
    """Settings of the vLLM Qwen2.5-VL reasoner.

    Attributes:
        model: model folder or id vLLM can load offline.
        temperature, top_p, max_new_tokens, seed: sampling (greedy at 0; 8192 tokens).
        min_pixels, max_pixels: image resize bounds, passed to vLLM's processor.
        tensor_parallel_size, gpu_memory_utilization, max_model_len, dtype: engine settings.
    """

    model: str | None = None
    temperature: float = 0.0
    top_p: float = 1.0
    max_new_tokens: int = DEFAULT_MAX_NEW_TOKENS
    min_pixels: int = QWEN_MIN_PIXELS
    max_pixels: int = QWEN_MAX_PIXELS
    tensor_parallel_size: int = 1
    gpu_memory_utilization: float = 0.9
    max_model_len: int = 16384
    dtype: str = "auto"
    seed: int = 0


@register("vllm")
class VLLMReasoner(BaseReasoner):
    """Qwen2.5-VL with vLLM's offline ``LLM`` engine.

    Args:
        examples: ICL examples (each prompt then carries 4 images).
        **settings: fields of :class:`VLLMSettings`.
    """

    name = "vllm"
    Settings = VLLMSettings
    model_help = "a model folder or id vLLM loads offline"

    def __init__(self, examples: list[Example] | None = None, **settings: Any) -> None:
        c = self.configure(settings)
        vllm = require("vllm", "vllm")
        transformers = require("transformers", "hf")
        self.prompter = QwenPrompter(c.min_pixels, c.max_pixels, examples=examples)
        self.images_per_prompt = 1 + len(self.prompter.examples)
        self.processor = transformers.AutoProcessor.from_pretrained(c.model)
        self.llm = vllm.LLM(model=c.model, limit_mm_per_prompt={"image": self.images_per_prompt},
                            mm_processor_kwargs={"min_pixels": int(c.min_pixels), "max_pixels": int(c.max_pixels)},
                            seed=c.seed, tensor_parallel_size=int(c.tensor_parallel_size),
                            gpu_memory_utilization=float(c.gpu_memory_utilization),
                            max_model_len=int(c.max_model_len), dtype=c.dtype)
        self.sampling = vllm.SamplingParams(temperature=float(c.temperature), top_p=float(c.top_p),
                                            max_tokens=int(c.max_new_tokens), seed=c.seed)

    def recorded(self) -> dict[str, Any]:
        return {"limit_mm_per_prompt": {"image": self.images_per_prompt},
                "icl": [e.image_path for e in self.prompter.examples]}

    def reason(self, requests: list[Request]) -> list[str]:
        outs = self.llm.generate(vllm_inputs(self.processor, self.prompter, requests), self.sampling,
                                 use_tqdm=False)
        return [self.prompter.back(o.outputs[0].text, r.image_path) for o, r in zip(outs, requests)]
