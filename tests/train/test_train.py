"""SFT and GRPO on the tiny offline Qwen2.5-VL and a hand-made bench in the spec §4 layout."""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import numpy as np
import pytest

from unograsp.train.smoke import H, W, write_tiny_bench  # numpy and PIL only: collects without torch

_HAVE = all(importlib.util.find_spec(m) for m in ("torch", "transformers", "trl", "datasets"))
pytestmark = [pytest.mark.hf, pytest.mark.skipif(not _HAVE, reason="needs the train extra (torch, trl, datasets)")]


@pytest.fixture(scope="session")
def tiny_qwen_dir(tmp_path_factory):
    from unograsp.train.tiny_qwen import build_tiny_qwen

    return build_tiny_qwen(tmp_path_factory.getbasetemp() / "tiny_qwen")


@pytest.fixture(scope="session")
def tiny_bench(tmp_path_factory):
    return write_tiny_bench(tmp_path_factory.mktemp("bench"))


def _cfg(mode, tiny_qwen_dir, tiny_bench, out, **overrides):
    from unograsp.train import config

    raw = {"model_name_or_path": str(tiny_qwen_dir), "bench": str(tiny_bench), "output_dir": str(out),
           **{k: str(v) for k, v in overrides.items()}}
    return config.resolve(mode, config.load_recipe(f"{mode}_tiny.yaml"), raw)


@pytest.mark.parametrize(
    "setting,point_frame",
    [
        ("som", "resized"),  # SoM: ids only, nothing to rescale
        ("nlp", "resized"),  # NLP: targets rewritten into the processor's frame, scale recorded
        ("nlp", "original"),  # NLP kept in original pixels: scale 1
    ],
)
def test_dataset_rows(tiny_bench, setting, point_frame):
    from unograsp.train.data import build_dataset, resized_hw

    ds = build_dataset(tiny_bench, "train", setting, min_pixels=3136, max_pixels=12544, point_frame=point_frame)
    assert len(ds) == 4
    row = ds[0]
    assert [m["role"] for m in row["prompt"]] == ["system", "user"]
    assert not row["prompt"][1]["content"].startswith("<image>")
    assert row["completion"][0]["role"] == "assistant"
    assert row["images"][0].size == (W, H)
    assert (row["image_id"], row["query_object"], row["top_objects"]) == (1, 2, [1])
    rh, rw = resized_hw(H, W, 3136, 12544)
    if setting == "nlp" and point_frame == "resized":
        assert row["point_scale"] == pytest.approx([W / rw, H / rh])
        assert row["annotation"].endswith("annotations/image_000001.npy")
    else:
        assert row["point_scale"] == [1.0, 1.0]


def test_grpo_dataset_has_no_completion(tiny_bench):
    from unograsp.train.data import build_dataset

    ds = build_dataset(tiny_bench, "val", "som", keep_completion=False)
    assert "completion" not in ds.column_names and "top_objects" in ds.column_names


def test_sft_labels_cover_only_the_completion(tiny_qwen_dir, tiny_bench, tmp_path):
    from unograsp.train import sft

    cfg = _cfg("sft", tiny_qwen_dir, tiny_bench, tmp_path / "out")
    trainer = sft.build_trainer(cfg)
    examples = [trainer.train_dataset[i] for i in range(2)]
    targets = [row["completion"][0]["content"] for row in examples]  # the collator rewrites rows in place
    batch = trainer.data_collator(examples)
    tok = trainer.processing_class.tokenizer
    for target, ids, labels in zip(targets, batch["input_ids"], batch["labels"]):
        kept = ids[labels != -100].tolist()
        # Exactly the assistant text plus the template's closing <|im_end|>\n.
        assert tok.decode(kept) == target + "<|im_end|>\n"
    # Image placeholders all sit in the masked prompt.
    image_id = trainer.model.config.image_token_id
    assert bool((batch["input_ids"] == image_id).any())
    assert not bool(((batch["input_ids"] == image_id) & (batch["labels"] != -100)).any())


