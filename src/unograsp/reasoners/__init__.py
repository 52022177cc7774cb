"""Reasoners: a batch of requests in, one trace text per request out.

Register one with ``@register("name")`` on a class or factory taking keyword
settings; build one with :func:`make`. Built-in modules import their heavy
backends lazily, so importing them all to fill the registry is cheap.
"""

from __future__ import annotations

import importlib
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


def make(name: str, **settings: Any) -> Reasoner:
    """Build a registered reasoner; settings that are None are left to its defaults.

    Raises:
        UsageError: unknown name.
    """
    _load_builtins()
    if name not in REGISTRY:
        raise UsageError(f"unknown reasoner {name!r}; choose one of {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name](**{k: v for k, v in settings.items() if v is not None})


__all__ = ["REGISTRY", "BaseReasoner", "Reasoner", "Request", "available", "make", "register"]
