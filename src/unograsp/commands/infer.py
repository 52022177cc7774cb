"""Run a reasoner over a benchmark split and write predictions, resumably.

The flags of ``unograsp infer``; the record format, the resume rules and the
configuration file are :mod:`unograsp.infer`'s docstring (:func:`unograsp.infer.predict` is the run).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from unograsp.commands import _links_flag as links_flag
from unograsp.commands import _reasoner_flags as reasoner_flags
from unograsp.errors import UsageError, check_folder, writable_file
from unograsp.runs import OutputLock, check_disjoint


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bench", required=True, help="benchmark folder (spec §4 layout)")
    p.add_argument("--split", default="test", help="split name: reads {split}_{setting}.jsonl (default test)")
    p.add_argument("--setting", choices=("som", "nlp"), required=True, help="SoM (ids) or NLP (names)")
    p.add_argument("--reasoner", default="geometric",
                   help="geometric, learned, oracle (reads the GT), qwen, vllm, openai, gemini (default geometric)")
    p.add_argument("--out", required=True, help="predictions JSONL; PRED.config.json is written beside it")
    p.add_argument("--batch-size", type=int, default=8, help="requests per reasoner call (default 8)")
    p.add_argument("--limit", type=int, help="only the first N queries of the split")
    p.add_argument("--cache", help="API response cache (sqlite; default PRED.cache.sqlite)")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the API cache")
    reasoner_flags.add_arguments(p)  # the reasoner flags, shared with `robot run`
    p.add_argument("--restart", action="store_true", help="discard existing predictions instead of resuming")
    p.add_argument("--retry-failed", action="store_true", help="on resume, redo records that failed")
    p.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true",
                   help="no progress bar (--no-progress: the same, its older name)")
    links_flag.add_argument(p, "--bench")


def make_reasoner(args: argparse.Namespace, out: Path) -> tuple[Any, dict[str, Any]]:
    """Build the reasoner from the flags (:func:`~unograsp.commands._reasoner_flags.from_args`); returns it and the given settings."""
    rs = reasoner_flags.from_args(args, args.reasoner, icl_bench=args.bench)
    context: dict[str, Any] = {"bench": args.bench, "split": args.split, "setting": args.setting,
                               "cache_path": None if args.no_cache
                               else args.cache or str(out.with_name(out.stem + ".cache.sqlite"))}
    return rs.build(context), dict(rs.given)


def check_options(args: argparse.Namespace) -> None:
    """Every option that can be wrong on its own, checked before any work."""
    for flag, value, low in (("--batch-size", args.batch_size, 1), ("--limit", args.limit, 1)):
        if value is not None and value < low:
            raise UsageError(f"{flag} {value}: must be {low} or more")
    reasoner_flags.check_flags(args)
    out = Path(args.out)
    from unograsp.infer import config_path, digests_path

    check_disjoint([("--out", out), ("--out's configuration file", config_path(out)),
                    ("--out's digest file", digests_path(out)), ("--cache", None if args.no_cache else args.cache)],
                   [("--bench", args.bench), *reasoner_flags.input_paths(args)])
    writable_file(args.out, "--out")
    if args.cache and not args.no_cache:
        writable_file(args.cache, "--cache")


def run(args: argparse.Namespace) -> int:
    from unograsp.infer import check_record, predict, run_identity
    from unograsp.unobench import UnoBench

    check_options(args)
    out = Path(args.out)
    check_folder(args.bench, "--bench")
    links_flag.apply(args, args.bench)
    bench = UnoBench(args.bench)
    records = list(bench.records(args.split, args.setting))  # a missing or non-UTF-8 file: UnoBenchError
    for n, rec in enumerate(records, 1):
        check_record(rec, f"{args.split}_{args.setting}.jsonl", n, bench.root)
    if args.limit is not None:
        records = records[: args.limit]
    with OutputLock(out):  # one writer per prediction file, taken before a model loads
        reasoner, given = make_reasoner(args, out)
        settings = reasoner.settings() if hasattr(reasoner, "settings") else given
        identity = run_identity(args.bench, args.split, args.setting, args.reasoner, settings, icl=args.icl,
                                icl_split=args.icl_split)
        return predict(out, bench, records, reasoner, settings, identity, setting=args.setting,
                       batch_size=args.batch_size, restart=args.restart, retry_failed=args.retry_failed,
                       progress=not args.quiet,
                       options={k: v for k, v in vars(args).items() if not k.startswith("_")})