@pytest.mark.parametrize("setting", ["som", "nlp"])
def test_sft_prompt_is_the_inference_prompt(tiny_qwen_dir, tiny_bench, tmp_path, setting):
    # The tokens the SFT loss conditions on are the qwen reasoner's prompt for the same record.
    import re

    from unograsp.reasoners.base import Request
    from unograsp.reasoners.qwen_hf import QwenPrompter
    from unograsp.train import sft

    cfg = _cfg("sft", tiny_qwen_dir, tiny_bench, tmp_path / "out", setting=setting)
    trainer = sft.build_trainer(cfg)
    row = trainer.train_dataset[0]
    system, question = row["prompt"][0]["content"], row["prompt"][1]["content"]
    batch = trainer.data_collator([row])
    processor = trainer.processing_class
    kept = batch["input_ids"][0][batch["labels"][0] == -100]
    prompt = re.sub(r"(<\|image_pad\|>)+", "<|image_pad|>", processor.tokenizer.decode(kept))
    prompter = QwenPrompter(cfg["min_pixels"], cfg["max_pixels"])
    req = Request(image_id=row["image_id"], image_path=str(tiny_bench / "images" / "image_000001.png"),
                  question=question, target_text="", setting=setting, system_prompt=system)
    messages, _ = prompter.conversation(req)
    assert prompt == processor.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
    assert question in prompt and "<|vision_start|><|image_pad|><|vision_end|>" in prompt


def test_sft_two_steps_train_language_model_not_vision(tiny_qwen_dir, tiny_bench, tmp_path):
    import torch

    from unograsp.train import runner, sft

    cfg = _cfg("sft", tiny_qwen_dir, tiny_bench, tmp_path / "out", eval_at_end="false")
    trainer = sft.build_trainer(cfg)
    visual = runner.vision_tower(trainer.model)
    assert not any(p.requires_grad for p in visual.parameters())
    before = {n: p.detach().clone() for n, p in trainer.model.named_parameters()}
    start = time.perf_counter()
    trainer.train()
    steps_per_s = 2 / (time.perf_counter() - start)
    after = dict(trainer.model.named_parameters())
    changed = {n for n, p in after.items() if not torch.equal(before[n], p.detach())}
    trainable = {n for n, p in after.items() if p.requires_grad}
    assert changed and changed <= trainable
    assert all(torch.equal(before[n], p.detach()) for n, p in after.items() if ".visual." in f".{n}")
    print(f"SFT tiny CPU: {steps_per_s:.2f} steps/s")


@pytest.mark.parametrize("setting", ["som", "nlp"])  # nlp reads instance maps through the rewards
def test_grpo_two_steps_with_real_rewards(tiny_qwen_dir, tiny_bench, tmp_path, setting):
    # The untrained tiny model never writes a well-formed trace, so rewards are all 0 here and this only shows
    # the loop runs; test_grpo_steps_learn_from_differing_real_rewards shows GRPO learning.
    from unograsp.train import grpo

    cfg = _cfg("grpo", tiny_qwen_dir, tiny_bench, tmp_path / "out", setting=setting)
    trainer = grpo.build_trainer(cfg)
    start = time.perf_counter()
    result = trainer.train()
    print(f"GRPO tiny CPU ({setting}): {2 / (time.perf_counter() - start):.2f} steps/s")
    assert trainer.state.global_step == 2
    logged = [h for h in trainer.state.log_history if "rewards/format_reward/mean" in h]
    assert logged and all(0.0 <= h["rewards/task_reward/mean"] <= 1.0 for h in logged)
    assert np.isfinite(result.training_loss)


# SFT warm start for the GRPO learning test: a constant learning rate high enough that a few dozen steps on the
# four train traces make sampled completions (temperature 1.0) sometimes well formed and right, sometimes not.
_WARM_SFT = dict(learning_rate=5e-3, lr_scheduler_type="constant", per_device_train_batch_size=4,
                 save_strategy="no", eval_at_end="false")
# One prompt and its group of completions per step. Plain SGD, not the recipe's AdamW: Adam divides by the
# gradient's own scale, so with all advantages 0 it still turns ~1e-10 round-off gradients into lr-sized steps,
# while an SGD step is lr * gradient, so a weight change measures the reward signal itself.
_LEARN_GRPO = dict(optim="sgd", learning_rate=0.05)


