"""The whole flow on a small generated bench, CPU only, in a few minutes.

generate scenes (MuJoCo) -> build a benchmark -> run the geometric reasoner
(and the oracle as a format check) in both settings -> evaluate with both
protocols -> print the tables and write a small report folder. Every step is
the same subcommand a user would run, called in-process, so the demo also
shows the commands; rerunning the demo resumes where it stopped. Its tables
are :mod:`unograsp.demo`'s.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from unograsp.errors import UsageError, writable_folder
from unograsp.unobench.layout import ANNOTATIONS, SPLITS, gt_name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("unograsp-demo"),
                        help="folder for scenes, bench, predictions and report (default: ./unograsp-demo)")
    parser.add_argument("--scenes", type=int, default=30, help="number of generated scenes (default: 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed for generation and splits (default: 0)")
    parser.add_argument("--workers", type=int, default=2, help="generator worker processes (default: 2)")
    parser.add_argument("--objects", default="5-15", help="objects per scene, MIN-MAX (default: 5-15)")
    parser.add_argument("--split", default="test", help="split to run the reasoners on (default: test)")
    parser.add_argument("--assets", default=None,
                        help="generator asset sources, e.g. primitives (default: every installed source)")


def _step(console, argv: list[str]) -> None:
    from unograsp import cli
    from unograsp.demo import command_line

    console.print()
    # One line, never wrapped inside an argument, no markup read into it: it pastes back into a shell.
    console.print(f"$ {command_line(argv)}", style="bold cyan", soft_wrap=True, markup=False, highlight=False)
    code = cli.main(argv)
    if code != 0:
        raise UsageError(f"step failed with exit code {code}: unograsp {' '.join(argv)}")


def _plan_images(console, bench: Path, split: str, report: Path, n: int = 3) -> list[Path]:
    """Draw the geometric reasoner's plan for a few hard test queries."""
    from unograsp.demo import plan_steps

    written = []
    for argv in plan_steps(bench, split, report, n):
        _step(console, argv)
        written.append(Path(argv[-1]))
    return written


def check_options(args: argparse.Namespace) -> None:
    """Every option, before generate and build run (a bad one found later would waste minutes)."""
    from unograsp.sources.synthetic.runner import parse_range

    if args.scenes < 3:
        raise UsageError("--scenes must be at least 3 (train, val and test need a scene each)")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be at least 1")
    if args.seed < 0:
        raise UsageError(f"--seed {args.seed}: must be 0 or more")
    if args.split not in SPLITS:
        raise UsageError(f"--split {args.split!r}: choose one of {', '.join(SPLITS)}")
    parse_range(args.objects)
    if args.assets is not None:
        from unograsp.sim.assets import parse_sources

        parse_sources(args.assets)
    writable_folder(args.out, "--out", create=False)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from unograsp.demo import PROTOCOLS, REASONERS, SETTINGS, rich_table, summary_table

    console = Console()
    if not console.is_terminal:  # a log file: rich would assume 80 columns and cut the table's cells
        console = Console(width=120)
    check_options(args)
    out: Path = args.out
    scenes, bench, preds, report = out / "scenes", out / "bench", out / "predictions", out / "report"
    for d in (preds, report):
        d.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    _step(console, ["generate", "--out", str(scenes), "--scenes", str(args.scenes), "--seed", str(args.seed),
                    "--workers", str(args.workers), "--objects", args.objects, "--resume",
                    *(["--assets", args.assets] if args.assets else [])])
    gt_file = bench / gt_name(args.split)
    if not gt_file.is_file():
        _step(console, ["build", "--scenes", str(scenes), "--out", str(bench), "--seed", str(args.seed)])

    results: dict[tuple[str, str, str], dict] = {}
    pred_files: list[Path] = []
    for setting in SETTINGS:
        for reasoner in REASONERS:
            pred = preds / f"{reasoner}_{args.split}_{setting}.jsonl"
            pred_files.append(pred)
            _step(console, ["infer", "--bench", str(bench), "--split", args.split, "--setting", setting,
                            "--reasoner", reasoner, "--out", str(pred)])
            for protocol in PROTOCOLS:
                res_path = report / f"eval_{reasoner}_{setting}_{protocol}.json"
                _step(console, ["eval", "--pred", str(pred), "--gt", str(gt_file),
                                "--setting", setting, "--masks", str(bench / ANNOTATIONS),
                                "--protocol", protocol, "--json", str(res_path)])
                results[(reasoner, setting, protocol)] = json.loads(res_path.read_text())

    _step(console, ["report", "--bench", str(bench), "--out", str(report / "html"),
                    *[a for p in pred_files for a in ("--pred", str(p))]])
    images = _plan_images(console, bench, args.split, report)
    table = summary_table(results)
    from unograsp.runs import write_text_atomic

    write_text_atomic(
        report / "summary.md",
        f"# unograsp demo\n\n{args.scenes} generated scenes, seed {args.seed}, split `{args.split}`. "
        "SR-F1 in percent per difficulty group.\n\n" + table + "\n\n"
        + "".join(f"![plan]({p.name})\n" for p in images)
        + "\nFull report (both protocols, GT vs predicted plans, worst failures): [html/index.html](html/index.html)\n")
    console.print("\n[bold]Summary[/] (SR-F1 %, oracle rows are a format check and read the answer)\n")
    console.print(rich_table(results))
    console.print(f"\n[bold green]done in {time.perf_counter() - t0:.0f} s[/]\n"
                  f"  scenes:      {scenes}\n  benchmark:   {bench}\n  predictions: {preds}\n"
                  f"  report:      {report} (summary.md, eval_*.json, plan_*.png; "
                  f"html/index.html with tables, GT-vs-predicted images and the worst failures)",
                  soft_wrap=True)  # paths stay whole for copy and paste
    return 0
