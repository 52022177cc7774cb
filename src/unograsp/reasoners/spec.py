"""One typed reasoner spec, for ``infer`` and ``robot run``.

A :class:`ReasonerSpec` is a registered reasoner's name, the settings the
user gave (checked against the reasoner's ``Settings`` dataclass when the
flags are read, so a wrong one is a usage error before any work) and where
its ICL examples come from. :meth:`ReasonerSpec.build` hands them to
:func:`unograsp.reasoners.make` with what the caller offers every reasoner
(``infer``: its bench, split and cache; ``robot run``: the step's in-memory
ground truth for the oracle). Nothing here builds a command line: the flags
are :mod:`unograsp.commands._reasoner_flags`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from unograsp.errors import UsageError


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
        except RecursionError:
            raise UsageError(f"--set {key}: the value is JSON nested too deeply") from None
    return out


def make_spec(name: str, given: Mapping[str, Any], set_items: list[str] = (), icl_bench: str | None = None,
              icl_split: str = "train") -> ReasonerSpec:
    """The spec of reasoner ``name``: ``given`` settings plus ``--set KEY=VALUE`` items, checked against it.

    Args:
        given: settings by keyword (None values are left to the reasoner).
        set_items: ``KEY=VALUE`` texts (:func:`parse_set`); they win over ``given``.
        icl_bench: the bench ICL examples come from, or None for no ICL.
        icl_split: the split of ``icl_bench`` the examples come from.

    Raises:
        UsageError: unknown reasoner, ``--icl`` for one that takes no examples, or a setting it lacks.
    """
    from unograsp import reasoners

    given = {k: v for k, v in given.items() if v is not None}
    given.update(parse_set(list(set_items)))
    given = {k: v for k, v in given.items() if v is not None}  # None (--set K=null): the reasoner's default
    accepted, open_kwargs = reasoners.accepted(reasoners.factory(name))
    unknown = sorted(k for k in given if k not in accepted)
    if unknown and not open_kwargs:
        raise UsageError(f"{', '.join(unknown)} does not apply to the {name} reasoner "
                         f"(its settings: {', '.join(sorted(accepted - {'examples'}))})")
    icl = None
    if icl_bench is not None:
        if "examples" not in accepted:
            raise UsageError(f"--icl does not apply to the {name} reasoner")
        icl = IclSource(str(icl_bench), icl_split)
    return ReasonerSpec(name, given, icl)
