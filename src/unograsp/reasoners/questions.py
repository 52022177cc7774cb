"""What a model reasoner reads off a request's text: the target of a question, the id in "object N", the SoM style."""

from __future__ import annotations

import re
from functools import lru_cache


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
