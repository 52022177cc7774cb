"""VQA records and GT rows of one query, in both settings (spec §3-4).

Records are plain dicts in the released key order (``image``, ``image_id``,
``query_object``, ``conversations``). Train and val records carry the ``gpt``
turn; test records never do, because nothing a reasoner reads may hold the answer.
"""

from __future__ import annotations

import random
from collections.abc import Mapping
from typing import Any

from unograsp.traces import NLP_SYSTEM_PROMPT, QUESTION_TEMPLATES, human_turn, som_system_prompt, write_nlp, write_som


def image_name(image_id: int) -> str:
    """'image_000123.png'."""
    return f"image_{image_id:06d}.png"


def template_index(seed: int, scene_id: str, view_id: int, target: int) -> int:
    """The question template of one query, from the build seed alone.

    Seeding per query (a string seed hashes deterministically) keeps the choice
    independent of worker count and processing order.
    """
    return random.Random(f"{seed}|{scene_id}|{view_id}|{target}").randrange(len(QUESTION_TEMPLATES))


def _record(folder: str, image_id: int, target: int, system: str, human: str, gpt: str | None) -> dict[str, Any]:
    conv = [{"from": "system", "value": system}, {"from": "human", "value": human}]
    if gpt is not None:
        conv.append({"from": "gpt", "value": gpt})
    return {"image": [f"{folder}/{image_name(image_id)}"], "image_id": image_id, "query_object": target,
            "conversations": conv}


def som_record(image_id: int, query, template: int, relations: Mapping, style: str,
               with_answer: bool, think: bool = True) -> dict[str, Any]:
    """One SoM record; `think=False` is the answer-only (SFT baseline) variant."""
    gpt = write_som(query.paths, relations, style=style, think=think) if with_answer else None
    return _record("images_som", image_id, query.target, som_system_prompt(style),
                   human_turn(f"object {query.target}", template), gpt)


def nlp_record(image_id: int, query, template: int, relations: Mapping,
               names: Mapping[int, tuple[str, tuple[int, int]]], with_answer: bool,
               think: bool = True) -> dict[str, Any]:
    """One NLP record: the target is named, objects are referred to by name and label point."""
    gpt = write_nlp(query.paths, relations, names, think=think) if with_answer else None
    return _record("images", image_id, query.target, NLP_SYSTEM_PROMPT,
                   human_turn(names[query.target][0], template), gpt)
