"""Training recipes: one flat YAML mapping, our keys plus TRL trainer options.

A recipe key is either one of :data:`OWN_KEYS` (data, model, LoRA and
end-of-run evaluation settings, documented below and in docs/TRAINING.md) or a
field of TRL's ``SFTConfig`` / ``GRPOConfig`` (passed through untouched).
Anything else is a :class:`~unograsp.errors.UsageError` naming the key, both
in the file and in ``--key value`` overrides. An override is typed by the
recipe's value for that key (bool, int, float, str, list); a key the recipe
does not set is read as YAML (``--max_steps 2`` -> 2, ``--eval_limit null``).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError, require
from unograsp.reasoners.frames import QWEN_MAX_PIXELS, QWEN_MIN_PIXELS

MODES = ("sft", "grpo")
RECIPES_DIR = Path(__file__).parent / "recipes"
DEEPSPEED_DIR = Path(__file__).parent / "deepspeed"

# key -> (default, meaning). Defaults apply when a recipe leaves the key out.
OWN_KEYS: dict[str, tuple[Any, str]] = {
    "model_name_or_path": (None, "base model folder or hub id (SFT output for GRPO)"),
    "bench": (None, "built benchmark folder (spec §4 layout)"),
    "setting": ("som", "som or nlp"),
    "train_split": ("train", "split trained on"),
    "style": ("none", "SoM reasoning style: reads {split}_som_{style}.jsonl unless none"),
    "answer_only": (False, "SFT on {split}_{setting}_answer_only.jsonl (the answer-only baseline, no think)"),
    "train_limit": (None, "keep the first N training records (smoke runs)"),
    "min_pixels": (QWEN_MIN_PIXELS, "processor min pixels (same as inference)"),
    "max_pixels": (QWEN_MAX_PIXELS, "processor max pixels (same as inference)"),
    "point_frame": ("resized", "NLP coordinates the model speaks: resized (Qwen's frame) or original"),
    "model_dtype": (None, "weights dtype: bfloat16 or float32; null = float32 master weights (bf16 runs autocast)"),
    "attn_implementation": (None, "sdpa, flash_attention_2 or null (transformers' default)"),
    "freeze_vision": (True, "freeze the vision tower (model.model.visual)"),
    "use_lora": (False, "train LoRA adapters (peft) instead of all language-model weights"),
    "lora_r": (16, "LoRA rank"),
    "lora_alpha": (32, "LoRA alpha"),
    "lora_dropout": (0.05, "LoRA dropout"),
    "lora_target_modules": (["q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj"],
                            "LoRA target module names (none inside the vision tower while freeze_vision is on)"),
    "merge_lora": (True, "LoRA runs: also write base + adapter merged into output_dir/merged (GRPO's start)"),
    "reward_protocol": ("official", "GRPO: parser protocol of the rewards (official or strict)"),
    "eval_at_end": (True, "generate on eval_split after training and score it with unograsp eval's evaluator"),
    "eval_split": ("val", "split evaluated at the end"),
    "eval_limit": (None, "evaluate the first N records only"),
    "eval_max_new_tokens": (1024, "generation budget of the end-of-run evaluation"),
    "eval_batch_size": (4, "generation batch size of the end-of-run evaluation"),
}

# Paper recipe keys TRL spells differently (warmup ratio is warmup_steps < 1 in transformers 5).
ALIASES = {"warmup_ratio": "warmup_steps", "resume": "resume_from_checkpoint"}


def trainer_config_class(mode: str):
    """TRL's config dataclass of a mode."""
    if mode not in MODES:
        raise UsageError(f"mode must be sft or grpo, got {mode!r}")
    trl = require("trl", "train")
    return trl.SFTConfig if mode == "sft" else trl.GRPOConfig


def trainer_fields(mode: str) -> set[str]:
    """Names of the trainer config's fields (the keys passed through to TRL)."""
    return {f.name for f in dataclasses.fields(trainer_config_class(mode)) if f.init}


# Where the trainer config classes are defined, relative to their installed packages: read as
# source (not imported) so recipe keys are checked in milliseconds, before torch loads.
_CONFIG_SOURCES = {"sft": (("trl", "trainer/sft_config.py", "SFTConfig"),),
                   "grpo": (("trl", "trainer/grpo_config.py", "GRPOConfig"),)}
