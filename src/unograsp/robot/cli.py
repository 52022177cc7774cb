"""The robot experiment in simulation (``unograsp robot scenarios|run``), spec §7.

``scenarios`` picks a suite (scene, target, prompt) by the target's
difficulty; ``run`` plays the step-wise protocol on MuJoCo with real physics
for one or more reasoners, in ``paper`` mode (reset after every try) or
``closed`` mode (no reset), with the ``lift`` or ``grasp`` executor, and
writes OUT/results.json, OUT/results.md, OUT/steps/*.jsonl (resumable) and
per-step images under OUT/images/.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

from unograsp.errors import UsageError, writable_file, writable_folder
from unograsp.progress import progress_bar
from unograsp.runs import (OutputLock, check_resume, file_digest, fingerprint, folder_digest, read_identity,
                           write_json_atomic, write_text_atomic)
from unograsp.reasoners import spec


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
    spec.add_arguments(r, icl_bench=True)  # the reasoner flags, as for `unograsp infer`


def run(args: argparse.Namespace) -> int:
    if args.robot_command == "scenarios":
        return _scenarios(args)
    if args.robot_command == "run":
        return _run(args)
    raise UsageError("choose a robot command: scenarios or run")


def _scenarios(args) -> int:
    from unograsp.robot.scenarios import make_suite

    if args.n < 1:
        raise UsageError(f"--n {args.n}: must be at least 1")
    if not 0.0 < args.min_overlap < 1.0:
        raise UsageError(f"--min-overlap {args.min_overlap}: must be between 0 and 1")
    out = writable_file(args.out, "--out")
    suite = make_suite(Path(args.scenes), args.n, args.seed, physics=not args.no_physics,
                       min_overlap=args.min_overlap)
    write_json_atomic(out, suite)
    c = suite["counts"]
    print(f"{len(suite['scenarios'])} scenarios (Easy {c['Easy']}, Medium {c['Medium']}, Hard {c['Hard']}; "
          f"{suite['distinct_models']} object models) -> {out}")
    a = suite.get("agreement")
    if a:
        print(f"image vs physics on {a['scenes']} scenes: {a['image_edges_unconfirmed']} of {a['image_edges']} "
              f"image edges (overlap >= {a['min_overlap']}) not confirmed by physics; {a['supports_missed']} of "
              f"{a['supports']} supports missed by the image; levels by removals differ in "
              f"{a['levels_differ']} of {len(suite['scenarios'])} scenarios (image {_lv(a['levels']['image'])}; "
              f"physics {_lv(a['levels']['physics'])}); {a['removals_over_k_max']} need more removals than k_max")
    if len(suite["scenarios"]) < args.n:
        print(f"fewer than the {args.n} asked for: the scenes hold too few targets of some level; "
              "generate more scenes", file=sys.stderr)
    return 0


def _lv(counts: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items())


def _check_run(args, suite: dict) -> list:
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
    spec.check_flags(args)
    specs = [spec.from_args(args, name, icl_bench=args.icl_bench) for name in args.reasoner]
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


def _check_robot(args) -> None:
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


# Reasoner flags that change how answers are fetched, not what they are.
_NOT_IN_IDENTITY = ("api_key_env", "rpm", "retries", "base_url")  # the server's address: the model is kept


def _identity(args, specs: list, suite_path: Path, root: str, scene_names: list[str]) -> dict:
    """What this run's results depend on: the suite's and its scenes' content, the options, the reasoners.

    ``--limit``, ``--workers`` and ``--backend`` are left out: a scenario's
    result does not depend on them, so a longer run may continue a shorter one.
    """
    scenes = {name: folder_digest(Path(root) / name) for name in scene_names}
    icl = None
    if args.icl:
        bench = Path(args.icl_bench)
        files = sorted(p for p in bench.glob(f"{args.icl_split}_*") if p.is_file())
        icl = {"split": args.icl_split, "files": {p.name: file_digest(p) for p in files}}
    return fingerprint(command="robot run", suite=file_digest(suite_path), scenes=scenes,
                       reasoners=[{"name": s.name, "settings": {k: v for k, v in sorted(s.given.items())
                                                                if k not in _NOT_IN_IDENTITY}} for s in specs],
                       mode=args.mode, executor=args.executor, arm=args.arm, robot=args.robot, operator=args.operator,
                       setting=args.setting, seed=args.seed, images=not args.no_images, icl=icl,
                       truth=args.truth, min_overlap=args.min_overlap, seeds=args.seeds, defer_below=args.defer_below)


def _start(args, out: Path, identity: dict) -> None:
    """Resume only what this very run made (else exit 2 naming what differs); ``--restart`` clears OUT first."""
    import shutil

    cfg = out / "run_config.json"
    if args.restart:
        for name in ("steps", "images"):
            shutil.rmtree(out / name, ignore_errors=True)
        for seed_dir in out.glob("seed*"):  # --seeds K: one folder per seed
            if seed_dir.is_dir():
                shutil.rmtree(seed_dir, ignore_errors=True)
        for name in ("run_config.json", "results.json", "results.md", "episodes.jsonl"):
            (out / name).unlink(missing_ok=True)
    elif cfg.exists() or (out / "steps").is_dir() or any(p.is_dir() for p in out.glob("seed*/steps")):
        stored = read_identity(cfg)
        if stored is None:
            raise UsageError(f"--out {out}: holds step logs without their run_config.json, so a resume "
                             "cannot be checked; use another --out or --restart")
        check_resume(stored, identity, f"--out {out}")
    write_json_atomic(cfg, {"command": "robot run", "identity": identity, "argv": sys.argv,
                            "args": {k: v for k, v in sorted(vars(args).items()) if not k.startswith("_")}})


def _run(args) -> int:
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
        _start(args, out, _identity(args, specs, Path(args.suite), suite["scenes"], [] if real_bin else scenes))
        return _run_locked(args, out, suite, specs)


def _run_locked(args, out: Path, suite: dict, specs: list) -> int:
    from unograsp.robot.results import aggregate, combine_seeds, print_table
    from unograsp.robot.runner import run_all

    if args.robot == "sim":
        from unograsp.sim.gl import check_gl

        check_gl()
    opts = {"reasoners": list(args.reasoner), "mode": args.mode, "executor": args.executor, "arm": args.arm,
            "out": str(out), "truth": args.truth, "min_overlap": args.min_overlap,
            "setting": args.setting, "seed": args.seed, "images": not args.no_images, "animate": args.animate,
            "workers": args.workers, "backend": args.backend, "specs": specs, "robot": args.robot,
            "operator": args.operator, "defer_below": args.defer_below,
            "record": str(Path(args.record).resolve()) if args.record else None}
    meta = {"robot": args.robot, "operator": args.operator, "arm": args.arm, "truth": args.truth,
            "min_overlap": args.min_overlap, "setting": args.setting, "defer_below": args.defer_below}
    seeds = [args.seed + k for k in range(args.seeds)]
    order = {s["id"]: k for k, s in enumerate(suite["scenarios"])}
    t0 = time.perf_counter()
    per_seed = []
    for seed in seeds:
        sub = out if len(seeds) == 1 else out / f"seed{seed}"
        rows: list[dict] = []
        label = "robot" if len(seeds) == 1 else f"robot seed {seed}"
        # A person answering at the terminal gets no progress bar between the questions.
        with progress_bar(len(suite["scenarios"]), disable=args.quiet or args.operator == "human",
                          label=label) as advance:
            def on_rows(r: list[dict]) -> None:
                rows.extend(r)
                ok = sum(x["result"]["success"] for x in r)
                advance(note=f"{r[0]['scenario'] if r else ''}: {ok}/{len(r)} succeeded")

            run_all(suite, opts | {"seed": seed, "out": str(sub)}, on_rows)
        rows.sort(key=lambda r: (order[r["scenario"]], r["reasoner"]))
        results = aggregate(rows, args.mode, args.executor, seed, len(suite["scenarios"]), **meta)
        _write(sub, results, rows)
        per_seed.append(results)
    results = per_seed[0]
    if len(seeds) > 1:
        results = dict(results, over_seeds=combine_seeds(per_seed), per_seed=[f"seed{s}" for s in seeds])
        _write(out, results, None)
    if args.record:
        from unograsp.robot.scenarios import write_replay_suite

        print(f"recorded {len(suite['scenarios'])} episode(s): replay with --robot replay --suite "
              f"{write_replay_suite(suite, Path(args.record))}", file=sys.stderr)
    print_table(results)
    print(f"{len(suite['scenarios'])} scenarios, {len(args.reasoner)} reasoner(s), {len(seeds)} seed(s), "
          f"{time.perf_counter() - t0:.1f} s -> {out / 'results.json'}", file=sys.stderr)
    return 0


def _write(out: Path, results: dict, rows: list[dict] | None) -> None:
    """results.json, results.md and (one seed's folder) episodes.jsonl, each written atomically."""
    from unograsp.robot.results import markdown_table

    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "results.json", results, sort_keys=True)
    if rows is not None:
        write_text_atomic(out / "episodes.jsonl", "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
    write_text_atomic(out / "results.md", markdown_table(results))
