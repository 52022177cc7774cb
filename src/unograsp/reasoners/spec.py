"""One typed reasoner spec, built from the command line in one place, for ``infer`` and ``robot run``.

A :class:`ReasonerSpec` is a registered reasoner's name, the settings the
user gave (checked against the reasoner's ``Settings`` dataclass when the
flags are read, so a wrong one is a usage error before any work) and where
its ICL examples come from. :meth:`ReasonerSpec.build` hands them to
:func:`unograsp.reasoners.make` with what the caller offers every reasoner
(``infer``: its bench, split and cache; ``robot run``: the step's in-memory
ground truth for the oracle). Nothing here builds a command line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from unograsp.errors import UsageError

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


@dataclass(frozen=True)
class IclSource:
    """Where in-context examples come from: a benchmark folder and its split (the setting is the run's)."""

    bench: str
    split: str = "train"


@dataclass(frozen=True)
class ReasonerSpec:
    """A reasoner as the user asked for it.

    Attributes:
        name: the registered name.
        given: the user's settings (no None values); each is a field of the reasoner's ``Settings``.
        icl: where ICL examples come from, or None.
    """

    name: str
    given: Mapping[str, Any] = field(default_factory=dict)
    icl: IclSource | None = None

    @property
    def settings_type(self) -> type | None:
        """The reasoner's ``Settings`` dataclass (None for a factory that has none)."""
        from unograsp import reasoners

        return getattr(reasoners.factory(self.name), "Settings", None)

    def settings(self, context: Mapping[str, Any] | None = None) -> Any:
        """The typed settings this spec gives (defaults, then the user's, then the context's), or a dict."""
        from unograsp import reasoners

        cls = self.settings_type
        accepted, _ = reasoners.accepted(reasoners.factory(self.name))
        merged = {**self.given, **{k: v for k, v in (context or {}).items() if k in accepted}}
        if cls is None:
            return dict(merged)
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in merged.items() if k in names})

    def build(self, context: Mapping[str, Any] | None = None) -> Any:
        """The reasoner, made by :func:`unograsp.reasoners.make` with ``context`` (plus ICL examples).

        Raises:
            UsageError: the reasoner refuses these settings, or the ICL bench lacks examples.
        """
        from unograsp import reasoners

        context = dict(context or {})
        if self.icl is not None:
            from unograsp.reasoners.icl import select_examples

            context["examples"] = select_examples(self.icl.bench, context.get("setting", "som"),
                                                  split=self.icl.split)
        return reasoners.make(self.name, context, **self.given)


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


def parse_set(items: list[str]) -> dict[str, Any]:
    """``--set KEY=VALUE`` items as settings (a JSON value, else the string); dashes in keys become underscores."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set {item!r}: expected KEY=VALUE")
        try:
            out[key.replace("-", "_")] = json.loads(value)
        except json.JSONDecodeError:
            out[key.replace("-", "_")] = value
    return out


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


def from_args(args: argparse.Namespace, name: str, icl_bench: str | None = None) -> ReasonerSpec:
    """The spec of reasoner ``name`` from the parsed flags (the one place flags become settings).

    Args:
        icl_bench: the bench ICL examples come from when ``--icl`` is set (``infer``: ``--bench``).

    Raises:
        UsageError: unknown reasoner, ``--icl`` for one that takes no examples, or a setting it lacks.
    """
    from unograsp import reasoners

    given = {k: getattr(args, k) for k in KEYWORDS if getattr(args, k, None) is not None}
    given.update(parse_set(getattr(args, "set", []) or []))
    given = {k: v for k, v in given.items() if v is not None}  # None (--set K=null): the reasoner's default
    accepted, open_kwargs = reasoners.accepted(reasoners.factory(name))
    unknown = sorted(k for k in given if k not in accepted)
    if unknown and not open_kwargs:
        raise UsageError(f"{', '.join(unknown)} does not apply to the {name} reasoner "
                         f"(its settings: {', '.join(sorted(accepted - {'examples'}))})")
    icl = None
    if getattr(args, "icl", False):
        if "examples" not in accepted:
            raise UsageError(f"--icl does not apply to the {name} reasoner")
        icl = IclSource(str(icl_bench), getattr(args, "icl_split", "train"))
    return ReasonerSpec(name, given, icl)
