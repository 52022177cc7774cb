"""In-context learning as in the paper: three solved train examples before the query.

One example per kind of answer (no obstruction, one path, several paths),
in the query's setting, drawn from the train split with a fixed seed. The
gold traces are written in original-image pixels; each backend maps their
points into its own frame (:mod:`unograsp.reasoners.frames`) before they go
into the conversation, and maps the answer's points back.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

from unograsp.errors import UsageError
from unograsp.reasoners.base import Request

Point = tuple[float, float]
FrameFn = Callable[[str], Callable[[float, float], Point]]  # image path -> original -> model frame

KINDS = ("no obstruction", "one path", "several paths")


@dataclass(frozen=True)
class Example:
    """One solved example: its image, question and gold trace (original pixels)."""

    image_path: str
    question: str
    answer: str
    kind: str


def _kind(gt: dict) -> str:
    if int(gt.get("k_min", 0)) == 0:
        return KINDS[0]
    return KINDS[1] if int(gt.get("num_paths", 1)) == 1 else KINDS[2]


def select_examples(bench: str | Path, setting: str, split: str = "train", seed: int = 0) -> list[Example]:
    """Three examples (no obstruction, one path, several paths) from ``split``.

    Raises:
        UsageError: the split has no records with answers, or lacks a kind.
    """
    from unograsp.unobench import UnoBench, layout

    root = Path(bench)
    rec_name, gt_name = layout.records_name(split, setting), layout.gt_name(split)
    if not (root / rec_name).is_file() or not (root / gt_name).is_file():
        raise UsageError(f"--icl needs {rec_name} and {gt_name} in {root}")
    data = UnoBench(root)
    gt = data.gt_index(split)
    by_kind: dict[str, list[Example]] = {k: [] for k in KINDS}
    from unograsp.runs import inside

    for n, rec in enumerate(data.examples(split, setting), 1):
        row = gt.get((rec.image_id, rec.query_object))
        if rec.answer is None or row is None:
            continue
        # Example images are sent to model servers: one outside the bench is refused, naming its record.
        image = inside(root, rec.image, f"--icl: {rec_name}, record {n}: image")
        by_kind[_kind(row)].append(Example(str(image), rec.question, rec.answer, _kind(row)))
    missing = [k for k, v in by_kind.items() if not v]
    if missing:
        raise UsageError(f"--icl: split {split!r} of {root} has no example with {', '.join(missing)}")
    rng = random.Random(seed)
    return [rng.choice(by_kind[k]) for k in KINDS]


@lru_cache(maxsize=4096)
def image_size(path: str) -> tuple[int, int]:
    """(height, width) of an image file, without decoding the pixels."""
    from PIL import Image

    with Image.open(path) as im:
        return im.height, im.width


def conversation(request: Request, examples: list[Example] | None, frame: FrameFn | None = None,
                 system_suffix: str = "") -> tuple[str, list[dict]]:
    """The system text and the user/assistant turns, in a backend-neutral form.

    Turns are ``{"role": "user"|"assistant", "content": [{"type": "image", "path": P} |
    {"type": "text", "text": T}]}``; ICL examples come first, the query last.
    Example answers have their points mapped with ``frame(image_path)``.
    """
    from unograsp.reasoners.frames import map_points

    turns: list[dict] = []
    for ex in examples or []:
        answer = map_points(ex.answer, frame(ex.image_path)) if frame else ex.answer
        turns.append({"role": "user", "content": [{"type": "image", "path": ex.image_path},
                                                   {"type": "text", "text": ex.question}]})
        turns.append({"role": "assistant", "content": [{"type": "text", "text": answer}]})
    turns.append({"role": "user", "content": [{"type": "image", "path": request.image_path},
                                              {"type": "text", "text": request.question}]})
    system = request.system_prompt + (("\n" + system_suffix) if system_suffix else "")
    return system, turns


def image_paths(turns: list[dict]) -> list[str]:
    """Every image of the turns, in order."""
    return [p["path"] for t in turns for p in t["content"] if p["type"] == "image"]


def cache_prompt(system: str, turns: list[dict], **extra) -> tuple[dict, list[str]]:
    """A cache-key form of a conversation: images become placeholders (their hashes key them)."""
    neutral = [{"role": t["role"], "content": [{"type": "image"} if p["type"] == "image" else p
                                               for p in t["content"]]} for t in turns]
    return {"system": system, "turns": neutral, **extra}, image_paths(turns)
