"""Training datasets from a built benchmark folder (spec §4 layout).

Each VQA record becomes one example in TRL's conversational prompt-completion
form with its image::

    {"prompt": [{"role": "system", "content": SYSTEM},
                {"role": "user", "content": QUESTION}],        # TRL puts the image before QUESTION
     "completion": [{"role": "assistant", "content": TRACE}],
     "images": [PIL.Image],
     "image_id": 123, "query_object": 4, "top_objects": [1, 3], "occlusion_paths": [[1, 4], [3, 4]],
     "setting": "som", "annotation": "BENCH/annotations/image_000123.npy", "point_scale": [1.0, 1.0]}

SFT computes the loss on the completion only; GRPO drops the completion and
hands every other column to the reward functions as keyword arguments.

Coordinates: NLP traces hold pixels of the original image, while Qwen2.5-VL
speaks in pixels of the processor-resized image (sides multiples of 28). With
``point_frame="resized"`` (the default) the targets are rewritten into the
resized frame with the same min/max pixels the reasoner uses at inference, and
``point_scale`` (original / resized, per axis) lets the reward map the model's
points back before reading the instance map, exactly as the reasoner does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from unograsp.errors import UsageError, require
from unograsp.reasoners.frames import QWEN_MAX_PIXELS, QWEN_MIN_PIXELS
from unograsp.unobench import UnoBench, layout
from unograsp.unobench.layout import SETTINGS
POINT_FRAMES = ("resized", "original")
# The same image sizes as inference (spec: one min/max pixels for training, inference and evaluation).
DEFAULT_MIN_PIXELS = QWEN_MIN_PIXELS
DEFAULT_MAX_PIXELS = QWEN_MAX_PIXELS


def _file_style(style: str | None, answer_only: bool) -> str | None:
    """The style part of the records file name: answer-only wins, 'none' means the plain file."""
    if answer_only:
        return layout.ANSWER_ONLY
    return style if style and style != "none" else None


def records_path(bench: str | Path, split: str, setting: str, style: str | None = None,
                 answer_only: bool = False) -> Path:
    """The VQA JSONL of one split: plain, per-style or answer-only (spec §4)."""
    if setting not in SETTINGS:
        raise UsageError(f"setting must be one of {', '.join(SETTINGS)}, got {setting!r}")
    return Path(bench) / layout.records_name(split, setting, _file_style(style, answer_only))


def messages(system: str, question: str) -> list[dict[str, str]]:
    """The prompt messages, shared with inference so a model sees one layout.

    ``question`` comes without the ``<image>`` token: TRL and the processor put
    the image block first in the user turn, as Qwen2.5-VL's template expects.
    """
    return [{"role": "system", "content": system}, {"role": "user", "content": question}]


def resized_hw(height: int, width: int, min_pixels: int, max_pixels: int) -> tuple[int, int]:
    """(h, w) of the Qwen2.5-VL processor's resize (the reasoners' rule)."""
    from unograsp.reasoners.frames import qwen_resized_size

    return qwen_resized_size(height, width, min_pixels=min_pixels, max_pixels=max_pixels)


def example_rows(bench: str | Path, split: str, setting: str, style: str | None = None,
                 answer_only: bool = False, need_completion: bool = True, min_pixels: int = DEFAULT_MIN_PIXELS,
                 max_pixels: int = DEFAULT_MAX_PIXELS, point_frame: str = "resized",
                 limit: int | None = None) -> list[dict[str, Any]]:
    """Plain-dict examples (images as file paths), one per VQA record.

    Args:
        bench: Built benchmark folder.
        split: "train", "val" or "test".
        setting: "som" or "nlp".
        style: SoM reasoning style of the per-style file (None or "none": the plain file).
        answer_only: Read ``{split}_som_answer_only.jsonl`` instead.
        need_completion: Require the ``gpt`` turn (SFT); GRPO and evaluation do not.
        min_pixels: The processor's minimum pixels (same as inference).
        max_pixels: The processor's maximum pixels (same as inference).
        point_frame: "resized" rewrites NLP targets into the processor's frame; "original" keeps them.
        limit: Keep the first ``limit`` records (smoke runs).

    Returns:
        Rows with "prompt", "completion" (when there is a gpt turn), "image" (path) and the reward columns.
    """
    from PIL import Image

    from unograsp.reasoners.frames import map_points, to_resized

    if point_frame not in POINT_FRAMES:
        raise UsageError(f"point_frame must be one of {', '.join(POINT_FRAMES)}, got {point_frame!r}")
    path = records_path(bench, split, setting, style, answer_only)
    bench = UnoBench(bench)
    gt = bench.gt_index(split)
    rows = []
    for n, rec in enumerate(bench.examples(split, setting, _file_style(style, answer_only))[:limit], 1):
        where = f"{path}:{n}"
        gpt = rec.answer
        if need_completion and gpt is None:
            raise UsageError(f"{where}: record has no gpt turn (test records cannot be used for SFT)")
        image_id, target = rec.image_id, rec.query_object
        key = (image_id, target)
        if key not in gt:
            raise UsageError(f"{where}: image {image_id} object {target} is not in {layout.gt_name(split)}")
        from unograsp.runs import inside

        image_path = inside(bench.root, rec.image, f"{where}: image")  # a record's image stays in its bench
        if not image_path.is_file():
            raise UsageError(f"{where}: image file missing: {image_path}")
        with Image.open(image_path) as im:
            width, height = im.size
        scale = [1.0, 1.0]
        if setting == "nlp" and point_frame == "resized":
            rh, rw = resized_hw(height, width, min_pixels, max_pixels)
            scale = [width / rw, height / rh]
            if gpt is not None:
                gpt = map_points(gpt, to_resized((height, width), (rh, rw)))
        row = {
            "prompt": messages(rec.system, rec.question),
            "image": str(image_path),
            "image_id": image_id,
            "query_object": target,
            "top_objects": [int(t) for t in gt[key]["top_objects"]],
            "occlusion_paths": [[int(i) for i in p] for p in gt[key].get("occlusion_paths", [])],
            "setting": setting,
            "annotation": str(bench.path(layout.ANNOTATIONS, image_id)) if setting == "nlp" else "",
            "point_scale": scale,
        }
        if gpt is not None:
            row["completion"] = [{"role": "assistant", "content": gpt}]
        rows.append(row)
    if not rows:
        raise UsageError(f"{path}: no records")
    return rows


def build_dataset(bench: str | Path, split: str, setting: str, keep_completion: bool = True, **kwargs: Any):
    """A ``datasets.Dataset`` of :func:`example_rows`, images decoded lazily to PIL.

    Args:
        bench: Built benchmark folder.
        split: Split name.
        setting: "som" or "nlp".
        keep_completion: False drops the completion column (GRPO generates its own).
        **kwargs: Passed to :func:`example_rows`.
    """
    datasets = require("datasets", "train")
    kwargs.setdefault("need_completion", keep_completion)
    rows = example_rows(bench, split, setting, **kwargs)
    for row in rows:
        # TRL's multimodal path reads a list column "images"; paths stay paths until a batch needs them.
        row["images"] = [row.pop("image")]
        if not keep_completion:
            row.pop("completion", None)
    ds = datasets.Dataset.from_list(rows)
    return ds.cast_column("images", datasets.Sequence(datasets.Image()))


def recipe_dataset(cfg: dict[str, Any], completion: bool):
    """The training set of a resolved recipe config: with the gold completion (SFT) or without (GRPO)."""
    return build_dataset(
        cfg["bench"], cfg["train_split"], cfg["setting"], keep_completion=completion, need_completion=completion,
        style=cfg.get("style"), answer_only=completion and bool(cfg.get("answer_only")),
        min_pixels=int(cfg["min_pixels"]), max_pixels=int(cfg["max_pixels"]),
        point_frame=cfg.get("point_frame", "resized"), limit=cfg.get("train_limit"))


__all__ = ["build_dataset", "recipe_dataset", "example_rows", "messages", "records_path", "resized_hw",
           "SETTINGS", "POINT_FRAMES", "DEFAULT_MIN_PIXELS", "DEFAULT_MAX_PIXELS"]
