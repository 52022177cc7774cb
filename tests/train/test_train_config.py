"""Recipes, overrides and DeepSpeed configs: every key is a real option, values are the paper's."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from unograsp.errors import UsageError

_HAVE_TRL = importlib.util.find_spec("trl") is not None
needs_trl = pytest.mark.skipif(not _HAVE_TRL, reason="needs trl (pip install 'unograsp[train]')")
TRAIN_DIR = Path(__file__).resolve().parents[2] / "src" / "unograsp" / "train"
REQUIRED = {"model_name_or_path": "m", "bench": "b", "output_dir": "o"}


def _recipes():
    return sorted((TRAIN_DIR / "recipes").glob("*.yaml"))


@needs_trl
@pytest.mark.parametrize("path", _recipes(), ids=lambda p: p.name)
def test_every_recipe_key_is_an_option(path):
    from unograsp.train import config

    mode = path.name.split("_")[0]
    recipe = config.load_recipe(path)
    allowed = config.trainer_fields(mode) | set(config.OWN_KEYS)
    assert set(recipe) <= allowed, set(recipe) - allowed
    cfg = config.resolve(mode, recipe, REQUIRED)
    own, trainer = config.split(mode, cfg)
    assert set(own) | set(trainer) == set(cfg)


# (recipe, key, paper value) from spec §6 and the brief.
PAPER = [
    ("sft_qwen25vl_3b.yaml", "num_train_epochs", 2),
    ("sft_qwen25vl_3b.yaml", "learning_rate", 1e-5),
    ("sft_qwen25vl_3b.yaml", "per_device_train_batch_size", 4),
    ("sft_qwen25vl_3b.yaml", "lr_scheduler_type", "cosine"),
    ("sft_qwen25vl_3b.yaml", "warmup_steps", 0.03),  # ratio: transformers 5 has no warmup_ratio
    ("sft_qwen25vl_3b.yaml", "max_grad_norm", 1.0),
    ("sft_qwen25vl_3b.yaml", "bf16", True),
    ("sft_qwen25vl_3b.yaml", "freeze_vision", True),
    ("sft_qwen25vl_3b.yaml", "max_length", 8192),
    ("sft_qwen25vl_3b.yaml", "completion_only_loss", True),
    ("grpo_qwen25vl_3b.yaml", "num_train_epochs", 1),
    ("grpo_qwen25vl_3b.yaml", "per_device_train_batch_size", 8),
    ("grpo_qwen25vl_3b.yaml", "gradient_accumulation_steps", 2),
    ("grpo_qwen25vl_3b.yaml", "num_generations", 4),
    ("grpo_qwen25vl_3b.yaml", "max_completion_length", 512),
    ("grpo_qwen25vl_3b.yaml", "beta", 0.04),
    ("grpo_qwen25vl_3b.yaml", "loss_type", "grpo"),
    ("grpo_qwen25vl_3b.yaml", "temperature", 1.0),
    ("grpo_qwen25vl_3b.yaml", "top_p", 0.9),
    ("grpo_qwen25vl_3b.yaml", "seed", 42),
    ("grpo_qwen25vl_3b.yaml", "reward_weights", [1.0, 1.0]),
]


@pytest.mark.parametrize("name,key,value", PAPER)
def test_paper_hyperparameters(name, key, value):
    from unograsp.train import config

    assert config.load_recipe(name)[key] == value


# (override key, raw text, expected typed value) against sft_qwen25vl_3b.yaml.
OVERRIDES = [
    ("max_steps", "2", 2),  # not in the recipe: read as YAML
    ("per_device_train_batch_size", "2", 2),  # int like the recipe's value
    ("learning_rate", "2e-5", 2e-5),  # float even without a dot
    ("bf16", "false", False),  # bool words
    ("freeze_vision", "0", False),  # bool digits
    ("setting", "nlp", "nlp"),  # str stays str
    ("lora_target_modules", "[q_proj, v_proj]", ["q_proj", "v_proj"]),  # list as YAML
    ("eval_limit", "null", None),  # None default: YAML null
    ("warmup_ratio", "0.1", 0.1),  # alias of warmup_steps (checked below)
]


@needs_trl
@pytest.mark.parametrize("key,text,expected", OVERRIDES)
def test_override_typing(key, text, expected):
    from unograsp.train import config

    cfg = config.resolve("sft", config.load_recipe("sft_qwen25vl_3b.yaml"), {**REQUIRED, key: text})
    assert cfg[config.ALIASES.get(key, key)] == expected


# (mode, recipe text, overrides, words the one-line error must contain)
ERRORS = [
    ("sft", "learning_rate: 1.0e-5\nnot_a_key: 3\n", {}, "not_a_key"),  # unknown key in the file
    ("sft", "learning_rate: 1.0e-5\n", {"lerning_rate": "1"}, "lerning_rate"),  # misspelt override
    ("sft", "learning_rate: 1.0e-5\n", {"learning_rate": "fast"}, "learning_rate"),  # wrong type
    ("sft", "bf16: true\n", {"bf16": "maybe"}, "bf16"),  # not a bool
    ("grpo", "max_length: 8192\n", {}, "max_length"),  # an SFT-only key in a GRPO recipe
    ("sft", "num_generations: 4\n", {}, "num_generations"),  # a GRPO-only key in an SFT recipe
    ("sft", "- a list\n", {}, "mapping"),  # not a mapping
]


@needs_trl
@pytest.mark.parametrize("mode,text,overrides,needle", ERRORS)
def test_bad_recipes(tmp_path, mode, text, overrides, needle):
    from unograsp.train import config

    path = tmp_path / "r.yaml"
    path.write_text(text)
    with pytest.raises(UsageError, match=needle):
        config.resolve(mode, config.load_recipe(path), {**REQUIRED, **overrides})


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["--max_steps", "2"], {"max_steps": "2"}),  # space separated
        (["--max-steps=2", "--bf16", "false"], {"max_steps": "2", "bf16": "false"}),  # dashes and =
        ([], {}),  # nothing to override
    ],
)
def test_parse_overrides(argv, expected):
    from unograsp.train.config import parse_overrides

    assert parse_overrides(argv) == expected


@pytest.mark.parametrize("argv", [["max_steps", "2"], ["--max_steps"], ["--a", "--b", "1"]])
def test_parse_overrides_rejects(argv):
    from unograsp.train.config import parse_overrides

    with pytest.raises(UsageError):
        parse_overrides(argv)


@needs_trl
def test_cpu_turns_bf16_off(tmp_path):
    import torch

    from unograsp.train import config, runner

    cfg = config.resolve("sft", config.load_recipe("sft_qwen25vl_3b.yaml"), {**REQUIRED, "output_dir": str(tmp_path)})
    args = runner.trainer_args("sft", cfg)
    assert args.bf16 is (torch.cuda.is_available())
    assert args.warmup_steps == 0.03 and args.max_length == 8192


@pytest.mark.parametrize("name,stage", [("zero3.json", 3), ("zero2.json", 2)])
def test_deepspeed_configs(name, stage):
    ds = json.loads((TRAIN_DIR / "deepspeed" / name).read_text())
    assert ds["zero_optimization"]["stage"] == stage
    # "auto" lets the trainer fill batch sizes, clipping and precision from the recipe.
    assert ds["train_micro_batch_size_per_gpu"] == "auto" and ds["bf16"]["enabled"] == "auto"


def test_train_modules_import_without_torch():
    code = ("import sys; import unograsp.commands.train, unograsp.train.config, unograsp.train.rewards, "
            "unograsp.train.data, unograsp.train.sft, unograsp.train.grpo, unograsp.train.checkpoints, "
            "unograsp.train.smoke, unograsp.train.runner, unograsp.train.evaluate, unograsp.train.tiny_qwen; "
            "print(sorted(m for m in ('torch', 'transformers', 'trl') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@needs_trl
@pytest.mark.parametrize("path", _recipes(), ids=lambda p: p.name)
def test_recipes_build_the_real_trainer_config(tmp_path, path):
    # TRL validates values too (e.g. GRPO's generation batch must split into groups of num_generations).
    from unograsp.train import config, runner

    mode = path.name.split("_")[0]
    cfg = config.resolve(mode, config.load_recipe(path), {**REQUIRED, "output_dir": str(tmp_path)})
    args = runner.trainer_args(mode, cfg)
    assert isinstance(args, config.trainer_config_class(mode)) and args.seed == 42


# Keys whose "auto" transformers' DeepSpeed integration fills from the trainer config and the model
# (HfTrainerDeepSpeedConfig.trainer_config_process / _finalize); any other "auto" would reach DeepSpeed raw.
FILLED_BY_TRAINER = {
    "train_micro_batch_size_per_gpu", "train_batch_size", "gradient_accumulation_steps", "gradient_clipping",
    "fp16.enabled", "bf16.enabled", "zero_optimization.reduce_bucket_size",
    "zero_optimization.stage3_prefetch_bucket_size", "zero_optimization.stage3_param_persistence_threshold",
}


def _autos(tree, prefix=""):
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _autos(value, name + ".")
        elif value == "auto":
            yield name


@pytest.mark.parametrize(
    "name,stage,extra",
    [
        ("zero3.json", 3, {"stage3_gather_16bit_weights_on_model_save": True}),  # save_model writes full weights
        ("zero2.json", 2, {"contiguous_gradients": True}),  # GRPO: optimizer and gradients sharded
    ],
)
def test_deepspeed_auto_values_are_filled_by_the_trainer(name, stage, extra):
    ds = json.loads((TRAIN_DIR / "deepspeed" / name).read_text())
    autos = set(_autos(ds))
    assert autos <= FILLED_BY_TRAINER, autos - FILLED_BY_TRAINER
    # Batch sizes, clipping and precision always come from the recipe, never from the JSON.
    assert {"train_micro_batch_size_per_gpu", "gradient_accumulation_steps", "gradient_clipping",
            "bf16.enabled"} <= autos
    assert ds["zero_optimization"]["stage"] == stage
    assert all(ds["zero_optimization"][k] == v for k, v in extra.items())


@needs_trl
@pytest.mark.parametrize(
    "value,expected",
    [
        ("zero3.json", TRAIN_DIR / "deepspeed" / "zero3.json"),  # bare shipped name: the package's file
        (str(TRAIN_DIR / "deepspeed" / "zero2.json"), TRAIN_DIR / "deepspeed" / "zero2.json"),  # a path stays
        ("zero9.json", None),  # unknown: one-line error listing the shipped files
        ("conf/zero3.json", None),  # a missing path is not replaced by the shipped name
    ],
)
def test_deepspeed_option(value, expected):
    from unograsp.train import config

    recipe = config.load_recipe("sft_qwen25vl_3b.yaml")
    if expected is None:
        with pytest.raises(UsageError, match="zero2.json, zero3.json"):
            config.resolve("sft", recipe, {**REQUIRED, "deepspeed": value})
    else:
        assert config.resolve("sft", recipe, {**REQUIRED, "deepspeed": value})["deepspeed"] == str(expected)


# (setting, style, answer_only, file read): the bench files of spec §4 and `unograsp build --style`.
RECORD_FILES = [
    ("som", "none", False, "train_som.jsonl"),  # the plain file, in the build's default style
    ("som", "ratio_only", False, "train_som_ratio_only.jsonl"),  # a reasoning-style ablation
    ("som", "ratio_only", True, "train_som_answer_only.jsonl"),  # answer-only wins over the style
    ("nlp", None, False, "train_nlp.jsonl"),  # NLP
    ("nlp", "none", True, "train_nlp_answer_only.jsonl"),  # NLP answer-only baseline
]


@pytest.mark.parametrize("setting,style,answer_only,name", RECORD_FILES)
def test_records_path(setting, style, answer_only, name):
    from unograsp.train.data import records_path

    assert records_path("B", "train", setting, style, answer_only) == Path("B") / name


def test_missing_style_file_is_a_usage_error(tmp_path):
    from unograsp.train.data import example_rows

    (tmp_path / "train_GT.json").write_text("[]")
    with pytest.raises(UsageError, match="train_som_point_only.jsonl"):
        example_rows(tmp_path, "train", "som", style="point_only")


@needs_trl
@pytest.mark.parametrize("mode", ["sft", "grpo"])
def test_own_keys_do_not_shadow_trainer_options(mode):
    # split() gives an own key to us only; one that TRL also had would silently never reach the trainer.
    from unograsp.train import config

    assert not set(config.OWN_KEYS) & config.trainer_fields(mode)
