"""Prompt text of the two settings, byte-exact to spec §3.

Everything here is a constant or a tiny pure function: the benchmark builder,
the reasoners and the training data all take their prompts from this module so
that a trained model sees exactly the text it is evaluated with.
"""

from __future__ import annotations

STYLES = ("none", "ratio_only", "degree_only", "point_only", "ratio_point", "ratio_point_short")

QUESTION_TEMPLATES = (
    "Which object must be removed first to grasp {target}?",
    "I want to grasp {target}. What should I remove first?",
    "To pick up {target}, which object is blocking it?",
    "What is the first object I need to grasp to reach {target}?",
    "To grasp {target}, which object is on top of it?",
    "What is the top object that occludes {target}?",
    "What object should be removed before grasping {target}?",
    "Tell me the top-most object that blocks access to {target}.",
    "Before I grasp {target}, what must be removed?",
    "Identify the object occluding {target}.",
)

SOM_SYSTEM_PROMPT = (
    "You are an assistant for robotic grasp planning. When asked which object must be removed "
    "first to grasp a specific object:\n\n"
    "- If the target object is not occluded, return the target object's ID itself.\n"
    "- If the object has one occlusion path, reason step-by-step along that path and end with "
    "the top-most object that must be removed first.\n"
    "- If the object has multiple occlusion paths, reason step-by-step for each path separately. "
    "In the <answer>...</answer> tag, output ALL distinct top-most objects as a JSON list.\n\n"
    "Use <think>...</think> tags for your reasoning, and put ONLY the final object IDs in "
    "<answer>...</answer>."
)

_RATIO_POINT_INSERT = (
    "include the occlusion ratio and contact point using (x,y) coordinates for each occlusion "
    "relation when available"
)

# The sentence each style splices into the base prompt (spec §3 table).
STYLE_INSERTS = {
    "none": None,
    "ratio_only": "include the occlusion ratio for each occlusion relation when available",
    "degree_only": (
        "describe each occlusion using natural-language severity terms such as slightly, "
        "partially, mostly, or heavily"
    ),
    "point_only": (
        "include the contact point using (x,y) coordinates for each occlusion relation when "
        "available"
    ),
    "ratio_point": _RATIO_POINT_INSERT,
    "ratio_point_short": _RATIO_POINT_INSERT,
}

_INSERT_ANCHOR = "reason step-by-step along that path and end with the "

NLP_SYSTEM_PROMPT = (
    "You are an assistant specialized in robotic grasp planning based on occlusion reasoning. "
    "When asked which object must be removed first to grasp a specific target object in a "
    "single image:\n\n"
    "- If the target object is not occluded, return the target object's name/description and "
    "its coordinates.\n"
    "- If the target object has one occlusion path, reason step-by-step along that path, include "
    "the occlusion ratio for each occlusion relation when available, and end with the top-most "
    "object that must be removed first. Each reasoning step must reference objects with explicit "
    "(x,y) coordinates.\n"
    "- If the target object has multiple occlusion paths, reason step by step for each path "
    "separately, and include all distinct top-most occluding objects in the final answer.\n"
    "- All reasoning must be enclosed within a single pair of <think>...</think> tags.\n"
    "- The final answer must be enclosed in <answer>...</answer> tags and formatted strictly as:\n"
    "  <answer>[<points x y>object name</points>, ...]</answer>\n"
)


def check_style(style: str) -> str:
    """Return ``style`` unchanged, or raise ValueError naming the valid styles."""
    if style not in STYLES:
        raise ValueError(f"unknown trace style {style!r}; expected one of {', '.join(STYLES)}")
    return style


def som_system_prompt(style: str = "none") -> str:
    """The SoM system prompt for one reasoning style.

    Args:
        style: one of ``STYLES``; ``"none"`` gives the base form.

    Returns:
        The base prompt with ``reason step-by-step along that path and end with the``
        replaced by ``reason step-by-step along that path, <INSERT>, and end with the``.

    Raises:
        ValueError: for an unknown style.
    """
    insert = STYLE_INSERTS[check_style(style)]
    if insert is None:
        return SOM_SYSTEM_PROMPT
    replacement = f"reason step-by-step along that path, {insert}, and end with the "
    return SOM_SYSTEM_PROMPT.replace(_INSERT_ANCHOR, replacement, 1)


def question(target_text: str, template_index: int) -> str:
    """Question number ``template_index`` (0-based, 0..9) about ``target_text``.

    Args:
        target_text: ``"object N"`` in SoM, the object's name in NLP.
        template_index: index into ``QUESTION_TEMPLATES``; other values raise IndexError.
    """
    if not 0 <= template_index < len(QUESTION_TEMPLATES):
        raise IndexError(f"template_index {template_index} outside 0..{len(QUESTION_TEMPLATES) - 1}")
    # str.replace, not str.format: a name holding braces must not be interpreted.
    return QUESTION_TEMPLATES[template_index].replace("{target}", target_text)


IMAGE_TOKEN = "<image>"


def add_image_token(question_text: str) -> str:
    """The human turn of a question: ``"<image>\\n" + question`` (the released records' form)."""
    return IMAGE_TOKEN + "\n" + question_text


def strip_image_token(human: str) -> str:
    """The question of a human turn: a leading ``<image>`` and the newlines after it removed.

    The inverse of :func:`add_image_token`; text without the token is returned as it is.
    """
    return human[len(IMAGE_TOKEN):].lstrip("\n") if human.startswith(IMAGE_TOKEN) else human


def human_turn(target_text: str, template_index: int) -> str:
    """The human turn of a VQA record: ``"<image>\\n" + question``."""
    return add_image_token(question(target_text, template_index))
