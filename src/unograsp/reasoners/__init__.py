"""Reasoners: a batch of requests in, one trace text per request out.

Register one with ``@register("name")`` on a class or factory taking keyword
settings; build one with :func:`make`. Built-in modules import their heavy
backends lazily, so importing them all to fill the registry is cheap.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from collections.abc import Mapping
from typing import Any, Callable

from unograsp.errors import UsageError
from unograsp.reasoners.base import BaseReasoner, Reasoner, Request

REGISTRY: dict[str, Callable[..., Reasoner]] = {}

_BUILTIN_MODULES = ("geometric", "learned", "oracle", "qwen_hf", "vllm", "openai_compat", "gemini")


def register(name: str) -> Callable[[Callable[..., Reasoner]], Callable[..., Reasoner]]:
    """Class/factory decorator that adds a reasoner under ``name``."""

    def deco(factory: Callable[..., Reasoner]) -> Callable[..., Reasoner]:
        REGISTRY[name] = factory
        return factory

    return deco


def _load_builtins() -> None:
    for mod in _BUILTIN_MODULES:
        importlib.import_module(f"unograsp.reasoners.{mod}")


def available() -> list[str]:
    """Names of all registered reasoners."""
    _load_builtins()
    return sorted(REGISTRY)


def make(name: str, context: Mapping[str, Any] | None = None, **settings: Any) -> Reasoner:
    """Build a registered reasoner (the one factory: ``unograsp infer``, ``plan`` and the tests call it).

    Args:
        name: the registered name.
        context: what the caller offers every reasoner (``bench``, ``split``,
            ``setting``, ``cache_path``, ``examples``; the robot loop: ``answers``,
            the step's ground truth for the oracle); each value goes only to a
            reasoner that takes it.
        **settings: the user's settings; None values are left to the reasoner's
            defaults, and one the reasoner does not take is a usage error.

    Raises:
        UsageError: unknown name, a setting that does not apply, or settings the reasoner refuses.
    """
    build = factory(name)
    names, open_kwargs = accepted(build)
    given = {k: v for k, v in settings.items() if v is not None}
    unknown = sorted(set(given) - names)
    if unknown and not open_kwargs:
        raise UsageError(f"{', '.join(unknown)} does not apply to the {name} reasoner "
                         f"(its settings: {', '.join(sorted(names - {'examples'}))})")
    kwargs = {**given, **{k: v for k, v in (context or {}).items() if k in names}}
    try:
        return build(**kwargs)
    except UsageError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, IndexError, OverflowError) as exc:
        # e.g. a setting of the wrong type, or the oracle reading a GT file whose rows have the wrong types
        what = f"{type(exc).__name__}: {exc}"[:200]
        raise UsageError(f"--reasoner {name}: cannot start it from these inputs ({what})") from None


def takes(name: str, setting: str) -> bool:
    """Whether the reasoner takes ``setting`` (e.g. ``examples`` for ICL)."""
    return setting in accepted(factory(name))[0]


def accepted(factory: Callable[..., Reasoner]) -> tuple[set[str], bool]:
    """The setting names a factory takes (parameters and its ``Settings`` fields), and whether any other is
    left to the factory to judge (a ``**kwargs`` without a ``Settings`` dataclass)."""
    params = inspect.signature(factory).parameters
    names = {n for n, p in params.items() if p.kind is not inspect.Parameter.VAR_KEYWORD}
    settings_cls = getattr(factory, "Settings", None)
    if settings_cls is not None:
        names |= {f.name for f in dataclasses.fields(settings_cls)}
    open_kwargs = settings_cls is None and any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    return names, open_kwargs


def factory(name: str) -> Callable[..., Reasoner]:
    """The registered class or factory of ``name``.

    Raises:
        UsageError: unknown name (the message lists the known ones).
    """
    _load_builtins()
    if name not in REGISTRY:
        raise UsageError(f"unknown reasoner {name!r}; choose one of {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name]


__all__ = ["REGISTRY", "BaseReasoner", "Reasoner", "Request", "accepted", "available", "factory", "make", "register",
           "takes"]
