"""The ONE writer and parser of ``<think>``/``<answer>`` text (spec §3, §5).

Evaluation, the benchmark builder, reasoners and training rewards all call
these functions, so what is written and what is scored can never disagree.
"""

from unograsp.traces.parse import (
    PROTOCOLS,
    ParsedOutput,
    format_ok,
    nlp_reader,
    parse_nlp,
    parse_som,
    point_id,
)
# The prompts and the writers are loaded on first use: evaluation, which only parses,
# then does not pay for them at start-up.
_LAZY = {
    **dict.fromkeys(("NLP_SYSTEM_PROMPT", "QUESTION_TEMPLATES", "SOM_SYSTEM_PROMPT", "STYLE_INSERTS", "STYLES",
                     "add_image_token", "human_turn", "question", "som_system_prompt", "strip_image_token"),
                    "unograsp.traces.prompts"),
    **dict.fromkeys(("RelationInfo", "degree_word", "write_nlp", "write_som"), "unograsp.traces.write"),
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = [
    "NLP_SYSTEM_PROMPT",
    "PROTOCOLS",
    "QUESTION_TEMPLATES",
    "SOM_SYSTEM_PROMPT",
    "STYLES",
    "STYLE_INSERTS",
    "add_image_token",
    "ParsedOutput",
    "RelationInfo",
    "degree_word",
    "format_ok",
    "human_turn",
    "nlp_reader",
    "parse_nlp",
    "parse_som",
    "point_id",
    "question",
    "som_system_prompt",
    "strip_image_token",
    "write_nlp",
    "write_som",
]