@pytest.mark.parametrize(
    "setting,sft_steps,group,max_tokens",
    [
        # SoM: short id traces; 30-50 SFT steps all leave the group's rewards mixed.
        ("som", 40, 4, 64),
        # NLP: longer point traces, scored through the instance map; mixed from 50 to 60 steps, all
        # perfect by 65, so the middle of that window and a larger group.
        ("nlp", 55, 8, 128),
    ],
)
def test_grpo_steps_learn_from_differing_real_rewards(tiny_qwen_dir, tiny_bench, tmp_path, setting, sft_steps,
                                                      group, max_tokens):
    import torch

    from unograsp.train import grpo, rewards, runner, sft

    sft.run(_cfg("sft", tiny_qwen_dir, tiny_bench, tmp_path / "sft", setting=setting, max_steps=sft_steps,
                 **_WARM_SFT))
    cfg = _cfg("grpo", tiny_qwen_dir, tiny_bench, tmp_path / "grpo", setting=setting, num_generations=group,
               per_device_train_batch_size=group, max_completion_length=max_tokens, **_LEARN_GRPO)
    cfg["model_name_or_path"] = str(tmp_path / "sft")  # GRPO starts from the SFT output, as in the paper
    trainer = grpo.build_trainer(cfg)
    # The rewards are the real ones of train.rewards, not stand-ins.
    assert trainer.reward_funcs[0] is rewards.format_reward and trainer.reward_funcs[1].__name__ == "task_reward"
    before = {n: p.detach().clone() for n, p in trainer.model.named_parameters()}
    trainer.train()
    steps = [h for h in trainer.state.log_history if "reward_std" in h]
    assert len(steps) == 2
    print(f"GRPO learning ({setting}): reward mean/std/grad norm per step",
          [(round(h["reward"], 3), round(h["reward_std"], 3), round(h["grad_norm"], 3)) for h in steps])
    # (a) Rewards differ within a group at some step: its advantages are not all 0.
    assert any(h["frac_reward_zero_std"] < 1.0 and h["reward_std"] > 0 for h in steps)
    # ... so the policy gradient is real (it is ~1e-9, round-off, when a constant reward makes every advantage 0).
    assert max(h["grad_norm"] for h in steps) > 0.1
    # (b) Trainable weights moved by a reward-sized SGD step (a constant reward moves them by ~1e-12) ...
    after = dict(trainer.model.named_parameters())
    moved = sum(float((after[n].detach() - before[n]).pow(2).sum()) for n in after if after[n].requires_grad)
    assert moved ** 0.5 > 0.1 * float(cfg["learning_rate"])
    changed = {n for n, p in after.items() if not torch.equal(before[n], p.detach())}
    assert changed <= {n for n, p in after.items() if p.requires_grad}
    # (c) ... and the frozen vision tower did not move at all.
    visual = {id(p) for p in runner.vision_tower(trainer.model).parameters()}
    assert visual and not any(id(after[n]) in visual for n in changed)


@pytest.mark.parametrize(
    "setting,max_pixels",
    [
        ("som", 12544),  # ids only
        ("nlp", 4704),  # 84x112 -> 56x56 in the model's frame: points go back x2, x1.5 before the instance map
    ],
)
def test_end_of_run_evaluation_scores_gt_traces_perfectly(tiny_bench, tmp_path, monkeypatch, setting, max_pixels):
    # Only generation is replaced (a tiny model cannot be made to write the right trace): the model "answers"
    # with the GT traces in its own frame, so everything after it must give perfect scores.
    from unograsp.train import data, evaluate

    rows = data.example_rows(tiny_bench, "val", setting, min_pixels=3136, max_pixels=max_pixels)
    answers = [r["completion"][0]["content"] for r in rows]
    monkeypatch.setattr(evaluate, "generate", lambda model, processor, rows, tokens, batch: answers[:len(rows)])
    cfg = {"bench": str(tiny_bench), "eval_split": "val", "setting": setting, "style": "none", "min_pixels": 3136,
           "max_pixels": max_pixels, "point_frame": "resized", "eval_limit": None, "eval_max_new_tokens": 1,
           "eval_batch_size": 2, "output_dir": str(tmp_path)}
    result = evaluate.evaluate_model(None, None, cfg)
    for protocol in ("official", "strict"):
        groups = {g: v for g, v in result[protocol]["groups"].items() if v["n"]}
        assert set(groups) == {"Easy", "No-Occ"}
        assert all(v["SR-F1"] == pytest.approx(1.0, abs=1e-6) for v in groups.values())


