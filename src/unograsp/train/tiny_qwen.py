"""A tiny, randomly initialised Qwen2.5-VL built fully offline, for tests.

The folder it writes loads with ``Qwen2_5_VLForConditionalGeneration.from_pretrained``
and ``AutoProcessor.from_pretrained`` exactly like a hub checkpoint, so the
reasoner, inference and training code run their real paths on it. The model
has about 0.2 M parameters and generates a few tokens in milliseconds on a CPU;
its outputs are gibberish, which is fine: tests check plumbing, not answers.

Nothing here touches the network: the byte-level BPE is trained on a small
built-in corpus shaped like the spec's prompts and traces (so that ids,
digits and brackets are short token sequences), and the special-token ids are
whatever the trained tokenizer assigns (read back, never Qwen's numbers).
"""

from __future__ import annotations

import json
import random
from pathlib import Path

from unograsp.errors import require
from unograsp.traces import QUESTION_TEMPLATES

# Qwen2.5's special tokens, in Qwen's order; ids are assigned by our tokenizer.
SPECIAL_TOKENS = (
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|object_ref_start|>",
    "<|object_ref_end|>",
    "<|box_start|>",
    "<|box_end|>",
    "<|quad_start|>",
    "<|quad_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|vision_pad|>",
    "<|image_pad|>",
    "<|video_pad|>",
)

# Qwen2.5-VL-Instruct's chat template (images, videos, string or list content).
CHAT_TEMPLATE = (
    "{% set image_count = namespace(value=0) %}{% set video_count = namespace(value=0) %}"
    "{% for message in messages %}{% if loop.first and message['role'] != 'system' %}"
    "<|im_start|>system\nYou are a helpful assistant.<|im_end|>\n{% endif %}"
    "<|im_start|>{{ message['role'] }}\n"
    "{% if message['content'] is string %}{{ message['content'] }}<|im_end|>\n"
    "{% else %}{% for content in message['content'] %}"
    "{% if content['type'] == 'image' or 'image' in content or 'image_url' in content %}"
    "{% set image_count.value = image_count.value + 1 %}"
    "{% if add_vision_id %}Picture {{ image_count.value }}: {% endif %}"
    "<|vision_start|><|image_pad|><|vision_end|>"
    "{% elif content['type'] == 'video' or 'video' in content %}"
    "{% set video_count.value = video_count.value + 1 %}"
    "{% if add_vision_id %}Video {{ video_count.value }}: {% endif %}"
    "<|vision_start|><|video_pad|><|vision_end|>"
    "{% elif 'text' in content %}{{ content['text'] }}{% endif %}{% endfor %}<|im_end|>\n"
    "{% endif %}{% endfor %}{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)

# Qwen2's pre-tokenizer split (the one in transformers' Qwen2Tokenizer).
PRETOKENIZE_REGEX = (
    r"""(?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}| ?[^\s\p{L}\p{N}]+[\r\n]*|\s*[\r\n]+|\s+(?!\S)|\s+"""
)

VOCAB_SIZE = 1024
# Small enough for CPU tests; the processor keeps Qwen's 28-pixel grid.
MIN_PIXELS = 28 * 28 * 4
MAX_PIXELS = 28 * 28 * 64

_COMPLETE_MARK = "tiny_qwen_complete.json"
_FORMAT_VERSION = 1

_COLOURS = ("red", "green", "blue", "yellow", "white", "black", "brown", "orange", "purple", "grey")
_THINGS = ("can", "box", "bowl", "plate", "cup", "bottle", "ketchup", "milk", "butter", "soup", "stapler", "toy gun")
_WHERE = ("left", "right", "top", "bottom", "middle")
_PROMPT_TEXT = (
    "You are an assistant for robotic grasp planning. When asked which object must be removed first to grasp "
    "a specific object: If the target object is not occluded, return the target object's ID itself. If the "
    "object has one occlusion path, reason step-by-step along that path and end with the top-most object that "
    "must be removed first. If the object has multiple occlusion paths, reason step-by-step for each path "
    "separately. In the <answer>...</answer> tag, output ALL distinct top-most objects as a JSON list. Use "
    "<think>...</think> tags for your reasoning, and put ONLY the final object IDs in <answer>...</answer>. "
    "You are an assistant specialized in robotic grasp planning based on occlusion reasoning. Each reasoning "
    "step must reference objects with explicit (x,y) coordinates, include the occlusion ratio and contact point, "
    "natural-language severity terms such as slightly, partially, mostly, or heavily. "
    "<answer>[<points x y>object name</points>, ...]</answer>"
)


def _corpus(seed: int, lines: int = 600) -> list[str]:
    """Sentences shaped like the benchmark's prompts and traces."""
    rng = random.Random(seed)
    out = [_PROMPT_TEXT, "0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 25 50 100 [1, 3] [] {} ()"]
    for _ in range(lines):
        a, b, c = rng.sample(range(1, 26), 3)
        name = f"{rng.choice(_WHERE)} {rng.choice(_COLOURS)} {rng.choice(_THINGS)}"
        x, y, r = rng.randrange(640), rng.randrange(480), rng.randrange(1, 100)
        out.append(rng.choice(QUESTION_TEMPLATES).format(target=rng.choice((f"object {a}", f"the {name}"))))
        out.append(
            f"<think>Path1: Object {a} is occluded by object {b} at the contact point ({x}, {y}) with the "
            f"occlusion ratio of {r}%. Object {b} is partially occluded by object {c}. Object {c} is not "
            f"occluded.</think>\n<answer>[{c}, {b}]</answer>"
        )
        out.append(
            f"<think>{name} at ({x}, {y}) is occluded by {rng.choice(_COLOURS)} {rng.choice(_THINGS)} at "
            f"({y}, {x}) with {r}% occlusion.</think>\n<answer>[<points {x} {y}>{name}</points>]</answer>"
        )
    return out


def _train_tokenizer(seed: int):
    """Train the byte-level BPE and wrap it as a Qwen2 tokenizer."""
    tokenizers = require("tokenizers", "hf")
    transformers = require("transformers", "hf")
    from tokenizers import Regex, decoders, models, normalizers, pre_tokenizers, trainers

    bpe = tokenizers.Tokenizer(models.BPE())
    bpe.normalizer = normalizers.NFC()
    bpe.pre_tokenizer = pre_tokenizers.Sequence(
        [
            pre_tokenizers.Split(Regex(PRETOKENIZE_REGEX), behavior="isolated", invert=False),
            pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False),
        ]
    )
    bpe.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=VOCAB_SIZE - len(SPECIAL_TOKENS),
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    bpe.train_from_iterator(_corpus(seed), trainer=trainer)
    state = json.loads(bpe.to_str())["model"]
    merges = [tuple(m.split(" ")) if isinstance(m, str) else tuple(m) for m in state["merges"]]
    tok = transformers.Qwen2Tokenizer(
        vocab=state["vocab"],
        merges=merges,
        unk_token=None,
        bos_token=None,
        eos_token="<|im_end|>",
        pad_token="<|endoftext|>",
        extra_special_tokens={"image_token": "<|image_pad|>", "video_token": "<|video_pad|>",
                              "vision_start_token": "<|vision_start|>", "vision_end_token": "<|vision_end|>"},
        model_max_length=32768,
        padding_side="left",
    )
    tok.add_special_tokens({"additional_special_tokens": list(SPECIAL_TOKENS)})
    tok.chat_template = CHAT_TEMPLATE
    return tok


