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
import dataclasses
import importlib.util
from pathlib import Path

from unograsp.commands import _links_flag as links_flag
from unograsp.commands import _reasoner_flags as reasoner_flags
from unograsp.errors import UsageError, install_hint, writable_file, writable_folder
from unograsp.robot.options import ARMS, BACKENDS, EXECUTORS, MODES, SETTINGS, RunOptions, check_min_overlap
from unograsp.robot.truths import TRUTHS
from unograsp.runs import OutputLock, check_disjoint, write_json_atomic


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="robot_command", metavar="scenarios|run", parser_class=type(p))
    s = sub.add_parser("scenarios", help="pick a suite of (scene, target, prompt) by difficulty")
    s.add_argument("--scenes", required=True, help="folder of generated scenes (generate --robot-ready)")
    s.add_argument("--out", required=True, help="suite JSON to write")
    s.add_argument("--n", type=int, default=30, help="scenarios, split evenly over Easy/Medium/Hard (default 30)")
    s.add_argument("--seed", type=int, default=0, help="seeds the draw of scenarios (default 0)")
    s.add_argument("--min-overlap", type=float, default=RunOptions.min_overlap,
                   help="image truth's least amodal overlap, for the image/physics agreement "
                        f"(default {RunOptions.min_overlap})")
    links_flag.add_argument(s, "--scenes")
    s.add_argument("--no-physics", action="store_true",
                   help="skip the image/physics agreement (which rebuilds every chosen scene in MuJoCo)")
    r = sub.add_parser("run", help="run the step-wise protocol for one or more reasoners")
    r.add_argument("--suite", required=True, help="suite JSON from `unograsp robot scenarios`")
    r.add_argument("--reasoner", action="append", required=True, help="an `infer` reasoner; repeatable")
    r.add_argument("--mode", choices=MODES, default=RunOptions.mode,
                   help="paper: the bin is put back after every try; closed: no reset (default paper)")
    r.add_argument("--executor", choices=EXECUTORS, default=RunOptions.executor,
                   help="lift: the object is welded and raised 25 cm (no grasp can fail); grasp: a parallel jaw grasps "
                        "and lifts it (default lift)")
    r.add_argument("--arm", choices=ARMS, default=RunOptions.arm,
                   help="grasp executor: the floating jaw (none) or the jaw on a UR5e (needs mink, the robot extra)")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--setting", choices=SETTINGS, default=RunOptions.setting,
                   help="SoM ids or NLP names (default som)")
    r.add_argument("--seed", type=int, default=RunOptions.seed, help="seeds the grasp sampler and question templates")
    r.add_argument("--seeds", type=int, default=RunOptions.seeds, metavar="K",
                   help="run seeds SEED..SEED+K-1 (each in OUT/seedS/) and give means with 95%% intervals")
    r.add_argument("--truth", choices=tuple(TRUTHS), default=RunOptions.truth,
                   help="what validates a step: extraction (what the executor itself must clear: each object "
                        "lifted from a scratch copy of the state; the default with --operator sim), "
                        "image (the paper's amodal-overlap graph; the default with --operator human) or physics (the "
                        "simulator's support graph); every truth the robot gives is logged")
    r.add_argument("--min-overlap", type=float, default=RunOptions.min_overlap,
                   help=f"image truth: the least amodal overlap that makes an edge (default {RunOptions.min_overlap}, "
                        "the spec's)")
    r.add_argument("--defer-below", type=float, default=RunOptions.defer_below, metavar="P",
                   help="a reasoner whose answer confidence is below P defers the step to the operator, who "
                        "answers it; counted apart from invalid steps. Reasoners that give no confidence never "
                        "defer (default 0: never; docs/ROBOT.md)")
    r.add_argument("--limit", type=int, help="only the first N scenarios")
    r.add_argument("--workers", type=int, default=RunOptions.workers, help="worker processes (or Ray CPUs)")
    r.add_argument("--backend", choices=BACKENDS, default=RunOptions.backend, help="where scenarios run")
    r.add_argument("--no-images", action="store_true", help="no per-step images")
    r.add_argument("--animate", action="store_true",
                   help="GIFs (needs imageio): one per scenario of its step images, and one per executed removal, "
                        "the hand or arm acting seen from an oblique camera, 320x240, frames every 60 ms "
                        "of simulated time (OUT/images/SCENARIO/EPISODE_stepNN_OBJECT.gif)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--restart", action="store_true",
                   help="discard the steps and results already in --out instead of resuming them")
    r.add_argument("--robot", default=RunOptions.robot,
                   help="the robot: sim (MuJoCo), replay (a recorded episode per scenario), or an installed "
                        "adapter (entry point group unograsp.robots; docs/ROBOT.md)")
    r.add_argument("--operator", default=RunOptions.operator,
                   help="who supplies the truth and the resets: sim (from the amodal masks) or human (at the terminal)")
    r.add_argument("--record", metavar="DIR",
                   help="record every scenario as an episode folder under DIR (and DIR/suite.json to replay them)")
    r.add_argument("--sensor", default="ideal", help="depth sensor model for every observation: ideal, stereo, "
                   "structured_light (the operator's truth stays ideal)")
    r.add_argument("--segmenter", default="ideal", help="instance segmenter model: ideal, ragged, realistic")
    reasoner_flags.add_arguments(r, icl_bench=True)  # the reasoner flags, as for `unograsp infer`
    links_flag.add_argument(r, "the suite's scenes")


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
    check_min_overlap(args.min_overlap)
    check_disjoint([("--out", args.out)], [("--scenes", args.scenes)])
    links_flag.apply(args, args.scenes)
    out = writable_file(args.out, "--out")
    suite = make_suite(Path(args.scenes), args.n, args.seed, physics=not args.no_physics,
                       min_overlap=args.min_overlap)
    write_json_atomic(out, suite)
    print_suite(suite, out, args.n)
    return 0


