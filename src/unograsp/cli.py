"""The one `unograsp` command.

Each subcommand lives in its own module, which exposes
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only
when their subcommand runs (or for --help), so heavy backends never load for
an unrelated command. A :class:`~unograsp.errors.UsageError` anywhere becomes
one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("unograsp.sources.synthetic.cli", "generate synthetic cluttered-bin scenes with MuJoCo"),
    "build": ("unograsp.bench.cli", "build a UNOBench-layout benchmark from scenes"),
    "infer": ("unograsp.infer", "run a reasoner over a benchmark split, resumable"),
    "eval": ("unograsp.evaluation.cli", "evaluate predictions against ground truth"),
    "plan": ("unograsp.plan", "plan which objects to remove to grasp a target in one image"),
    "train": ("unograsp.train.cli", "train Qwen2.5-VL with SFT or GRPO"),
    "report": ("unograsp.evaluation.report", "write a report folder for a benchmark and predictions"),
    "demo": ("unograsp.demo", "the whole flow on a small generated bench, CPU only"),
    "visualize": ("unograsp.sources.synthetic.visualize", "save example views of generated scenes as PNG"),
    "robot": ("unograsp.robot.cli", "the robot experiment in simulation: scenarios and step-wise runs"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _load(name: str):
    module_name, _ = COMMANDS[name]
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("unograsp"):
            return None  # subcommand not available in this version
        raise


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    from unograsp import __version__

    parser = _Parser(prog="unograsp", description="Obstruction reasoning for robotic grasping.")
    parser.add_argument("--version", action="version", version=f"unograsp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (_, help_text) in COMMANDS.items():
        if only is not None and name != only:
            sub.add_parser(name, help=help_text, add_help=False)
            continue
        module = _load(name)
        if module is None:
            continue
        p = sub.add_parser(name, help=help_text, description=(module.__doc__ or help_text).strip().split("\n\n")[0])
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    from unograsp.errors import UsageError

    argv = list(sys.argv[1:] if argv is None else argv)
    # Only the chosen subcommand's module is imported (first positional word).
    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(only=chosen if chosen in COMMANDS else None)
    args = parser.parse_args(argv)
    if getattr(args, "command", None) is None or not hasattr(args, "_module"):
        parser.print_help()
        return 0 if not argv else 2
    try:
        return int(args._module.run(args) or 0)
    except UsageError as exc:
        sys.stderr.write(f"unograsp {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted; finished work is kept, rerun the same command to resume\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