def test_cli_sft_end_to_end_and_resume(tiny_qwen_dir, tiny_bench, tmp_path):
    from unograsp.cli import main

    out = tmp_path / "run"
    base = ["train", "sft", "--config", "sft_tiny.yaml", "--model_name_or_path", str(tiny_qwen_dir),
            "--bench", str(tiny_bench), "--output_dir", str(out), "--eval_limit", "2"]
    assert main(base + ["--max_steps", "2"]) == 0
    record = json.loads((out / "unograsp_train.json").read_text())
    assert record["config"]["max_steps"] == 2 and "torch" in record["versions"]
    assert (out / "checkpoint-2").is_dir() and (out / "model.safetensors").is_file()
    # The saved processor keeps the training pixels, so `unograsp infer --model OUT` resizes images the same way.
    size = json.loads((out / "processor_config.json").read_text())["image_processor"]["size"]
    assert size == {"shortest_edge": 3136, "longest_edge": 12544}  # sft_tiny.yaml's min/max pixels
    preds = (out / "predictions_val_som.jsonl").read_text().splitlines()
    assert len(preds) == 2 and "model_output" in json.loads(preds[0])
    scores = json.loads((out / "eval_val_som_strict.json").read_text())
    assert scores["coverage"]["gt"] == 2
    # The end-of-run scores are exactly what `unograsp eval` reports on the written predictions.
    cli_json = tmp_path / "cli_eval.json"
    assert main(["eval", "--pred", str(out / "predictions_val_som.jsonl"), "--gt", str(tiny_bench / "val_GT.json"),
                 "--protocol", "both", "--json", str(cli_json)]) == 0
    cli = json.loads(cli_json.read_text())
    strict = cli.pop("strict")
    assert cli == json.loads((out / "eval_val_som_official.json").read_text()) and strict == scores
    # Resuming at the step already reached restores checkpoint-2's weights (nothing left to train) ...
    assert main(base + ["--max_steps", "2", "--resume"]) == 0
    assert _same_weights(out / "model.safetensors", out / "checkpoint-2" / "model.safetensors")
    # ... and a longer run continues from it to step 3.
    assert main(base + ["--max_steps", "3", "--resume", str(out / "checkpoint-2")]) == 0
    assert json.loads((out / "checkpoint-3" / "trainer_state.json").read_text())["global_step"] == 3


@pytest.mark.parametrize(
    "lora,weights",
    [
        (False, "model.safetensors"),  # full model: checkpoint in the hub's legacy names, renamed back on resume
        (True, "adapter_model.safetensors"),  # LoRA: peft's adapter files
    ],
)
def test_sft_resume_reproduces_the_uninterrupted_run(tiny_qwen_dir, tiny_bench, tmp_path, lora, weights):
    import shutil

    from unograsp.train import sft

    extra = dict(eval_at_end="false", max_steps=3, save_steps=1, use_lora=str(lora).lower())
    full = _cfg("sft", tiny_qwen_dir, tiny_bench, tmp_path / "full", **extra)
    sft.run(full)
    # Step 3 moved the weights, so equal end states below need checkpoint-2's weights, optimizer and schedule.
    assert not _same_weights(tmp_path / "full" / weights, tmp_path / "full" / "checkpoint-2" / weights)
    part = _cfg("sft", tiny_qwen_dir, tiny_bench, tmp_path / "part", **extra)
    shutil.copytree(tmp_path / "full" / "checkpoint-2", tmp_path / "part" / "checkpoint-2")
    part["resume_from_checkpoint"] = "latest"
    sft.run(part)
    assert _same_weights(tmp_path / "full" / weights, tmp_path / "part" / weights)


def test_lora_sft_adapts_the_language_model_only_and_merges(tiny_qwen_dir, tiny_bench, tmp_path):
    import torch
    import transformers
    from peft import PeftModel
    from safetensors.torch import load_file

    from unograsp.train import runner, sft

    cfg = _cfg("sft", tiny_qwen_dir, tiny_bench, tmp_path / "out", eval_at_end="false", use_lora="true")
    sft.run(cfg)
    adapter = load_file(tmp_path / "out" / "adapter_model.safetensors")
    # The vision MLPs share gate/up/down_proj names with the language model: no adapter may land there.
    assert adapter and not [k for k in adapter if "visual" in k]
    assert any(float(t.abs().max()) > 0 for k, t in adapter.items() if "lora_B" in k)  # B starts at 0: it trained
    merged = transformers.AutoModelForImageTextToText.from_pretrained(tmp_path / "out" / runner.MERGED_DIR)
    base = transformers.AutoModelForImageTextToText.from_pretrained(tiny_qwen_dir)
    with_adapter = PeftModel.from_pretrained(base, tmp_path / "out")
    ids = torch.tensor([[5, 6, 7, 8, 9]])
    with torch.no_grad():
        assert torch.allclose(merged(input_ids=ids).logits, with_adapter(input_ids=ids).logits, atol=1e-5)


