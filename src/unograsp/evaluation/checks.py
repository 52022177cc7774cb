"""Why a prediction file cannot be scored against a GT file: the wrong setting, or nothing that matches.

Each check names the files and the likely mistake (swapped files, another
split, the other setting) in one line, so ``unograsp eval`` can refuse
before it prints a table of zeros.
"""

from __future__ import annotations

import re
from typing import Any

from unograsp.errors import UsageError

_SHAPE_N = 200  # records looked at to tell which setting predictions were made for


def shape_of(record: Any) -> str | None:
    """The setting a prediction record was made for, from its answer's form or its image folder (None: unclear).

    An empty answer ``[]`` reads as SoM: NLP writes nothing between the tags then, SoM-trained models ``[]``.
    """
    if not isinstance(record, dict):
        return None
    if "output" in record and "model_output" not in record:  # a challenge submission
        out = record["output"]
        if isinstance(out, list) and out:
            if all(isinstance(x, int) and not isinstance(x, bool) for x in out):
                return "som"
            if all(isinstance(x, list) and len(x) == 2 for x in out):
                return "nlp"
        return None
    text = record.get("model_output")
    m = re.search(r"<answer>(.*?)</answer>", text, re.S | re.I) if isinstance(text, str) else None
    if m is not None and re.search(r"<points\s", m.group(1), re.I):
        return "nlp"
    if m is not None and re.fullmatch(r"\s*\[[\d\s,]*\]\s*", m.group(1)):
        return "som"
    # An answer of another form (or none): the marked image only SoM records point at.
    image = record.get("image")
    first = image[0] if isinstance(image, list) and image else image
    return "som" if isinstance(first, str) and first.startswith("images_som/") else None


def check_setting(records: list, setting: str, pred: str) -> None:
    """Refuse predictions made for the other setting: they would score 0 without a word.

    Raises:
        UsageError: most recognisable records (of the first few hundred) are of the other setting.
    """
    shapes = [sh for sh in (shape_of(r) for r in records[:_SHAPE_N]) if sh is not None]
    other = "nlp" if setting == "som" else "som"
    if shapes and shapes.count(other) > len(shapes) / 2:
        raise UsageError(f"--pred {pred}: its records are {other.upper()} predictions "
                         f"({shapes.count(other)} of the {len(shapes)} recognised), but the setting is {setting}; "
                         f"pass --setting {other}")


def nothing_scored(results: list[dict[str, Any]], records: list, pred: str, gt: str,
                   challenge: bool = False) -> str | None:
    """Why nothing could be scored, or None when some prediction matched a GT query.

    Args:
        results: the :func:`~unograsp.evaluation.evaluate.evaluate` results (the first is looked at).
        records: the prediction records as read.
        pred, gt: the files, as the user named them.
        challenge: the records are a challenge submission (no ``model_output``).
    """
    res = results[0]
    n = len(records)
    looks_gt = n and all(isinstance(r, dict) and "occlusion_paths" in r for r in records[:50])
    if looks_gt or (n and not challenge and not any("model_output" in r for r in records)):
        hint = "it looks like a GT file: are --pred and --gt swapped?" if looks_gt else "is it a prediction file?"
        return f"no record in --pred {pred} has a model_output; {hint}"
    if res["coverage"]["predicted"]:
        return None
    if n == 0:
        why = f"--pred {pred} holds no prediction records"
    else:
        why = f"none of the {n} records in --pred {pred} matches a GT query of --gt {gt}"
    hint = "; check that both files are of the same split (or --pred and --gt are not swapped)"
    if res["unknown_predictions"] == 0 and res["invalid_records"]:
        hint = f"; {res['invalid_records']} records lack an image id or query_object" + hint
    return why + hint
