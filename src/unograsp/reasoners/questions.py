"""What a model reasoner reads off a request's text: the target of a question, the id in "object N", the SoM style."""

from __future__ import annotations

import re
from functools import lru_cache
from typing import TYPE_CHECKING

from unograsp.reasoners.failures import FailedOutput

if TYPE_CHECKING:
    from unograsp.reasoners.base import Request


@lru_cache(maxsize=1)
def _template_patterns() -> list[re.Pattern]:
    from unograsp.traces import QUESTION_TEMPLATES

    out = []
    for t in QUESTION_TEMPLATES:
        head, _, tail = t.partition("{target}")
        out.append(re.compile("^" + re.escape(head) + "(.+?)" + re.escape(tail) + "$", re.S))
    return out


def target_from_question(question: str) -> str | None:
    """The target text of a question written from the spec's templates, or None."""
    from unograsp.traces import strip_image_token

    q = strip_image_token(question.strip()).strip()
    for pat in _template_patterns():
        m = pat.match(q)
        if m:
            return m.group(1).strip()
    return None


_SOM_TARGET = re.compile(r"\bobject\s+(\d+)\b", re.I)


def som_target_id(target_text: str) -> int | None:
    """The id in ``object N``, or None."""
    m = _SOM_TARGET.search(target_text or "")
    return int(m.group(1)) if m else None


def style_from_prompt(system_prompt: str, default: str = "none") -> str:
    """The SoM reasoning style whose system prompt is ``system_prompt`` (default if none matches)."""
    from unograsp.traces import STYLES, som_system_prompt

    for style in STYLES:
        if som_system_prompt(style) == system_prompt:
            return style
    return default


def target_from_name(target_text: str, names: dict[int, tuple[str, tuple[int, int]]]) -> int | None:
    """The id whose name the question uses: exact (case-insensitive), else the closest name."""
    t = target_text.strip().lower()
    for oid, (name, _) in names.items():
        if name.strip().lower() == t:
            return oid
    for oid, (name, _) in names.items():
        if name.strip().lower() in t or t in name.strip().lower():
            return oid
    try:
        from rapidfuzz import fuzz, process
    except ImportError:
        return None
    best = process.extractOne(t, {oid: n.lower() for oid, (n, _) in names.items()}, scorer=fuzz.ratio)
    return int(best[2]) if best and best[1] >= 60 else None


def request_target(req: Request) -> int | FailedOutput:
    """The target id a perception reasoner answers for, or a :class:`FailedOutput` saying why there is none.

    SoM: the id of "object N" in the target text; NLP: the name the user speaks, resolved against the
    image's names (:func:`target_from_name`).
    """
    if req.setting == "som":
        target = som_target_id(req.target_text)
        return FailedOutput(f"no 'object N' in the target {req.target_text!r}") if target is None else target
    target = target_from_name(req.target_text, req.names or {})
    if target is None:
        return FailedOutput(f"target {req.target_text!r} matches no name of image {req.image_id}")
    return target
