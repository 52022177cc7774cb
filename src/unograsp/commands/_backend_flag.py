"""The ``--backend local|ray`` flag of ``generate`` and ``build``, with ``--executor`` as its deprecated alias."""

from __future__ import annotations

import argparse
import sys

from unograsp.workers import BACKENDS


def add_backend_argument(parser: argparse.ArgumentParser, help: str = "where the units run") -> None:
    """``--backend local|ray``, and ``--executor`` as its deprecated alias (one release, with a warning)."""
    parser.add_argument("--backend", choices=BACKENDS, default=None,
                        help=f"{help}: local processes or Ray (default local)")
    parser.add_argument("--executor", choices=BACKENDS, default=None, dest="executor_alias",
                        help="deprecated alias of --backend (removed in the next release)")


def backend_of(args: argparse.Namespace) -> str:
    """The backend the options name; ``--executor`` is taken with a one-line warning on stderr.

    Raises:
        UsageError: ``--backend`` and ``--executor`` name different backends.
    """
    from unograsp.errors import UsageError

    alias = getattr(args, "executor_alias", None)
    if alias is None:
        return args.backend or "local"
    if args.backend is not None and args.backend != alias:
        raise UsageError(f"--executor {alias} contradicts --backend {args.backend}; --executor is the old name "
                         "of --backend: give only --backend")
    print(f"warning: --executor {alias} is deprecated, use --backend {alias}", file=sys.stderr)
    return alias
