"""End-of-run evaluation: generate on a split, write predictions, score with ``unograsp eval``'s evaluator.

The predictions file is the ordinary prediction JSONL (spec §4), NLP points in
original-image pixels, so ``unograsp eval --pred`` on it reproduces the JSON
written here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from unograsp.errors import require
from unograsp.runs import write_text_atomic
from unograsp.train import data as datamod


def _chat(processor, prompt: list[dict[str, str]]) -> str:
    """The inference prompt (``qwen`` reasoner's message layout) of one training record."""
    from unograsp.reasoners.qwen_hf import chat_messages

    user = {"role": "user", "content": [{"type": "image"}, {"type": "text", "text": prompt[1]["content"]}]}
    messages = chat_messages(prompt[0]["content"], [user])
    return processor.apply_chat_template(messages, add_generation_prompt=True, tokenize=False)


def generate(model, processor, rows: list[dict[str, Any]], max_new_tokens: int, batch_size: int) -> list[str]:
    """Greedy answers for :func:`~unograsp.train.data.example_rows` rows."""
    torch = require("torch", "train")
    from PIL import Image

    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    out: list[str] = []
    try:
        for start in range(0, len(rows), batch_size):
            batch = rows[start:start + batch_size]
            texts = [_chat(processor, r["prompt"]) for r in batch]
            images = [Image.open(r["image"]).convert("RGB") for r in batch]
            inputs = processor(text=texts, images=images, padding=True, padding_side="left", return_tensors="pt")
            inputs = inputs.to(device)
            with torch.no_grad():
                ids = model.generate(**inputs, max_new_tokens=max_new_tokens, do_sample=False)
            out.extend(processor.batch_decode(ids[:, inputs["input_ids"].shape[1]:], skip_special_tokens=True))
    finally:
        model.train(was_training)
    return out


def evaluate_model(model, processor, cfg: dict[str, Any]) -> dict[str, Any]:
    """Generate on ``eval_split``, write predictions and both protocols' scores into ``output_dir``.

    Returns:
        ``{"predictions": path, "official": scores, "strict": scores}``.
    """
    from unograsp.evaluation.evaluate import evaluate
    from unograsp.unobench import MaskLoader, UnoBench, layout
    from unograsp.train.rewards import to_original

    bench, split, setting = Path(cfg["bench"]), cfg["eval_split"], cfg["setting"]
    rows = datamod.example_rows(bench, split, setting, style=cfg.get("style"), need_completion=False,
                                min_pixels=int(cfg["min_pixels"]), max_pixels=int(cfg["max_pixels"]),
                                point_frame=cfg.get("point_frame", "resized"), limit=cfg.get("eval_limit"))
    texts = generate(model, processor, rows, int(cfg["eval_max_new_tokens"]), int(cfg["eval_batch_size"]))
    out = Path(cfg["output_dir"])
    pred_path = out / f"predictions_{split}_{setting}.jsonl"
    preds = []
    for i, (row, text) in enumerate(zip(rows, texts)):
        text = to_original(text, row["point_scale"])  # original pixels, as every reasoner reports them
        preds.append({"index": i, "image": str(Path(row["image"]).relative_to(bench)), "image_id": row["image_id"],
                      "query_object": row["query_object"], "human": row["prompt"][1]["content"], "model_output": text})
    write_text_atomic(pred_path, "".join(json.dumps(rec) + "\n" for rec in preds))
    gt_rows = UnoBench(bench).gt(split)
    if cfg.get("eval_limit") is not None:
        # A partial run is scored on the queries it asked, so strict coverage stays meaningful.
        asked = {(r["image_id"], r["query_object"]) for r in rows}
        gt_rows = [g for g in gt_rows if (int(g["image_id"]), int(g["query_object"])) in asked]
    loader = MaskLoader(bench / layout.ANNOTATIONS) if setting == "nlp" else None
    result: dict[str, Any] = {"predictions": str(pred_path)}
    for protocol in ("official", "strict"):
        scores = evaluate(gt_rows, preds, setting, protocol, instance_map_loader=loader)
        # The same files `unograsp eval --json` and `--per-query` write.
        queries = scores.pop("queries")
        stem = out / f"eval_{split}_{setting}_{protocol}"
        write_text_atomic(stem.with_suffix(".json"), json.dumps(scores, indent=2))
        write_text_atomic(stem.with_name(stem.name + "_per_query.jsonl"), "".join(json.dumps(q) + "\n" for q in queries))
        result[protocol] = scores
    return result


def load_saved(cfg: dict[str, Any]):
    """The trained model and processor from ``output_dir`` (a LoRA run: base + adapter)."""
    transformers = require("transformers", "train")
    out = cfg["output_dir"]
    if cfg.get("use_lora"):
        peft = require("peft", "train")
        base = transformers.AutoModelForImageTextToText.from_pretrained(cfg["model_name_or_path"])
        model = peft.PeftModel.from_pretrained(base, out)
    else:
        model = transformers.AutoModelForImageTextToText.from_pretrained(out)
    torch = require("torch", "train")
    if torch.cuda.is_available():
        model = model.to("cuda")
    processor = transformers.AutoProcessor.from_pretrained(out)
    processor.image_processor.size = {"shortest_edge": int(cfg["min_pixels"]), "longest_edge": int(cfg["max_pixels"])}
    return model, processor


__all__ = ["evaluate_model", "generate", "load_saved"]
