"""SFT and GRPO on the tiny offline Qwen2.5-VL and a hand-made bench in the spec §4 layout."""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import numpy as np
import pytest

_HAVE = all(importlib.util.find_spec(m) for m in ("torch", "transformers", "trl", "datasets"))
pytestmark = [pytest.mark.hf, pytest.mark.skipif(not _HAVE, reason="needs the train extra (torch, trl, datasets)")]

H, W = 84, 112  # small images: a handful of vision tokens after the 28-pixel resize
# (image_id, split, {object: (x0, y0, x1, y1) visible rectangle}, queries as (target, paths top first))
SCENES = [
    (1, "train", {1: (10, 10, 50, 40), 2: (40, 30, 90, 70), 3: (90, 5, 110, 25)},
     [(2, [[1, 2]]), (3, [[3]])]),
    (2, "train", {1: (5, 5, 40, 40), 2: (60, 5, 100, 40), 3: (20, 35, 80, 80)},
     [(3, [[1, 3], [2, 3]]), (1, [[1]])]),
    (3, "val", {1: (10, 10, 50, 40), 2: (40, 30, 90, 70), 3: (90, 5, 110, 25)},
     [(2, [[1, 2]]), (3, [[3]])]),
]
NAMES = {1: "red box", 2: "blue can", 3: "green bowl"}


def _centre(box):
    x0, y0, x1, y1 = box
    return ((x0 + x1) // 2, (y0 + y1) // 2)


def _difficulty(paths):
    k_min = min(len(p) - 1 for p in paths)
    return "No-Occ" if k_min == 0 else ("Easy" if len(paths) == 1 else "Medium")


def write_tiny_bench(root: Path) -> Path:
    """Images, SoM images, instance maps, GT and VQA JSONL of SCENES (spec §4)."""
    from PIL import Image

    from unograsp import traces

    for sub in ("images", "images_som", "annotations"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    records: dict[str, dict[str, list]] = {}
    gts: dict[str, list] = {}
    rng = np.random.default_rng(0)
    for image_id, split, boxes, queries in SCENES:
        imap = np.zeros((H, W), np.int32)
        for oid, (x0, y0, x1, y1) in boxes.items():
            imap[y0:y1, x0:x1] = oid
        rgb = (rng.integers(0, 255, (H, W, 3))).astype(np.uint8)
        name = f"image_{image_id:06d}.png"
        Image.fromarray(rgb).save(root / "images" / name)
        Image.fromarray(rgb).save(root / "images_som" / name)
        np.save(root / "annotations" / f"image_{image_id:06d}.npy", imap)
        names = {oid: (NAMES[oid], _centre(box)) for oid, box in boxes.items()}
        for k, (target, paths) in enumerate(queries):
            tops = sorted({p[0] for p in paths})
            gts.setdefault(split, []).append({
                "image_id": image_id, "scene_id": f"scene{image_id}", "view_id": 0, "query_object": target,
                "occlusion_paths": paths, "top_objects": tops, "depends_on": sorted({p[-2] for p in paths if len(p) > 1}),
                "k_min": min(len(p) - 1 for p in paths), "k_max": max(len(p) - 1 for p in paths),
                "num_paths": len(paths), "new_difficulty": _difficulty(paths)})
            for setting, system, target_text, gpt, image in (
                ("som", traces.som_system_prompt("none"), f"object {target}", traces.write_som(paths),
                 f"images_som/{name}"),
                ("nlp", traces.NLP_SYSTEM_PROMPT, NAMES[target], traces.write_nlp(paths, None, names),
                 f"images/{name}"),
            ):
                conv = [{"from": "system", "value": system},
                        {"from": "human", "value": traces.human_turn(target_text, k)},
                        {"from": "gpt", "value": gpt}]
                rec = {"image": [image], "image_id": image_id, "query_object": target, "conversations": conv}
                records.setdefault(split, {}).setdefault(setting, []).append(rec)
    for split, by_setting in records.items():
        for setting, recs in by_setting.items():
            (root / f"{split}_{setting}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
        (root / f"{split}_GT.json").write_text(json.dumps(gts[split]))
    return root


@pytest.fixture(scope="session")
def tiny_qwen_dir(tmp_path_factory):
    from unograsp.testing.tiny_qwen import build_tiny_qwen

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


def test_cli_sft_end_to_end_and_resume(tiny_qwen_dir, tiny_bench, tmp_path):
    from unograsp.cli import main

    out = tmp_path / "run"
    base = ["train", "sft", "--config", "sft_tiny.yaml", "--model_name_or_path", str(tiny_qwen_dir),
            "--bench", str(tiny_bench), "--output_dir", str(out), "--eval_limit", "2"]
    assert main(base + ["--max_steps", "2"]) == 0
    record = json.loads((out / "unograsp_train.json").read_text())
    assert record["config"]["max_steps"] == 2 and "torch" in record["versions"]
    assert (out / "checkpoint-2").is_dir() and (out / "model.safetensors").is_file()
    preds = (out / "predictions_val_som.jsonl").read_text().splitlines()
    assert len(preds) == 2 and "model_output" in json.loads(preds[0])
    scores = json.loads((out / "eval_val_som_strict.json").read_text())
    assert scores["coverage"]["gt"] == 2
    # Resuming at the step already reached restores checkpoint-2's weights (nothing left to train) ...
    assert main(base + ["--max_steps", "2", "--resume"]) == 0
    assert _same_weights(out / "model.safetensors", out / "checkpoint-2" / "model.safetensors")
    # ... and a longer run continues from it to step 3.
    assert main(base + ["--max_steps", "3", "--resume", str(out / "checkpoint-2")]) == 0
    assert json.loads((out / "checkpoint-3" / "trainer_state.json").read_text())["global_step"] == 3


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
