"""The Qwen2.5-VL reasoners on a tiny offline model: real prompts, images, frames, records.

The tiny model's outputs are random; what is checked is the plumbing:
chat-template prompts with the right images, left-padded batches, the
resized frame read back from the processor and the mapping of points.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from unograsp import cli
from unograsp.reasoners.base import Request
from unograsp.reasoners.frames import qwen_resized_size

from support import drawn_bench

HAS_HF = all(importlib.util.find_spec(m) for m in ("torch", "transformers", "torchvision"))
pytestmark = [pytest.mark.hf, pytest.mark.skipif(not HAS_HF, reason="needs torch, torchvision and transformers")]


@pytest.fixture(scope="session")
def tiny_qwen(tmp_path_factory):
    from unograsp.train.tiny_qwen import build_tiny_qwen

    return build_tiny_qwen(tmp_path_factory.mktemp("tiny_qwen"))


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("qwenbench"), 8, (3, 6), (150, 200))


@pytest.fixture(scope="module")
def qwen(tiny_qwen):
    from unograsp.reasoners import make

    return make("qwen", model=str(tiny_qwen), max_new_tokens=8, device="cpu", dtype="float32")


def _request(bench, setting="nlp"):
    rec = json.loads((bench / f"test_{setting}.jsonl").read_text().splitlines()[0])
    human = rec["conversations"][1]["value"]
    return Request(image_id=rec["image_id"], image_path=str(bench / rec["image"][0]),
                   question=human.split("\n", 1)[1], target_text="x", setting=setting,
                   system_prompt=rec["conversations"][0]["value"], query_object=rec["query_object"])


def test_prompt_holds_system_image_and_question(qwen, bench):
    req = _request(bench)
    inputs, resized = qwen.prepare([req, req])
    text = qwen.processor.batch_decode(inputs["input_ids"][:1])[0]
    assert req.system_prompt[:60] in text and req.question in text and text.count("<|vision_start|>") == 1
    # the resized frame read back from the processor is the smart-resize rule's
    h, w = qwen_resized_size(150, 200, qwen.min_pixels, qwen.max_pixels)
    assert resized == [(h, w), (h, w)]
    # left padding: every row ends with the generation prompt
    assert qwen.processor.tokenizer.padding_side == "left"


def test_points_of_the_answer_map_back_to_original_pixels(qwen, bench):
    req = _request(bench)
    rh, rw = qwen.prompter.resized(req.image_path)
    text = f"<answer>[<points {rw // 2} {rh}>a</points>]</answer>"
    assert qwen.prompter.back(text, req.image_path) == "<answer>[<points 100 150>a</points>]</answer>"


@pytest.mark.parametrize("setting", ["som", "nlp"])
def test_infer_end_to_end_with_the_tiny_model(tiny_qwen, bench, tmp_path, setting):
    out = tmp_path / "q.jsonl"
    argv = ["infer", "--bench", str(bench), "--split", "test", "--setting", setting, "--reasoner", "qwen",
            "--model", str(tiny_qwen), "--batch-size", "3", "--limit", "4", "--max-new-tokens", "6",
            "--no-progress", "--out", str(out)]
    assert cli.main(argv) == 0
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert [r["index"] for r in recs] == [0, 1, 2, 3] and all("error" not in r for r in recs)
    cfg = json.loads(out.with_name("q.config.json").read_text())
    s = cfg["reasoner_settings"]
    assert s["max_new_tokens"] == 6 and s["do_sample"] is False and s["padding_side"] == "left"
    assert cfg["versions"]["transformers"]


def test_icl_puts_three_examples_before_the_query(tiny_qwen, bench, tmp_path):
    from unograsp.reasoners import make
    from unograsp.reasoners.icl import select_examples

    examples = select_examples(bench, "nlp")
    assert [e.kind for e in examples] == ["no obstruction", "one path", "several paths"]
    r = make("qwen", model=str(tiny_qwen), max_new_tokens=4, device="cpu", dtype="float32", examples=examples)
    msgs, paths = r.prompter.conversation(_request(bench))
    assert [m["role"] for m in msgs] == ["system"] + ["user", "assistant"] * 3 + ["user"]
    assert len(paths) == 4 and paths[:3] == [e.image_path for e in examples]
    assert len(r.reason([_request(bench)])) == 1


def test_vllm_prompts_match_the_transformers_ones(qwen, bench):
    # buildable without vLLM: the same chat text and the images of the prompt
    from unograsp.reasoners.vllm import vllm_inputs

    req = _request(bench)
    (item,) = vllm_inputs(qwen.processor, qwen.prompter, [req])
    msgs, _ = qwen.prompter.conversation(req)
    assert item["prompt"] == qwen.processor.apply_chat_template(msgs, tokenize=False, add_generation_prompt=True)
    assert len(item["multi_modal_data"]["image"]) == 1 and item["multi_modal_data"]["image"][0].size == (200, 150)


@pytest.mark.gpu
@pytest.mark.skipif(importlib.util.find_spec("vllm") is None, reason="needs vllm")
def test_vllm_engine_answers_a_batch(tiny_qwen, bench):
    from unograsp.reasoners import make

    r = make("vllm", model=str(tiny_qwen), max_new_tokens=4, max_model_len=4096, gpu_memory_utilization=0.3)
    assert len(r.reason([_request(bench), _request(bench, "som")])) == 2


@pytest.mark.parametrize("model, words", [
    ("/nonexistent/model", "no such model folder"),       # an absolute path that is not there
    ("./runs/missing", "no such model folder"),           # a relative path
    ("runs/sft/checkpoint-9", "no such model folder"),    # more than org/name: a path, not a hub id
])
def test_a_missing_model_folder_is_one_clear_error(model, words):
    from unograsp.errors import UsageError
    from unograsp.reasoners import make

    with pytest.raises(UsageError, match=words):
        make("qwen", model=model, device="cpu")