@pytest.mark.parametrize("shard_size", [None, "200KB"])  # one model.safetensors, or shards + index (3B runs)
def test_full_checkpoint_loads_back_in_legacy_names(tiny_qwen_dir, tmp_path, shard_size):
    import torch
    import transformers

    from unograsp.train.checkpoints import load_full_checkpoint

    saved = transformers.AutoModelForImageTextToText.from_pretrained(tiny_qwen_dir)
    with torch.no_grad():
        for p in saved.parameters():
            p.add_(0.5)  # differ from the folder the live model is read from
    saved.save_pretrained(tmp_path, **({"max_shard_size": shard_size} if shard_size else {}))
    assert (tmp_path / ("model.safetensors.index.json" if shard_size else "model.safetensors")).is_file()
    live = transformers.AutoModelForImageTextToText.from_pretrained(tiny_qwen_dir)
    assert load_full_checkpoint(live, tmp_path)
    want = saved.state_dict()
    assert all(torch.equal(t, want[k]) for k, t in live.state_dict().items())


def test_resume_refuses_a_checkpoint_that_does_not_fit(tiny_qwen_dir, tmp_path):
    import transformers
    from safetensors.torch import load_file, save_file

    from unograsp.errors import UsageError
    from unograsp.train.checkpoints import load_full_checkpoint, to_model_names

    model = transformers.AutoModelForImageTextToText.from_pretrained(tiny_qwen_dir)
    state = load_file(Path(tiny_qwen_dir) / "model.safetensors")
    mapped = to_model_names(model, state)
    # Every saved name lands on a parameter of the live model (legacy visual.* / model.layers.* included).
    assert set(mapped) <= set(model.state_dict()) and any(k.startswith("visual.") for k in state)
    dropped = next(k for k in state if k.startswith("visual."))
    del state[dropped]
    save_file(state, tmp_path / "model.safetensors")
    with pytest.raises(UsageError, match="1 weights missing"):
        load_full_checkpoint(model, tmp_path)
    assert load_full_checkpoint(model, tmp_path / "nothing_here") is False  # no safetensors: Trainer's own path


def test_smoke_commands_run_end_to_end(tiny_qwen_dir, tiny_bench, tmp_path, capsys):
    # The commands `python -m unograsp.train.smoke` prints (docs/TRAINING.md) run as printed.
    import shlex

    from unograsp.cli import main
    from unograsp.train.smoke import commands

    for line in commands(tiny_qwen_dir, tiny_bench, tmp_path / "runs"):
        argv = shlex.split(line)
        assert argv[0] == "unograsp" and main(argv[1:] + ["--eval_limit", "1"]) == 0
        summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert (Path(summary["output_dir"]) / "model.safetensors").is_file()
    grpo = json.loads((tmp_path / "runs" / "grpo" / "unograsp_train.json").read_text())
    assert grpo["mode"] == "grpo" and grpo["config"]["num_generations"] == 2


def _same_weights(a: Path, b: Path) -> bool:
    import torch
    from safetensors.torch import load_file

    wa, wb = load_file(a), load_file(b)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--no_such_key", "1"], "no_such_key"),  # unknown override names the key
        (["--max_steps", "two"], "max_steps"),  # value not of the recipe's type
        (["--resume", "/nonexistent/ckpt"], "resume"),  # missing checkpoint folder
    ],
)
def test_cli_bad_input_exits_2(tiny_qwen_dir, tiny_bench, tmp_path, capsys, extra, needle):
    from unograsp.cli import main

    argv = ["train", "sft", "--config", "sft_tiny.yaml", "--model_name_or_path", str(tiny_qwen_dir),
            "--bench", str(tiny_bench), "--output_dir", str(tmp_path / "o"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