def _model_config(tok):
    """Two text layers of width 64 and a one-block vision tower of width 32."""
    transformers = require("transformers", "hf")
    ids = {t: tok.convert_tokens_to_ids(t) for t in SPECIAL_TOKENS}
    head_dim = 64 // 4
    text = {
        "vocab_size": len(tok),
        "hidden_size": 64,
        "intermediate_size": 128,
        "num_hidden_layers": 2,
        "num_attention_heads": 4,
        "num_key_value_heads": 2,
        "max_position_embeddings": 4096,
        # mrope splits head_dim/2 frequencies over (time, height, width).
        "rope_parameters": {"rope_type": "default", "rope_theta": 1_000_000.0,
                            "mrope_section": [2, 3, 3]},
        "bos_token_id": ids["<|endoftext|>"],
        "eos_token_id": ids["<|im_end|>"],
        "pad_token_id": ids["<|endoftext|>"],
        "tie_word_embeddings": True,
    }
    assert sum(text["rope_parameters"]["mrope_section"]) == head_dim // 2
    vision = {
        "depth": 1,
        "hidden_size": 32,
        "intermediate_size": 64,
        "num_heads": 2,
        "out_hidden_size": 64,
        "fullatt_block_indexes": [0],
        "patch_size": 14,
        "spatial_merge_size": 2,
        "temporal_patch_size": 2,
        "window_size": 112,
    }
    return transformers.Qwen2_5_VLConfig(
        text_config=text,
        vision_config=vision,
        image_token_id=ids["<|image_pad|>"],
        video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"],
        vision_end_token_id=ids["<|vision_end|>"],
        tie_word_embeddings=True,
    )


def is_complete(out_dir: str | Path) -> bool:
    """True when ``out_dir`` holds a finished tiny model of the current format."""
    mark = Path(out_dir) / _COMPLETE_MARK
    try:
        return json.loads(mark.read_text()).get("format") == _FORMAT_VERSION
    except (OSError, ValueError):
        return False


def build_tiny_qwen(out_dir: str | Path, seed: int = 0) -> Path:
    """Write a tiny offline Qwen2.5-VL model + processor folder.

    Idempotent: a folder already completed (marker file present) is returned
    untouched, so a pytest session fixture can share one copy across tests.

    Args:
        out_dir: Folder to write (created if missing).
        seed: Seeds the corpus and the weight initialisation.

    Returns:
        The folder, loadable with ``from_pretrained``.
    """
    out = Path(out_dir)
    if is_complete(out):
        return out
    torch = require("torch", "hf")
    transformers = require("transformers", "hf")
    out.mkdir(parents=True, exist_ok=True)

    tok = _train_tokenizer(seed)
    size = {"shortest_edge": MIN_PIXELS, "longest_edge": MAX_PIXELS}
    processor = transformers.Qwen2_5_VLProcessor(
        image_processor=transformers.Qwen2VLImageProcessor(size=size),
        tokenizer=tok,
        video_processor=transformers.Qwen2VLVideoProcessor(size=size),
        chat_template=CHAT_TEMPLATE,
    )
    torch.manual_seed(seed)
    model = transformers.Qwen2_5_VLForConditionalGeneration(_model_config(tok))
    model.generation_config.eos_token_id = tok.convert_tokens_to_ids("<|im_end|>")
    model.generation_config.pad_token_id = tok.pad_token_id
    model.save_pretrained(out)
    processor.save_pretrained(out)
    n_params = sum(p.numel() for p in model.parameters())
    # Written last: its presence means every other file is complete.
    (out / _COMPLETE_MARK).write_text(json.dumps({"format": _FORMAT_VERSION, "seed": seed, "parameters": n_params}))
    return out


__all__ = ["build_tiny_qwen", "is_complete", "SPECIAL_TOKENS", "CHAT_TEMPLATE", "MIN_PIXELS", "MAX_PIXELS"]
