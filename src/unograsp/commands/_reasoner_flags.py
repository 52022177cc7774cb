"""The reasoner flags, shared by ``infer`` and ``robot run``, and the one place they become a spec.

``--model`` .. ``--retries`` are the settings every reasoner may read,
``--set KEY=VALUE`` any other, ``--icl`` its in-context examples;
:func:`from_args` hands them to :func:`unograsp.reasoners.spec.make_spec`,
which checks them against the reasoner's settings.
"""

from __future__ import annotations

import argparse
import math

from unograsp.errors import UsageError
from unograsp.reasoners.spec import ReasonerSpec, make_spec

#: The flags every reasoner may read, as (flag, keyword, type, help); None values are left to the reasoner.
FLAGS = (
    ("--model", "model", str,
     "model folder or id (qwen, vllm, openai, gemini); learned: a model file (default: the shipped one)"),
    ("--style", "style", str, "SoM reasoning style of the answers (geometric, learned, oracle; default: from the prompt)"),
    ("--base-url", "base_url", str, "server URL (openai: e.g. http://localhost:8000/v1; gemini: endpoint)"),
    ("--api-key-env", "api_key_env", str, "environment variable holding the API key"),
    ("--temperature", "temperature", float, "sampling temperature (models; default 0, gemini 0.1)"),
    ("--max-new-tokens", "max_new_tokens", int,
     "generation budget in new tokens (default 8192: long Hard traces fit)"),
    ("--min-pixels", "min_pixels", int, "Qwen processor min_pixels"),
    ("--max-pixels", "max_pixels", int, "Qwen processor max_pixels"),
    ("--rpm", "rpm", float, "API requests per minute (default 60)"),
    ("--retries", "retries", int, "API retries with exponential backoff (default 5)"),
)
KEYWORDS = tuple(f[1] for f in FLAGS)


def add_arguments(p: argparse.ArgumentParser, icl_bench: bool = False) -> None:
    """The reasoner flags (``--model`` .. ``--retries``, ``--set``, ``--icl``), shared by ``infer`` and ``robot run``.

    Args:
        icl_bench: also ``--icl-bench`` (``robot run`` has no bench of its own to take examples from).
    """
    for flag, _, kind, text in FLAGS:
        p.add_argument(flag, type=kind, help=text)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="extra reasoner setting (JSON value or string), repeatable")
    if icl_bench:
        p.add_argument("--icl", action="store_true", help="prepend three train examples (from --icl-bench)")
        p.add_argument("--icl-bench", help="benchmark folder the ICL examples come from")
    else:
        p.add_argument("--icl", action="store_true", help="prepend three train examples (no, one, several paths)")
    p.add_argument("--icl-split", default="train", help="split the ICL examples come from (default train)")


def check_flags(args: argparse.Namespace) -> None:
    """The reasoner flags that can be wrong on their own (ranges), checked before any work."""
    from unograsp.traces import STYLES

    for flag, key, low in (("--retries", "retries", 0), ("--max-new-tokens", "max_new_tokens", 1),
                           ("--min-pixels", "min_pixels", 1), ("--max-pixels", "max_pixels", 1)):
        value = getattr(args, key, None)
        if value is not None and value < low:
            raise UsageError(f"{flag} {value}: must be {low} or more")
    if args.min_pixels and args.max_pixels and args.min_pixels > args.max_pixels:
        raise UsageError(f"--min-pixels {args.min_pixels} is above --max-pixels {args.max_pixels}")
    if args.rpm is not None and not (math.isfinite(args.rpm) and args.rpm > 0):
        raise UsageError(f"--rpm {args.rpm}: must be a positive number of requests per minute")
    if args.temperature is not None and not (math.isfinite(args.temperature) and args.temperature >= 0):
        raise UsageError(f"--temperature {args.temperature}: must be 0 or more")
    if args.style is not None and args.style not in (*STYLES, "auto"):
        raise UsageError(f"--style {args.style!r}: choose one of {', '.join(STYLES)} or auto")


def input_paths(args: argparse.Namespace) -> list[tuple[str, str]]:
    """The reasoner flags that name files or folders on this machine (for the output-overlap check)."""
    from pathlib import Path

    found = []
    for flag, key in (("--model", "model"), ("--icl-bench", "icl_bench")):
        value = getattr(args, key, None)
        if value and Path(value).exists():  # --model may be a hub id or an API model name
            found.append((flag, value))
    return found


def from_args(args: argparse.Namespace, name: str, icl_bench: str | None = None) -> ReasonerSpec:
    """The spec of reasoner ``name`` from the parsed flags (the one place flags become settings).

    Args:
        icl_bench: the bench ICL examples come from when ``--icl`` is set (``infer``: ``--bench``).

    Raises:
        UsageError: unknown reasoner, ``--icl`` for one that takes no examples, or a setting it lacks.
    """
    given = {k: getattr(args, k) for k in KEYWORDS if getattr(args, k, None) is not None}
    return make_spec(name, given, getattr(args, "set", []) or [],
                     icl_bench=str(icl_bench) if getattr(args, "icl", False) else None,
                     icl_split=getattr(args, "icl_split", "train"))