_BASE_SOURCES = (("trl", "trainer/base_config.py"), ("transformers", "training_args.py"))


def _source_fields(path: Path) -> dict[str, tuple[list[str], set[str]]]:
    """Per class in a source file: (base class names, names of its init dataclass fields)."""
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = {}
    for node in tree.body:
        if not isinstance(node, ast.ClassDef):
            continue
        names = set()
        for item in node.body:
            if not (isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name)):
                continue
            if "ClassVar" in ast.unparse(item.annotation):
                continue
            value = item.value
            if (isinstance(value, ast.Call) and any(k.arg == "init" and isinstance(k.value, ast.Constant)
                                                    and k.value.value is False for k in value.keywords)):
                continue  # field(init=False): not a constructor argument
            names.add(item.target.id)
        out[node.name] = ([ast.unparse(b).split(".")[-1] for b in node.bases], names)
    return out


def fast_trainer_fields(mode: str) -> set[str]:
    """The trainer config's field names read from TRL's and transformers' source, without importing them.

    Importing TRL loads torch (seconds); a typo in a recipe is found before
    that. Falls back to :func:`trainer_fields` (the import) when the sources
    are not where this expects them.
    """
    import importlib.util

    if mode not in MODES:
        raise UsageError(f"mode must be sft or grpo, got {mode!r}")
    try:
        classes: dict[str, tuple[list[str], set[str]]] = {}
        for pkg, rel, *_ in (*_CONFIG_SOURCES[mode], *_BASE_SOURCES):
            spec = importlib.util.find_spec(pkg)  # the top-level package only: nothing is imported
            root = Path(next(iter(spec.submodule_search_locations)))
            classes.update(_source_fields(root / rel))
        fields, todo, seen = set(), [_CONFIG_SOURCES[mode][0][2]], set()
        while todo:
            name = todo.pop()
            if name in seen or name not in classes:
                continue
            seen.add(name)
            bases, names = classes[name]
            fields |= names
            todo.extend(bases)
        if "TrainingArguments" in seen and {"output_dir", "learning_rate"} <= fields:
            return fields
    except (ImportError, AttributeError, TypeError, OSError, SyntaxError, ValueError, StopIteration):
        pass
    return trainer_fields(mode)


