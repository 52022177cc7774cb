"""Train Qwen2.5-VL with SFT or GRPO from a recipe: ``unograsp train sft|grpo --config YAML [--key value ...]``;
``unograsp train learned --bench BENCH --out MODEL`` trains the learned CPU reasoner (:mod:`unograsp.train.learned`).

Any recipe key or TRL ``SFTConfig``/``GRPOConfig`` field can be overridden as
``--key value`` (typed like the recipe's value); an unknown key exits with
code 2. ``--resume`` continues from the latest checkpoint in ``output_dir``
(``--resume PATH`` from a given one). Shipped recipes: sft_qwen25vl_3b.yaml,
grpo_qwen25vl_3b.yaml (and *_tiny.yaml for CPU smoke runs); see docs/TRAINING.md.
Multi-GPU: ``accelerate launch --multi_gpu --num_processes 4 -m unograsp.cli train sft ...
--deepspeed zero3.json`` (``zero2.json`` for GRPO; bare names are the shipped configs).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from unograsp.errors import UsageError
from unograsp.train import config as cfgmod


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mode", choices=(*cfgmod.MODES, "learned"),
                        help="sft or grpo; learned: the learned CPU reasoner (train learned --help)")
    parser.add_argument("--config", help="recipe YAML (a path, or the name of a shipped recipe)")
    parser.add_argument("--resume", nargs="?", const="latest", default=None,
                        help="resume from the latest checkpoint in output_dir, or from PATH")
    parser.add_argument("overrides", nargs=argparse.REMAINDER, metavar="--key value",
                        help="override any recipe key or trainer option")
    parser.set_defaults(_parser=parser)


def _help(args: argparse.Namespace, config: str | None) -> str:
    """The help of ``train MODE``: the flags, our recipe keys, and a recipe's values when one is given."""
    lines = [args._parser.format_help().rstrip() if hasattr(args, "_parser") else "", "",
             "recipe keys of unograsp (default, meaning); every TRL "
             f"{'SFTConfig' if args.mode == 'sft' else 'GRPOConfig'} field is a key too:"]
    lines += [f"  {k:<22} {d!r:<10} {meaning}" for k, (d, meaning) in cfgmod.OWN_KEYS.items()]
    if config:
        lines += ["", f"values in {config}:"]
        lines += [f"  {k}: {v!r}" for k, v in cfgmod.load_recipe(config).items()]
    shipped = ", ".join(sorted(p.name for p in cfgmod.RECIPES_DIR.glob("*.yaml")))
    lines += ["", f"shipped recipes: {shipped}; see docs/TRAINING.md"]
    return "\n".join(lines).lstrip("\n") + "\n"


def _pull(argv: list[str], flag: str, optional_value: bool = False) -> tuple[str | None, list[str]]:
    """Take ``flag`` out of the remainder (argparse leaves flags after the first override there)."""
    rest, value, i = [], None, 0
    while i < len(argv):
        a = argv[i]
        if a == flag:
            if i + 1 < len(argv) and not argv[i + 1].startswith("--"):
                value, i = argv[i + 1], i + 2
                continue
            if not optional_value:
                raise UsageError(f"{flag} needs a value")
            value, i = "latest", i + 1
            continue
        if a.startswith(flag + "="):
            value = a.split("=", 1)[1]
        else:
            rest.append(a)
        i += 1
    return value, rest


def _wants_help(args: argparse.Namespace) -> bool:
    # argparse hands everything after the mode to the overrides, --help included.
    return any(a in ("-h", "--help") for a in (args.overrides or []))


def resolved_config(args: argparse.Namespace) -> dict:
    """The resolved configuration of parsed arguments (recipe + overrides)."""
    config, rest = _pull(list(args.overrides or []), "--config")
    resume, rest = _pull(rest, "--resume", optional_value=True)
    config = config or args.config
    if not config:
        raise UsageError("--config YAML is required (e.g. --config sft_qwen25vl_3b.yaml)")
    overrides = cfgmod.parse_overrides(rest)
    resume = resume or args.resume
    if resume is not None:
        overrides["resume_from_checkpoint"] = resume
    return cfgmod.resolve(args.mode, cfgmod.load_recipe(config), overrides)


def run(args: argparse.Namespace) -> int:
    if args.mode == "learned":  # its own options, none of the recipe machinery
        return run_learned([*(["--config", args.config] if args.config else []), *(args.overrides or [])])
    if _wants_help(args):
        rest = [a for a in args.overrides if a not in ("-h", "--help")]
        config, _ = _pull(rest, "--config")
        print(_help(args, config or args.config), end="")
        return 0
    cfg = resolved_config(args)
    cfgmod.check_paths(cfg)  # before torch loads: a wrong path is found in a second, not after start-up
    if args.mode == "sft":
        from unograsp.train.sft import run as train
    else:
        from unograsp.train.grpo import run as train
    argv = ["train", args.mode, *(["--config", args.config] if args.config else []), *(args.overrides or [])]
    result = train(cfg, argv=argv)
    summary = {"output_dir": cfg["output_dir"], "train": result["train"]}
    if result.get("eval"):
        ev = result["eval"]
        summary["eval"] = {"predictions": ev["predictions"],
                           **{p: ev[p].get("balanced_sr_f1") for p in ("official", "strict")}}
    if os.environ.get("RANK", "0") == "0":  # one summary per run, not one per launched process
        print(json.dumps(summary, default=str))
    return 0


