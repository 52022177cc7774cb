"""The robot experiment in simulation (``unograsp robot scenarios|run``), spec §7.

``scenarios`` picks a suite (scene, target, prompt) by the target's
difficulty; ``run`` plays the step-wise protocol on MuJoCo with real physics
for one or more reasoners, in ``paper`` mode (reset after every try) or
``closed`` mode (no reset), with the ``lift`` or ``grasp`` executor, and
writes OUT/results.json, OUT/results.md, OUT/steps/*.jsonl (resumable) and
per-step images under OUT/images/. The run's folder, identity and seeds are
:mod:`unograsp.robot.experiment`.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from unograsp.commands import _reasoner_flags as reasoner_flags
from unograsp.errors import UsageError, writable_file, writable_folder
from unograsp.runs import OutputLock, write_json_atomic


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="robot_command", metavar="scenarios|run", parser_class=type(p))
    s = sub.add_parser("scenarios", help="pick a suite of (scene, target, prompt) by difficulty")
    s.add_argument("--scenes", required=True, help="folder of generated scenes (generate --robot-ready)")
    s.add_argument("--out", required=True, help="suite JSON to write")
    s.add_argument("--n", type=int, default=30, help="scenarios, split evenly over Easy/Medium/Hard (default 30)")
    s.add_argument("--seed", type=int, default=0, help="seeds the draw of scenarios (default 0)")
    s.add_argument("--min-overlap", type=float, default=0.01,
                   help="image truth's least amodal overlap, for the image/physics agreement (default 0.01)")
    s.add_argument("--no-physics", action="store_true",
                   help="skip the image/physics agreement (which rebuilds every chosen scene in MuJoCo)")
    r = sub.add_parser("run", help="run the step-wise protocol for one or more reasoners")
    r.add_argument("--suite", required=True, help="suite JSON from `unograsp robot scenarios`")
    r.add_argument("--reasoner", action="append", required=True, help="an `infer` reasoner; repeatable")
    r.add_argument("--mode", choices=("paper", "closed"), default="paper",
                   help="paper: the bin is put back after every try; closed: no reset (default paper)")
    r.add_argument("--executor", choices=("lift", "grasp"), default="lift",
                   help="lift: the object is welded and raised 25 cm (no grasp can fail); grasp: a parallel jaw grasps "
                        "and lifts it (default lift)")
    r.add_argument("--arm", choices=("none", "ur5e"), default="none",
                   help="grasp executor: the floating jaw (none) or the jaw on a UR5e (needs mink, the robot extra)")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--setting", choices=("som", "nlp"), default="som", help="SoM ids or NLP names (default som)")
    r.add_argument("--seed", type=int, default=0, help="seeds the grasp sampler and question templates")
    r.add_argument("--seeds", type=int, default=1, metavar="K",
                   help="run seeds SEED..SEED+K-1 (each in OUT/seedS/) and give means with 95%% intervals")
    r.add_argument("--truth", choices=("image", "physics"), default="image",
                   help="what validates a step: the image graph (the paper's) or the simulator's support graph; "
                        "both are logged")
    r.add_argument("--min-overlap", type=float, default=0.01,
                   help="image truth: the least amodal overlap that makes an edge (default 0.01, the spec's)")
    r.add_argument("--defer-below", type=float, default=0.0, metavar="P",
                   help="a reasoner whose answer confidence is below P defers the step to the operator, who "
                        "answers it; counted apart from invalid steps. Reasoners that give no confidence never "
                        "defer (default 0: never; docs/ROBOT.md)")
    r.add_argument("--limit", type=int, help="only the first N scenarios")
    r.add_argument("--workers", type=int, default=1, help="worker processes (or Ray CPUs)")
    r.add_argument("--backend", choices=("local", "ray"), default="local", help="where scenarios run")
    r.add_argument("--no-images", action="store_true", help="no per-step images")
    r.add_argument("--animate", action="store_true",
                   help="GIFs (needs imageio): one per scenario of its step images, and one per executed removal, "
                        "the hand or arm acting seen from an oblique camera, 320x240, frames every 60 ms "
                        "of simulated time (OUT/images/SCENARIO/EPISODE_stepNN_OBJECT.gif)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--restart", action="store_true",
                   help="discard the steps and results already in --out instead of resuming them")
    r.add_argument("--robot", default="sim",
                   help="the robot: sim (MuJoCo), replay (a recorded episode per scenario), or an installed "
                        "adapter (entry point group unograsp.robots; docs/ROBOT.md)")
    r.add_argument("--operator", default="sim",
                   help="who supplies the truth and the resets: sim (from the amodal masks) or human (at the terminal)")
    r.add_argument("--record", metavar="DIR",
                   help="record every scenario as an episode folder under DIR (and DIR/suite.json to replay them)")
    r.add_argument("--sensor", default="ideal", help="depth sensor model for every observation: ideal, stereo, "
                   "structured_light (the operator's truth stays ideal)")
    r.add_argument("--segmenter", default="ideal", help="instance segmenter model: ideal, ragged, realistic")
    reasoner_flags.add_arguments(r, icl_bench=True)  # the reasoner flags, as for `unograsp infer`


def run(args: argparse.Namespace) -> int:
    if args.robot_command == "scenarios":
        return _scenarios(args)
    if args.robot_command == "run":
        return _run(args)
    raise UsageError("choose a robot command: scenarios or run")


def _scenarios(args: argparse.Namespace) -> int:
    from unograsp.robot.experiment import print_suite
    from unograsp.robot.scenarios import make_suite

    if args.n < 1:
        raise UsageError(f"--n {args.n}: must be at least 1")
    if not 0.0 < args.min_overlap < 1.0:
        raise UsageError(f"--min-overlap {args.min_overlap}: must be between 0 and 1")
    out = writable_file(args.out, "--out")
    suite = make_suite(Path(args.scenes), args.n, args.seed, physics=not args.no_physics,
                       min_overlap=args.min_overlap)
    write_json_atomic(out, suite)
    print_suite(suite, out, args.n)
    return 0


def _check_run(args: argparse.Namespace, suite: dict) -> list:
    from unograsp import reasoners

    known = reasoners.available()
    for name in args.reasoner:
        if name not in known:
            raise UsageError(f"unknown reasoner {name!r}; choose one of {', '.join(known)}")
    if len(set(args.reasoner)) != len(args.reasoner):
        raise UsageError("--reasoner: each reasoner once")
    if args.seeds < 1:
        raise UsageError(f"--seeds {args.seeds}: must be at least 1")
    if not 0.0 < args.min_overlap < 1.0:
        raise UsageError(f"--min-overlap {args.min_overlap}: must be between 0 and 1")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be at least 1")
    if not 0.0 <= args.defer_below <= 1.0:  # NaN fails too
        raise UsageError(f"--defer-below {args.defer_below}: must be between 0 and 1")
    if args.icl and not args.icl_bench:
        raise UsageError("--icl needs --icl-bench (a benchmark whose train split gives the examples)")
    reasoner_flags.check_flags(args)
    specs = [reasoner_flags.from_args(args, name, icl_bench=args.icl_bench) for name in args.reasoner]
    _check_robot(args)
    if not suite["scenarios"]:
        raise UsageError(f"--suite {args.suite}: holds no scenarios")
    if args.arm != "none":
        if args.executor != "grasp":
            raise UsageError(f"--arm {args.arm} needs --executor grasp")
        from unograsp.robot.arm import require_mink

        require_mink()
    if args.animate and importlib.util.find_spec("imageio") is None:
        raise UsageError("--animate needs imageio; install the robot extra: pip install -e '.[robot]'")
    return specs


def _check_robot(args: argparse.Namespace) -> None:
    """The robot, the operator and what they need, checked before any work."""
    from unograsp.robot import robots
    from unograsp.robot.operators import OPERATORS

    robots.factory(args.robot)  # an unknown name or an adapter that does not load: one line, exit 2
    if args.operator not in OPERATORS:
        raise UsageError(f"unknown operator {args.operator!r}; choose one of {', '.join(OPERATORS)}")
    if args.truth == "physics" and args.operator != "sim":
        raise UsageError(f"--truth physics: the {args.operator} operator gives no physics truth (it needs the "
                         "simulator's support graph); use --operator sim")
    if args.operator == "human" and (args.workers != 1 or args.backend != "local"):
        raise UsageError("--operator human: one person answers at one terminal; use --workers 1 --backend local")
    if args.operator == "human" and "oracle" in args.reasoner:
        raise UsageError("--operator human: the oracle reads the operator's graph, and a person gives none")
    if args.record:
        rec = Path(args.record)
        if rec.exists() and not rec.is_dir():
            raise UsageError(f"--record {rec}: exists and is not a folder")
        if args.seeds != 1:
            raise UsageError("--record: one seed per recording (an episode folder holds one seed's outcomes); "
                             "drop --seeds")


def _perception(args: argparse.Namespace) -> str:
    from unograsp.sim.perception import Perception

    try:
        return Perception(args.sensor, args.segmenter).name
    except ValueError as exc:
        raise UsageError(f"--sensor/--segmenter: {exc}") from None


def _run(args: argparse.Namespace) -> int:
    from unograsp.robot import experiment
    from unograsp.robot.scenarios import load_suite, validate_against_scenes

    if args.limit is not None and args.limit < 1:
        raise UsageError(f"--limit {args.limit}: must be 1 or more")
    # An adapter's scenarios are physical bins: their folders are the adapter's business.
    real_bin = args.robot not in ("sim", "replay")
    suite = load_suite(Path(args.suite), need_scenes=not real_bin)
    scenes = sorted({s["scene"] for s in suite["scenarios"]})  # of the whole suite: --limit keeps the identity
    if args.limit is not None:
        suite["scenarios"] = suite["scenarios"][: args.limit]
    specs = _check_run(args, suite)
    if args.robot == "sim":
        validate_against_scenes(suite, Path(args.suite))
    out = writable_folder(args.out, "--out")
    with OutputLock(out):  # one writer per run folder
        identity = experiment.identity(
            specs, Path(args.suite), suite["scenes"], [] if real_bin else scenes, mode=args.mode,
            executor=args.executor, arm=args.arm, robot=args.robot, operator=args.operator, setting=args.setting,
            seed=args.seed, images=not args.no_images, icl_bench=args.icl_bench if args.icl else None,
            icl_split=args.icl_split, truth=args.truth, min_overlap=args.min_overlap, seeds=args.seeds,
            defer_below=args.defer_below, perception=_perception(args))
        experiment.start(out, identity, restart=args.restart,
                         options={k: v for k, v in vars(args).items() if not k.startswith("_")})
        experiment.run_seeds(out, suite, specs, reasoners=list(args.reasoner), mode=args.mode,
                             executor=args.executor, arm=args.arm, truth=args.truth, min_overlap=args.min_overlap,
                             setting=args.setting, seed=args.seed, seeds=args.seeds, images=not args.no_images,
                             animate=args.animate, workers=args.workers, backend=args.backend, robot=args.robot,
                             operator=args.operator, defer_below=args.defer_below, record=args.record,
                             quiet=args.quiet, perception=_perception(args))
        return 0
