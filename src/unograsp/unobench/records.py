"""The VQA record of a UNOBench folder (spec §3-4): its type, and how the builder writes one.

On disk a record is a dict in the released key order of its setting (SoM:
``image``, ``image_id``, ``query_object``, ``conversations``; NLP: ``image``,
``conversations``, ``image_id``, ``query_object``, as the released files
have them) whose human turn is ``<image>\\n`` plus the question.
:class:`Record` is the same record with the turns taken apart: the question
without ``<image>`` and the answer (the ``gpt`` turn) or None.
Train and val records carry the answer; test records never do, because
nothing a reasoner reads may hold it.
"""

from __future__ import annotations

import random
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from unograsp.traces import (NLP_SYSTEM_PROMPT, QUESTION_TEMPLATES, add_image_token, question, som_system_prompt,
                             strip_image_token, write_nlp, write_som)
from unograsp.unobench.layout import image_file, record_folder


#: Key order of a record line per setting, as in the released files.
KEY_ORDER = {"som": ("image", "image_id", "query_object", "conversations"),
             "nlp": ("image", "conversations", "image_id", "query_object")}


@dataclass(frozen=True)
class Record:
    """One VQA record.

    Attributes:
        image: the image path relative to the benchmark root ('images_som/image_000123.png').
        image_id: the benchmark image id.
        query_object: the target's instance id.
        system: the system turn.
        question: the human turn without its ``<image>`` token.
        answer: the ``gpt`` turn (the gold trace), or None (test records).
    """

    image: str
    image_id: int
    query_object: int
    system: str
    question: str
    answer: str | None = None

    @property
    def human(self) -> str:
        """The human turn as stored: ``<image>\\n`` + question."""
        return add_image_token(self.question)

    def to_dict(self, setting: str = "som") -> dict[str, Any]:
        """The record as written to a ``.jsonl`` file, in the released key order of ``setting``."""
        conv = [{"from": "system", "value": self.system}, {"from": "human", "value": self.human}]
        if self.answer is not None:
            conv.append({"from": "gpt", "value": self.answer})
        d = {"image": [self.image], "image_id": self.image_id, "query_object": self.query_object,
             "conversations": conv}
        return {k: d[k] for k in KEY_ORDER[setting]}

    @classmethod
    def from_dict(cls, rec: Mapping[str, Any]) -> "Record":
        """A record read from a ``.jsonl`` line (the first turn of each role counts).

        Raises:
            KeyError, TypeError, ValueError: the dict is not a VQA record.
        """
        turns: dict[str, str] = {}
        for turn in rec["conversations"]:
            turns.setdefault(str(turn.get("from", "")), str(turn.get("value", "")))
        images = rec["image"]
        image = images[0] if isinstance(images, list) else images
        return cls(str(image), int(rec["image_id"]), int(rec["query_object"]), turns.get("system", ""),
                   strip_image_token(turns.get("human", "")), turns.get("gpt"))


def template_index(seed: int, scene_id: str, view_id: int, target: int) -> int:
    """The question template of one query, from the build seed alone.

    Seeding per query (a string seed hashes deterministically) keeps the choice
    independent of worker count and processing order.
    """
    return random.Random(f"{seed}|{scene_id}|{view_id}|{target}").randrange(len(QUESTION_TEMPLATES))


def som_record(image_id: int, query, template: int, relations: Mapping, style: str,
               with_answer: bool, think: bool = True) -> dict[str, Any]:
    """One SoM record (as written); `think=False` is the answer-only (SFT baseline) variant."""
    gpt = write_som(query.paths, relations, style=style, think=think) if with_answer else None
    return Record(image_file(record_folder("som"), image_id), image_id, query.target, som_system_prompt(style),
                  question(f"object {query.target}", template), gpt).to_dict()


def nlp_record(image_id: int, query, template: int, relations: Mapping,
               names: Mapping[int, tuple[str, tuple[int, int]]], with_answer: bool,
               think: bool = True) -> dict[str, Any]:
    """One NLP record (as written): the target is named, objects are referred to by name and label point."""
    gpt = write_nlp(query.paths, relations, names, think=think) if with_answer else None
    return Record(image_file(record_folder("nlp"), image_id), image_id, query.target, NLP_SYSTEM_PROMPT,
                  question(names[query.target][0], template), gpt).to_dict("nlp")