def _options(args: argparse.Namespace, suite: dict) -> RunOptions:
    """The run's options from the flags, checked before any work (each check once, in :class:`RunOptions`)."""
    from unograsp import reasoners

    known = reasoners.available()
    for name in args.reasoner:
        if name not in known:
            raise UsageError(f"unknown reasoner {name!r}; choose one of {', '.join(known)}")
    if len(set(args.reasoner)) != len(args.reasoner):
        raise UsageError("--reasoner: each reasoner once")
    options = RunOptions(mode=args.mode, executor=args.executor, arm=args.arm, truth=args.truth,
                         min_overlap=args.min_overlap, setting=args.setting, seed=args.seed, seeds=args.seeds,
                         defer_below=args.defer_below, robot=args.robot, operator=args.operator,
                         perception=_perception(args), images=not args.no_images, animate=args.animate,
                         record=str(Path(args.record).resolve()) if args.record else None,
                         workers=args.workers, backend=args.backend, quiet=args.quiet)
    if args.icl and not args.icl_bench:
        raise UsageError("--icl needs --icl-bench (a benchmark whose train split gives the examples)")
    reasoner_flags.check_flags(args)
    specs = [reasoner_flags.from_args(args, name, icl_bench=args.icl_bench) for name in args.reasoner]
    _check_robot(args, options)
    if not suite["scenarios"]:
        raise UsageError(f"--suite {args.suite}: holds no scenarios")
    if args.arm != "none":
        from unograsp.robot.arm import require_mink

        require_mink()
    if args.animate and importlib.util.find_spec("imageio") is None:
        raise UsageError("--animate needs imageio; install the robot extra: " + install_hint("robot"))
    return dataclasses.replace(options, specs=tuple(specs))


def _check_robot(args: argparse.Namespace, options: RunOptions) -> None:
    """The robot, the operator and what they need, checked before any work."""
    from unograsp.robot import robots
    from unograsp.robot.operators import OPERATORS

    robots.factory(args.robot)  # an unknown name or an adapter that does not load: one line, exit 2
    if args.operator not in OPERATORS:
        raise UsageError(f"unknown operator {args.operator!r}; choose one of {', '.join(OPERATORS)}")
    if options.truth in ("physics", "extraction") and args.operator != "sim":
        raise UsageError(f"--truth {options.truth}: the {args.operator} operator gives no {options.truth} truth (it "
                         f"needs {TRUTHS[options.truth].needs}); use --operator sim")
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
        writable_folder(rec, "--record", create=False)  # read-only, under a file: found before any work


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
    links_flag.apply(args, None if real_bin else suite.get("scenes"))
    scenes = sorted({s["scene"] for s in suite["scenarios"]})  # of the whole suite: --limit keeps the identity
    if args.limit is not None:
        suite["scenarios"] = suite["scenarios"][: args.limit]
    options = _options(args, suite)
    if args.robot == "sim":
        validate_against_scenes(suite, Path(args.suite))
        from unograsp.scene import read_scene_info
        from unograsp.sim.world import plans_from_objects

        for name in scenes:  # every object's asset installed here, before any work
            plans_from_objects(read_scene_info(Path(suite["scenes"]) / name).objects)
    elif args.robot == "replay":  # every recording read once before any work: a bad one is found now
        from unograsp.robot.replay import load_episode
        from unograsp.runs import inside

        for s in suite["scenarios"]:
            load_episode(inside(suite["scenes"], s["scene"], f"--suite {args.suite}: scenario {s['id']}"))
    # The scene (or episode) folders the run reads, not their parent: a run folder beside them is fine.
    read = [] if real_bin else [("the suite's scene", Path(suite["scenes"]) / s) for s in scenes]
    check_disjoint([("--out", args.out), ("--record", args.record)],
                   [("--suite", args.suite), *read, *reasoner_flags.input_paths(args)])
    out = writable_folder(args.out, "--out")
    with OutputLock(out):  # one writer per run folder
        identity = experiment.identity(options, Path(args.suite), suite["scenes"], [] if real_bin else scenes)
        experiment.start(out, identity, restart=args.restart,
                         options={**{k: v for k, v in vars(args).items() if not k.startswith("_")},
                                  "truth": options.truth})  # the truth as resolved (--truth left open)
        experiment.run_seeds(out, suite, options)
        return 0
