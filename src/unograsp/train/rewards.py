"""GRPO rewards (spec §6): ``r = l_fmt * r_fmt + l_task * r_task``.

- ``r_fmt`` in {0, 1}: think and answer present and closed (``traces.format_ok``).
- ``r_task = |F_pred ∩ F_gt| / |F_pred ∪ F_gt|``: set IoU of the parsed answer
  and the ground-truth top objects (0 when the union is empty).
- ``path_reward = 1 - MP_NED`` of the parsed paths: for analysis, not in the recipe.

Every text is parsed by ``unograsp.traces`` (``parse_som``, ``parse_nlp``,
``format_ok``), the functions the evaluator calls, so a reward and a score
can never disagree. In NLP the answer points go back to original-image pixels
(``point_scale`` column, see ``train.data``) and are turned into ids through
the image's instance map.

All functions follow TRL's signature ``f(completions, **columns) -> list[float]``;
the dataset columns ``setting``, ``query_object``, ``top_objects``,
``occlusion_paths``, ``annotation`` and ``point_scale`` ride along as keyword
lists. The paper gives no weight values; we use ``l_fmt = l_task = 1.0``
(TRL's equal ``reward_weights``), so ``r`` lies in [0, 2].
"""

from __future__ import annotations

from typing import Any, Sequence

from unograsp.unobench.masks import MaskLoader

DEFAULT_WEIGHTS = {"format": 1.0, "task": 1.0}
_MAPS = MaskLoader(max_cached=64)


def completion_text(completion: Any) -> str:
    """The text of a completion: a string, or TRL's list of messages (content str or parts)."""
    if isinstance(completion, str):
        return completion
    if isinstance(completion, dict):
        completion = [completion]
    parts = []
    for message in completion or []:
        content = message.get("content", "") if isinstance(message, dict) else message
        if isinstance(content, str):
            parts.append(content)
        else:
            parts.extend(p.get("text") or "" for p in content if isinstance(p, dict))
    return "".join(parts)


def _instance_map(path: str):
    """Instance maps are re-read for every completion of a group: the shared loader keeps a few."""
    imap = _MAPS.load(path)
    if imap is None:  # a training column naming a map that is not there is a broken bench
        raise FileNotFoundError(_MAPS.missing[str(path)])
    return imap


def parse(text: str, setting: str, query_object: int, annotation: str | None = None,
          point_scale: Sequence[float] | None = None, protocol: str = "official"):
    """Parse one completion with the evaluator's parser.

    Args:
        text: The completion text.
        setting: "som" or "nlp".
        query_object: The target id.
        annotation: NLP: path of the image's instance map (``.npy``).
        point_scale: NLP: (sx, sy) that maps the model's points to original pixels.
        protocol: "official" or "strict", as in ``unograsp eval``.

    Returns:
        ``traces.ParsedOutput``.
    """
    from unograsp import traces

    if setting == "som":
        return traces.parse_som(text, int(query_object), protocol=protocol)
    if setting != "nlp":
        raise ValueError(f"unknown setting {setting!r}")
    return traces.parse_nlp(to_original(text, point_scale), int(query_object), _instance_map(annotation),
                            protocol=protocol)


def to_original(text: str, point_scale: Sequence[float] | None) -> str:
    """The completion with its points scaled by ``point_scale`` (sx, sy) back to original pixels."""
    sx, sy = (point_scale or (1.0, 1.0))[:2]
    if (sx, sy) == (1.0, 1.0):
        return text
    from unograsp.reasoners.frames import map_points

    return map_points(text, lambda x, y: (x * sx, y * sy))


def set_iou(pred: Sequence[int], gt: Sequence[int]) -> float:
    """|P ∩ G| / |P ∪ G| over sets; 0 when both are empty."""
    p, g = set(pred), set(gt)
    union = p | g
    return len(p & g) / len(union) if union else 0.0


def _column(columns: dict[str, Any], name: str, n: int, default: Any = None) -> list[Any]:
    value = columns.get(name)
    return [default] * n if value is None else list(value)


def _parsed(completions: list, columns: dict[str, Any], protocol: str):
    n = len(completions)
    settings = _column(columns, "setting", n, "som")
    targets = _column(columns, "query_object", n)
    annotations = _column(columns, "annotation", n)
    scales = _column(columns, "point_scale", n)
    for i, completion in enumerate(completions):
        yield i, parse(completion_text(completion), settings[i], targets[i], annotations[i], scales[i], protocol)


def format_reward(completions: list, **columns: Any) -> list[float]:
    """r_fmt: 1.0 when think and answer are present and closed, else 0.0."""
    from unograsp.traces import format_ok

    return [1.0 if format_ok(completion_text(c)) else 0.0 for c in completions]


def task_reward(completions: list, protocol: str = "official", **columns: Any) -> list[float]:
    """r_task: set IoU of the parsed answer and the ``top_objects`` column."""
    tops = _column(columns, "top_objects", len(completions))
    return [set_iou(p.answer, tops[i]) for i, p in _parsed(completions, columns, protocol)]


def path_reward(completions: list, protocol: str = "official", **columns: Any) -> list[float]:
    """1 - MP_NED of the parsed paths against ``occlusion_paths`` (post-hoc analysis)."""
    from unograsp.evaluation.metrics import mp_ned

    gts = _column(columns, "occlusion_paths", len(completions))
    return [1.0 - mp_ned(p.paths, gts[i]) for i, p in _parsed(completions, columns, protocol)]


def combined_reward(completions: list, weights: dict[str, float] | None = None, **columns: Any) -> list[float]:
    """r = l_fmt * r_fmt + l_task * r_task with ``weights`` {"format", "task"} (default 1.0 each)."""
    w = {**DEFAULT_WEIGHTS, **(weights or {})}
    fmt = format_reward(completions, **columns)
    task = task_reward(completions, **columns)
    return [w["format"] * f + w["task"] * t for f, t in zip(fmt, task)]


def make_task_reward(protocol: str):
    """``task_reward`` bound to a parsing protocol, named for TRL's logs."""

    def task(completions: list, **columns: Any) -> list[float]:
        return task_reward(completions, protocol=protocol, **columns)

    task.__name__ = "task_reward"
    return task


__all__ = ["format_reward", "task_reward", "path_reward", "combined_reward", "make_task_reward",
           "completion_text", "parse", "set_iou", "to_original", "DEFAULT_WEIGHTS"]
