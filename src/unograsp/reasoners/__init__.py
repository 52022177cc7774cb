"""Reasoners: a batch of requests in, one trace text per request out.

Register one with ``@register("name")`` on a class or factory taking keyword
settings; build one with :func:`make`. Built-in modules import their heavy
backends lazily, so importing them all to fill the registry is cheap.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from typing import Any, Callable

from unograsp.errors import UsageError
from unograsp.reasoners.base import BaseReasoner, Reasoner, Request

REGISTRY: dict[str, Callable[..., Reasoner]] = {}

_BUILTIN_MODULES = ("geometric", "oracle", "qwen_hf", "vllm", "openai_compat", "gemini")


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
            ``setting``, ``cache_path``, ``examples``); each value goes only to a
            reasoner that takes it.
        **settings: the user's settings; None values are left to the reasoner's
            defaults, and one the reasoner does not take is a usage error.

    Raises:
        UsageError: unknown name, a setting that does not apply, or settings the reasoner refuses.
    """
    factory = _factory(name)
    params = inspect.signature(factory).parameters
    given = {k: v for k, v in settings.items() if v is not None}
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        for key in given:
            if key not in params:
                raise UsageError(f"--{key.replace('_', '-')} does not apply to the {name} reasoner")
    kwargs = {**given, **{k: v for k, v in (context or {}).items() if k in params}}
    try:
        return factory(**kwargs)
    except TypeError as exc:
        raise UsageError(f"{name}: {exc}") from None


def takes(name: str, setting: str) -> bool:
    """Whether the reasoner's constructor has a parameter ``setting`` (e.g. ``examples`` for ICL)."""
    return setting in inspect.signature(_factory(name)).parameters


def _factory(name: str) -> Callable[..., Reasoner]:
    _load_builtins()
    if name not in REGISTRY:
        raise UsageError(f"unknown reasoner {name!r}; choose one of {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name]


__all__ = ["REGISTRY", "BaseReasoner", "Reasoner", "Request", "available", "make", "register", "takes"]
