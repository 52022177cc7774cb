"""The one `unograsp` command.

Each subcommand lives in its own module of :mod:`unograsp.commands`, which
exposes ``add_arguments(parser)`` and ``run(args) -> int``. Only the chosen
subcommand's module is imported (none for ``unograsp --help``), so heavy
backends never load for an unrelated command. A
:class:`~unograsp.errors.UsageError` anywhere becomes one line on stderr and
exit code 2; a full disk becomes one line and exit 1. The first Ctrl-C
stops the command (finished work is kept, exit 130); a second one while it
cleans up ends the process and its workers at once. SIGTERM and SIGHUP stop
it the same way, with exit 143 and 129 (128 + the signal's number).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("unograsp.commands.generate", "generate synthetic cluttered-bin scenes with MuJoCo"),
    "build": ("unograsp.commands.build", "build a UNOBench-layout benchmark from scenes"),
    "infer": ("unograsp.commands.infer", "run a reasoner over a benchmark split, resumable"),
    "eval": ("unograsp.commands.eval", "evaluate predictions against ground truth"),
    "plan": ("unograsp.commands.plan", "plan which objects to remove to grasp a target in one image"),
    "train": ("unograsp.commands.train", "train Qwen2.5-VL with SFT or GRPO, or the learned CPU reasoner"),
    "report": ("unograsp.commands.report", "write a report folder for a benchmark and predictions"),
    "demo": ("unograsp.commands.demo", "the whole flow on a small generated bench, CPU only"),
    "visualize": ("unograsp.commands.visualize", "save example views of generated scenes as PNG"),
    "robot": ("unograsp.commands.robot", "the robot experiment in simulation: scenarios and step-wise runs"),
}


# Commands with subcommands of their own: listed by `unograsp --help` without importing their modules.
SUBCOMMANDS: dict[str, tuple[str, ...]] = {"train": ("sft", "grpo", "learned"), "robot": ("scenarios", "run")}


def _epilog() -> str:
    lines = ["every command and subcommand (each takes --help):"]
    for name in COMMANDS:
        subs = SUBCOMMANDS.get(name)
        lines += [f"  unograsp {name} {s}" for s in subs] if subs else [f"  unograsp {name}"]
    return "\n".join(lines)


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

    parser = _Parser(prog="unograsp", description="Obstruction reasoning for robotic grasping.", epilog=_epilog(),
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"unograsp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (_, help_text) in COMMANDS.items():
        if name != only:  # listed by name only: importing every module would make --help slow
            sub.add_parser(name, help=help_text, add_help=False)
            continue
        module = _load(name)
        if module is None:
            continue
        p = sub.add_parser(name, help=help_text, description=(module.__doc__ or help_text).strip().split("\n\n")[0])
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


# Set by a real stop signal (not by a KeyboardInterrupt raised in code), with the signal that came.
_STATE: dict = {"interrupted": False, "signum": signal.SIGINT}
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _interrupt_handler(signum, frame) -> None:
    # The first stop signal unwinds the command normally (its cleanup, workers ended); a second one exits at once.
    _STATE["interrupted"] = True
    _STATE["signum"] = signum
    for sig in _STOP_SIGNALS:
        signal.signal(sig, _second_interrupt_handler)
    raise KeyboardInterrupt


def _exit_code() -> int:
    return 128 + int(_STATE["signum"])  # 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP, as a shell reports


def _second_interrupt_handler(signum, frame) -> None:
    """A stop signal while the first one is being handled: end the workers and exit now, without a traceback."""
    from unograsp.workers import stop_all_children

    os.write(2, b"interrupted again: stopping now; finished work is kept\n")
    stop_all_children()
    os._exit(_exit_code())


def _interrupted() -> int:
    name = {signal.SIGINT: "interrupted"}.get(_STATE["signum"]) or f"stopped by {signal.Signals(_STATE['signum']).name}"
    sys.stderr.write(f"{name}; finished work is kept, rerun the same command to resume\n")
    return _exit_code() if _STATE["interrupted"] else 130


def _leave_after_interrupt() -> None:
    """End the process now with 130, after its exit handlers, once a Ctrl-C has stopped the command.

    The command's own cleanup has run. Python's normal shutdown would then
    reset SIGINT (a second Ctrl-C in that stretch kills the process by
    signal) and, when the Ctrl-C landed inside an ``eval`` of a half-done
    import, exits by SIGINT itself instead of with 130.
    """
    import atexit

    try:
        atexit._run_exitfuncs()  # multiprocessing's clean-up (semaphores, children), logging's flush
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(_exit_code())


def _disk_full(exc: BaseException) -> bool:
    """Whether an error (or one it was raised from) is a full disk, an exceeded quota or file size limit."""
    from unograsp.runs import NO_SPACE

    seen = 0
    while exc is not None and seen < 10:
        if isinstance(exc, OSError) and exc.errno in NO_SPACE:
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


def _errno(exc: BaseException) -> int:
    import errno

    for _ in range(10):
        if exc is None:
            break
        if isinstance(exc, OSError) and exc.errno:
            return exc.errno
        exc = exc.__cause__ or exc.__context__
    return errno.ENOSPC


def _where(exc: BaseException) -> str:
    for _ in range(10):
        if exc is None:
            break
        if isinstance(exc, OSError) and exc.filename:
            return str(exc.filename)
        exc = exc.__cause__ or exc.__context__
    return "its output"


def main(argv: list[str] | None = None) -> int:
    from unograsp.errors import UsageError

    entry_point = argv is None  # the program itself (console script, python -m), not a caller in Python
    argv = list(sys.argv[1:] if argv is None else argv)
    # Only when Python's own handler is in place: an embedding program (or a test runner) keeps its own.
    # Installed first: a Ctrl-C while the subcommand's module still imports is an interrupt too.
    own_sigint = (threading.current_thread() is threading.main_thread()
                  and signal.getsignal(signal.SIGINT) is signal.default_int_handler)
    own_others = own_sigint and all(signal.getsignal(s) is signal.SIG_DFL for s in _STOP_SIGNALS[1:])
    if own_sigint:
        _STATE["interrupted"] = False
        _STATE["signum"] = signal.SIGINT
        for sig in _STOP_SIGNALS if own_others else _STOP_SIGNALS[:1]:
            signal.signal(sig, _interrupt_handler)
    args = argparse.Namespace(command=None)
    try:
        # Only the chosen subcommand's module is imported (first positional word).
        chosen = next((a for a in argv if not a.startswith("-")), None)
        parser = build_parser(only=chosen if chosen in COMMANDS else None)
        args, extra = parser.parse_known_args(argv)
        if extra:  # said by the subcommand's name, as its own parser says its other errors
            where = f"unograsp {args.command}" if getattr(args, "command", None) else "unograsp"
            sys.stderr.write(f"{where}: error: unrecognized arguments: {' '.join(extra)} "
                             f"(see {where} --help)\n")
            raise SystemExit(2)  # as argparse's own errors end
        if getattr(args, "command", None) is None or not hasattr(args, "_module"):
            parser.print_help()
            return 0 if not argv else 2
        return int(args._module.run(args) or 0)
    except KeyboardInterrupt:
        return _interrupted()
    except Exception as exc:
        if _STATE["interrupted"]:
            # Some library turned the Ctrl-C into its own error (an import failing half-way): still an interrupt.
            return _interrupted()
        prog = f"unograsp {args.command}" if getattr(args, "command", None) else "unograsp"
        if isinstance(exc, UsageError):
            sys.stderr.write(f"{prog}: error: {exc}\n")
            return 2
        if _disk_full(exc):
            sys.stderr.write(f"{prog}: error: no space to write {_where(exc)} ({os.strerror(_errno(exc))}); "
                             "finished work is kept, free some space and rerun the same command to resume\n")
            return 1
        raise
    finally:
        if own_sigint and not _STATE["interrupted"]:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            if own_others:
                for sig in _STOP_SIGNALS[1:]:
                    signal.signal(sig, signal.SIG_DFL)
        elif own_sigint and entry_point:
            _leave_after_interrupt()


if __name__ == "__main__":
    raise SystemExit(main())