# ------------------------------------------------------------------ train learned

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as every unograsp command
        raise UsageError(message)


def learned_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="unograsp train learned",
                description="Train the learned reasoner's model on a bench (train split fits, "
                            "val calibrates and sets the threshold).")
    p.add_argument("--bench", required=True, action="append",
                   help="benchmark folder built by unograsp build; repeat it to pool several (e.g. default and "
                        "robot-ready scenes): each one's train split fits, each one's val split calibrates")
    p.add_argument("--out", required=True, help="model file to write (JSON)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tree fitting and the graph draws (default 0)")
    p.add_argument("--train-split", default="train", help="split the trees are fitted on (default train)")
    p.add_argument("--val-split", default="val", help="split for calibration and thresholds (default val)")
    p.add_argument("--trees", type=int, default=200, help="boosting rounds (default 200)")
    p.add_argument("--depth", type=int, default=4, help="tree depth (default 4)")
    p.add_argument("--rate", type=float, default=0.1, help="learning rate (default 0.1)")
    from unograsp.train.learned import BOOSTERS

    p.add_argument("--booster", choices=BOOSTERS, default=BOOSTERS[0],
                   help="hist: scikit-learn's HistGradientBoostingClassifier (255 bins a feature, every core; "
                        "default); exact: GradientBoostingClassifier (exact splits, 80 %% of the rows a round, "
                        "one core, about 30 times slower on a large bench)")
    p.add_argument("--max-views", type=int, default=None, help="use at most this many views of each split")
    p.add_argument("--perception", default="ideal",
                   help="comma-separated perception models each view is seen through, one copy each, in train "
                        "and val (e.g. ideal,stereo+ragged,structured_light; default ideal)")
    p.add_argument("--perception-per-view", action="store_true",
                   help="see each view once, through one of the --perception models drawn by the view's seed "
                        "(its scene and view), instead of once through each: the fit costs what one model's does")
    p.add_argument("--note", default=None, help="free text recorded in the model file (e.g. how the scenes were made)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    from unograsp.commands import _links_flag

    _links_flag.add_argument(p, "--bench")
    return p


def parse_perceptions(text: str) -> tuple[str, ...]:
    """``--perception``: the distinct perception names of a comma-separated list, in order (UsageError if bad)."""
    from unograsp.sim.perception import parse_perception

    names: list[str] = []
    for part in (t.strip() for t in str(text).split(",")):
        if not part:
            raise UsageError(f"--perception {text!r}: an empty name in the list")
        try:
            name = parse_perception(part).name
        except ValueError as exc:
            raise UsageError(f"--perception: {exc}") from None
        if name not in names:
            names.append(name)
    return tuple(names)


def run_learned(argv: list[str]) -> int:
    """Entry of ``unograsp train learned ARGS``: the learned reasoner's own flags (:func:`learned_parser`)."""
    from unograsp.errors import check_folder, writable_file
    from unograsp.runs import check_disjoint
    from unograsp.train.learned import TrainOptions, train

    p = learned_parser()
    args = p.parse_args(argv)
    for flag, value in (("--trees", args.trees), ("--depth", args.depth)):
        if value < 1:
            raise UsageError(f"{flag} {value}: must be 1 or more")
    if not 0 <= args.seed < 2**32:  # scikit-learn's random_state range
        raise UsageError(f"--seed {args.seed}: must be from 0 to {2**32 - 1}")
    if not (0 < args.rate <= 1):
        raise UsageError(f"--rate {args.rate}: must be in (0, 1]")
    if args.max_views is not None and args.max_views < 1:
        raise UsageError(f"--max-views {args.max_views}: must be 1 or more")
    args.perception = parse_perceptions(args.perception)
    for bench in args.bench:
        check_folder(bench, "--bench")
    check_disjoint([("--out", args.out)], [("--bench", b) for b in args.bench])
    from unograsp.commands import _links_flag

    _links_flag.apply(args, *args.bench)
    args.bench = tuple(args.bench)
    vars(args).pop("follow_links")  # not a training option: TrainOptions (and the model) do not depend on it
    writable_file(args.out, "--out")
    try:
        summary = train(TrainOptions(**vars(args)), argv)
    except OSError as exc:
        from unograsp.runs import NO_SPACE

        if exc.errno not in NO_SPACE:
            raise
        # Training keeps no partial state: say what is true (the old file stands, a rerun trains again).
        old = "the model file there is unchanged" if Path(args.out).exists() else "no model file was written"
        sys.stderr.write(f"unograsp train: error: no space to write --out {args.out} ({exc.strerror}); {old}; "
                         "free some space and rerun the same command to train again\n")
        return 1
    print(json.dumps({k: summary[k] for k in ("train_pairs", "val_pairs", "calibration", "edge_threshold",
                                              "val_balanced_sr_f1", "val_edges_calibrated")}, default=str))
    return 0
