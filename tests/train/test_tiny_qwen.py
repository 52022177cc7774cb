"""The tiny offline Qwen2.5-VL loads, processes an image prompt, generates and round-trips."""

from __future__ import annotations

import importlib.util
import time

import numpy as np
import pytest

pytestmark = [
    pytest.mark.hf,
    pytest.mark.skipif(
        importlib.util.find_spec("torch") is None or importlib.util.find_spec("transformers") is None,
        reason="needs torch and transformers (pip install 'unograsp[hf]')",
    ),
]


@pytest.fixture(scope="session")
def tiny_qwen_dir(tmp_path_factory):
    from unograsp.train.tiny_qwen import build_tiny_qwen

    # One shared folder per session: build_tiny_qwen skips a completed folder.
    return build_tiny_qwen(tmp_path_factory.getbasetemp() / "tiny_qwen")


def _load(path):
    from transformers import AutoProcessor, Qwen2_5_VLForConditionalGeneration

    return Qwen2_5_VLForConditionalGeneration.from_pretrained(path), AutoProcessor.from_pretrained(path)


def _inputs(processor, text="Which object must be removed first to grasp object 4?", size=(120, 160)):
    from PIL import Image

    image = Image.fromarray(np.random.default_rng(0).integers(0, 255, (*size, 3), dtype=np.uint8))
    messages = [
        {"role": "system", "content": [{"type": "text", "text": "You are an assistant."}]},
        {"role": "user", "content": [{"type": "image"}, {"type": "text", "text": text}]},
    ]
    prompt = processor.apply_chat_template(messages, add_generation_prompt=True, tokenize=False)
    return prompt, processor(text=[prompt], images=[image], return_tensors="pt")


def test_loads_small_and_consistent(tiny_qwen_dir):
    model, processor = _load(tiny_qwen_dir)
    tok = processor.tokenizer
    n_params = sum(p.numel() for p in model.parameters())
    assert 50_000 < n_params < 400_000
    # The config's multimodal ids are the tokenizer's, not Qwen's hub numbers.
    assert model.config.image_token_id == tok.convert_tokens_to_ids("<|image_pad|>")
    assert model.config.vision_start_token_id == tok.convert_tokens_to_ids("<|vision_start|>")
    assert model.config.text_config.eos_token_id == tok.convert_tokens_to_ids("<|im_end|>")
    assert model.config.image_token_id < len(tok)
    # The frozen-tower path used by training exists.
    assert hasattr(model.model, "visual")


def test_chat_template_and_image_tokens(tiny_qwen_dir):
    model, processor = _load(tiny_qwen_dir)
    prompt, inputs = _inputs(processor)
    assert prompt.startswith("<|im_start|>system\nYou are an assistant.<|im_end|>\n<|im_start|>user\n")
    assert "<|vision_start|><|image_pad|><|vision_end|>" in prompt
    assert prompt.endswith("<|im_start|>assistant\n")
    # One placeholder per merged 28x28 patch: 120x160 resizes to 112x168 -> 4x6 = 24.
    n_pad = int((inputs["input_ids"] == model.config.image_token_id).sum())
    assert n_pad == int(inputs["image_grid_thw"].prod()) // 4 == 24


def test_generates_quickly(tiny_qwen_dir):
    model, processor = _load(tiny_qwen_dir)
    _, inputs = _inputs(processor)
    start = time.perf_counter()
    out = model.generate(**inputs, max_new_tokens=6, do_sample=False)
    elapsed = time.perf_counter() - start
    assert out.shape[1] > inputs["input_ids"].shape[1]
    assert elapsed < 1.0
    assert isinstance(processor.batch_decode(out)[0], str)


def test_save_reload_same_logits_and_idempotent(tiny_qwen_dir, tmp_path):
    import torch

    from unograsp.train.tiny_qwen import build_tiny_qwen

    # A completed folder is returned without rewriting its weights.
    before = (tiny_qwen_dir / "model.safetensors").stat().st_mtime_ns
    assert build_tiny_qwen(tiny_qwen_dir) == tiny_qwen_dir
    assert (tiny_qwen_dir / "model.safetensors").stat().st_mtime_ns == before

    model, processor = _load(tiny_qwen_dir)
    model.save_pretrained(tmp_path)
    processor.save_pretrained(tmp_path)
    model2, processor2 = _load(tmp_path)
    _, inputs = _inputs(processor2)
    with torch.no_grad():
        assert torch.allclose(model(**inputs).logits, model2(**inputs).logits)


@pytest.mark.parametrize(
    "text",
    [
        "<think>Object 4 is occluded by object 12.</think>\n<answer>[1, 3]</answer>",  # SoM trace
        "<answer>[<points 450 686>red can</points>]</answer>",  # NLP answer
        "Größe 🙂 \t\r\n",  # bytes outside the corpus still round-trip (byte-level BPE)
    ],
)
def test_tokenizer_round_trip(tiny_qwen_dir, text):
    from transformers import AutoTokenizer

    tok = AutoTokenizer.from_pretrained(tiny_qwen_dir)
    assert tok.decode(tok(text)["input_ids"]) == text
