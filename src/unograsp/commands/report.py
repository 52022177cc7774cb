"""A report folder for a benchmark and its predictions: tables, drawn examples, worst failures.

``unograsp report --bench BENCH --pred PRED.jsonl [--pred ...] --out DIR``;
what the folder holds is :mod:`unograsp.evaluation.report`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from unograsp.errors import UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bench", required=True, help="benchmark folder (spec §4 layout)")
    p.add_argument("--pred", required=True, action="append", metavar="PRED.jsonl",
                   help="predictions of `unograsp infer`; repeat to compare several runs in one report")
    p.add_argument("--out", required=True,
                   help="report folder (created; an earlier report there is replaced, another non-empty folder "
                        "is refused)")
    p.add_argument("--split", help="split of the GT (default: from PRED.config.json, else test)")
    p.add_argument("--setting", choices=("som", "nlp"),
                   help="setting of every --pred (default: from PRED.config.json, else the file name)")
    p.add_argument("--examples", type=int, default=4, help="drawn example queries per file (default 4)")
    p.add_argument("--worst", type=int, default=10, help="worst failures listed per file (default 10)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--robot", action="append", default=[], metavar="RUN_DIR",
                   help="add a robot section from `unograsp robot run --out RUN_DIR` (repeatable)")


def run(args: argparse.Namespace) -> int:
    from unograsp.evaluation.format import pct as _pct
    from unograsp.evaluation.report import make_report

    if args.examples < 0 or args.worst < 0:
        raise UsageError("--examples and --worst must be >= 0")
    from unograsp.runs import check_disjoint

    check_disjoint([("--out", args.out)], [("--bench", args.bench), *(("--pred", p) for p in args.pred),
                                           *(("--robot", r) for r in args.robot)])
    if args.robot:  # before anything is written: a damaged run folder must not leave half a report
        from unograsp.robot.report import check_runs

        check_runs(args.robot)
    try:
        summary = make_report(args.bench, args.pred, args.out, args.split, args.setting, args.examples, args.worst)
        if args.robot:
            from unograsp.robot.report import add_section

            add_section(Path(args.out), args.robot)
    except OSError as exc:
        raise UsageError(f"--out {args.out}: {exc.strerror or exc}") from None
    if args.quiet:
        return 0
    for r in summary["runs"]:
        print(f"{r['label']:<24} {r['setting']}  Balanced SR-F1 official {_pct(r['official']['balanced_sr_f1'])}"
              f"  strict {_pct(r['strict']['balanced_sr_f1'])}")
    print(f"report: {Path(args.out) / 'index.html'} (tables.md, report.json, failures.jsonl, "
          f"{sum(f.startswith('examples/') for f in summary['files'])} example images)")
    return 0