def load_recipe(path: str | Path) -> dict[str, Any]:
    """A recipe file as a flat dict (aliases resolved)."""
    yaml = require("yaml", "train")
    p = Path(path)
    if not p.is_file() and (RECIPES_DIR / p.name).is_file() and not p.parent.name:
        p = RECIPES_DIR / p.name  # bare names refer to the shipped recipes
    if p.is_dir():
        raise UsageError(f"--config {path}: is a folder, expected a recipe YAML file")
    if not p.is_file():
        shipped = ", ".join(sorted(q.name for q in RECIPES_DIR.glob("*.yaml")))
        raise UsageError(f"--config {path}: no such file (shipped recipes: {shipped})")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
    except OSError as exc:
        raise UsageError(f"--config {path}: cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise UsageError(f"--config {path}: not UTF-8 text (byte {exc.start})") from None
    except yaml.YAMLError as exc:
        raise UsageError(f"{path}: not YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise UsageError(f"{path}: a recipe is a mapping of key: value")
    return {ALIASES.get(k, k): v for k, v in data.items()}


def _typed(key: str, text: str, like: Any) -> Any:
    """``text`` as the type of ``like`` (the recipe's value), else as YAML."""
    import yaml

    try:
        if isinstance(like, bool):
            low = text.strip().lower()
            if low in ("true", "1", "yes", "on"):
                return True
            if low in ("false", "0", "no", "off"):
                return False
            raise ValueError(text)
        if isinstance(like, int):
            return int(text)
        if isinstance(like, float):
            return float(text)
        if isinstance(like, str):
            return text
        value = yaml.safe_load(text)
    except (ValueError, yaml.YAMLError):
        raise UsageError(f"--{key}: {text!r} is not a {type(like).__name__}") from None
    if isinstance(like, (list, dict)) and value is not None and not isinstance(value, type(like)):
        raise UsageError(f"--{key}: expected a YAML {type(like).__name__}, got {text!r}")
    return value


def parse_overrides(argv: list[str]) -> dict[str, str]:
    """``["--key", "value", "--flag=v"]`` -> ``{"key": "value", "flag": "v"}`` (raw strings)."""
    out: dict[str, str] = {}
    i = 0
    while i < len(argv):
        arg = argv[i]
        if not arg.startswith("--") or len(arg) == 2:
            raise UsageError(f"expected --key value, got {arg!r}")
        key, eq, value = arg[2:].partition("=")
        if not eq:
            if i + 1 >= len(argv) or argv[i + 1].startswith("--"):
                raise UsageError(f"--{key} needs a value")
            value = argv[i + 1]
            i += 1
        out[key.replace("-", "_")] = value
        i += 1
    return out


def resolve(mode: str, recipe: dict[str, Any], overrides: dict[str, str] | None = None) -> dict[str, Any]:
    """Defaults + recipe + typed overrides, every key checked.

    Args:
        mode: "sft" or "grpo".
        recipe: The recipe's mapping.
        overrides: Raw ``--key value`` strings.

    Returns:
        The flat resolved configuration.
    """
    allowed = fast_trainer_fields(mode) | set(OWN_KEYS)
    cfg = {k: d for k, (d, _) in OWN_KEYS.items()}
    for key, value in recipe.items():
        if key not in allowed:
            raise UsageError(f"unknown recipe key {key!r} (not an {mode} option; see docs/TRAINING.md)")
        cfg[key] = value
    for raw_key, text in (overrides or {}).items():
        key = ALIASES.get(raw_key, raw_key)
        if key not in allowed:
            raise UsageError(f"unknown option --{raw_key} (not a recipe key or {mode} option)")
        cfg[key] = _typed(raw_key, text, cfg.get(key))
    for key in ("model_name_or_path", "bench", "output_dir"):
        if not cfg.get(key):
            raise UsageError(f"recipe sets no {key} (add it to the YAML or pass --{key})")
    if cfg.get("deepspeed"):
        cfg["deepspeed"] = deepspeed_path(cfg["deepspeed"])
    return cfg


def _looks_like_path(value: str) -> bool:
    """A local path rather than a hub id (``org/name``): absolute, relative, home, or deeper than org/name."""
    return value.startswith(("/", "./", "../", "~")) or value.count("/") > 1 or Path(value).exists()


def check_paths(cfg: dict[str, Any]) -> None:
    """The recipe's files and folders, checked before torch is imported and any work starts.

    Raises:
        UsageError: a missing model folder or bench, or an output_dir that cannot be written.
    """
    from unograsp.errors import check_folder, writable_folder

    model = str(cfg["model_name_or_path"])
    if _looks_like_path(model):
        check_folder(os.path.expanduser(model), "--model_name_or_path")
    check_folder(cfg["bench"], "--bench")
    from unograsp.runs import check_disjoint

    # Checkpoints and eval files go to output_dir: never into the bench or the model they read.
    check_disjoint([("--output_dir", cfg["output_dir"])],
                   [("--bench", cfg["bench"]),
                    ("--model_name_or_path", os.path.expanduser(model) if _looks_like_path(model) else None)])
    writable_folder(cfg["output_dir"], "--output_dir", create=False)


def deepspeed_path(value: Any) -> Any:
    """A DeepSpeed config path; a bare shipped name (``zero3.json``) means the one in this package.

    A dict (an inline DeepSpeed config) is passed through unchanged.
    """
    if isinstance(value, dict):
        return value
    p = Path(str(value))
    if p.is_file():
        return str(p)
    if not p.parent.name and (DEEPSPEED_DIR / p.name).is_file():
        return str(DEEPSPEED_DIR / p.name)
    shipped = ", ".join(sorted(q.name for q in DEEPSPEED_DIR.glob("*.json")))
    raise UsageError(f"--deepspeed: no such file {value} (shipped: {shipped})")


def split(mode: str, cfg: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(our settings, trainer-config keyword arguments) of a resolved config."""
    fields = trainer_fields(mode)
    own = {k: v for k, v in cfg.items() if k in OWN_KEYS}
    trainer = {k: v for k, v in cfg.items() if k in fields and k not in OWN_KEYS}
    return own, trainer


__all__ = ["MODES", "OWN_KEYS", "ALIASES", "RECIPES_DIR", "DEEPSPEED_DIR", "check_paths", "deepspeed_path",
           "fast_trainer_fields", "load_recipe",
           "parse_overrides", "resolve", "split", "trainer_fields", "trainer_config_class"]
