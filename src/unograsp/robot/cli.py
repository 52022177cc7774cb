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
import json
import sys
import time
from pathlib import Path

from unograsp.errors import UsageError
from unograsp.progress import progress_bar


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="robot_command", metavar="scenarios|run", parser_class=type(p))
    s = sub.add_parser("scenarios", help="pick a suite of (scene, target, prompt) by difficulty")
    s.add_argument("--scenes", required=True, help="folder of generated scenes (generate --robot-ready)")
    s.add_argument("--out", required=True, help="suite JSON to write")
    s.add_argument("--n", type=int, default=30, help="scenarios, split evenly over Easy/Medium/Hard (default 30)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--min-overlap", type=float, default=0.01,
                   help="image truth's least amodal overlap, for the image/physics agreement (default 0.01)")
    s.add_argument("--no-physics", action="store_true",
                   help="skip the image/physics agreement (which rebuilds every chosen scene in MuJoCo)")
    r = sub.add_parser("run", help="run the step-wise protocol for one or more reasoners")
    r.add_argument("--suite", required=True, help="suite JSON from `unograsp robot scenarios`")
    r.add_argument("--reasoner", action="append", required=True, help="an `infer` reasoner; repeatable")
    r.add_argument("--mode", choices=("paper", "closed"), default="paper")
    r.add_argument("--executor", choices=("lift", "grasp"), default="lift")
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
    r.add_argument("--limit", type=int, help="only the first N scenarios")
    r.add_argument("--workers", type=int, default=1, help="worker processes (or Ray CPUs)")
    r.add_argument("--backend", choices=("local", "ray"), default="local", help="where scenarios run")
    r.add_argument("--no-images", action="store_true", help="no per-step images")
    r.add_argument("--animate", action="store_true", help="a GIF per scenario (needs imageio)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    for flag in ("--model", "--style", "--base-url", "--api-key-env"):
        r.add_argument(flag, help="as for `unograsp infer`")
    r.add_argument("--temperature", type=float)
    r.add_argument("--max-new-tokens", type=int)
    r.add_argument("--min-pixels", type=int)
    r.add_argument("--max-pixels", type=int)
    r.add_argument("--rpm", type=float)
    r.add_argument("--retries", type=int)
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="extra reasoner setting")
    r.add_argument("--icl", action="store_true", help="ICL examples (from --icl-bench)")
    r.add_argument("--icl-bench", help="benchmark folder the ICL examples come from")
    r.add_argument("--icl-split", default="train")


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
    suite = make_suite(Path(args.scenes), args.n, args.seed, physics=not args.no_physics,
                       min_overlap=args.min_overlap)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(suite, indent=1) + "\n")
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


def _check_run(args, suite: dict) -> None:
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
    if args.icl and not args.icl_bench:
        raise UsageError("--icl needs --icl-bench (a benchmark whose train split gives the examples)")
    if args.icl:
        for name in args.reasoner:
            if not reasoners.takes(name, "examples"):
                raise UsageError(f"--icl does not apply to the {name} reasoner")
    if not suite["scenarios"]:
        raise UsageError(f"--suite {args.suite}: holds no scenarios")
    if args.arm != "none":
        if args.executor != "grasp":
            raise UsageError(f"--arm {args.arm} needs --executor grasp")
        from unograsp.robot.arm import require_mink

        require_mink()
    out = Path(args.out)
    cfg = out / "run_config.json"
    if cfg.is_file():
        old = json.loads(cfg.read_text()).get("identity", {})
        new = _identity(args)
        diff = [k for k in new if old.get(k) != new[k]]
        if diff:
            raise UsageError(f"--out {out} holds a run with other settings ({', '.join(diff)}); use another --out")


def _identity(args) -> dict:
    return {"suite": str(Path(args.suite).resolve()), "reasoners": list(args.reasoner), "mode": args.mode,
            "executor": args.executor, "setting": args.setting, "seed": args.seed, "limit": args.limit,
            "model": args.model, "style": args.style, "icl": args.icl,
            # Only when set, so that runs from before --arm, --truth, --min-overlap and --seeds existed resume.
            **({"arm": args.arm} if args.arm != "none" else {}),
            **({"truth": args.truth} if args.truth != "image" else {}),
            **({"min_overlap": args.min_overlap} if args.min_overlap != 0.01 else {}),
            **({"seeds": args.seeds} if args.seeds != 1 else {})}


def _run(args) -> int:
    from unograsp.robot.results import aggregate, combine_seeds, print_table
    from unograsp.robot.runner import REASONER_FLAGS, run_all
    from unograsp.robot.scenarios import load_suite

    suite = load_suite(Path(args.suite))
    if args.limit is not None:
        suite["scenarios"] = suite["scenarios"][: max(0, args.limit)]
    _check_run(args, suite)
    from unograsp.sim.gl import check_gl

    check_gl()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "run_config.json").write_text(json.dumps({
        "command": "robot run", "identity": _identity(args), "argv": sys.argv,
        "args": {k: v for k, v in sorted(vars(args).items()) if not k.startswith("_")}}, indent=1, default=str))
    opts = {"reasoners": list(args.reasoner), "mode": args.mode, "executor": args.executor, "arm": args.arm,
            "out": str(out), "truth": args.truth, "min_overlap": args.min_overlap,
            "setting": args.setting, "seed": args.seed, "images": not args.no_images, "animate": args.animate,
            "workers": args.workers, "backend": args.backend, "set": args.set, "icl": args.icl,
            "icl_bench": args.icl_bench, "icl_split": args.icl_split,
            **{k: getattr(args, k) for k in REASONER_FLAGS}}
    meta = {"robot": "sim", "arm": args.arm, "truth": args.truth, "min_overlap": args.min_overlap,
            "setting": args.setting}
    seeds = [args.seed + k for k in range(args.seeds)]
    order = {s["id"]: k for k, s in enumerate(suite["scenarios"])}
    t0 = time.perf_counter()
    per_seed = []
    for seed in seeds:
        sub = out if len(seeds) == 1 else out / f"seed{seed}"
        rows: list[dict] = []
        label = "robot" if len(seeds) == 1 else f"robot seed {seed}"
        with progress_bar(len(suite["scenarios"]), disable=args.quiet, label=label) as advance:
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
    print_table(results)
    print(f"{len(suite['scenarios'])} scenarios, {len(args.reasoner)} reasoner(s), {len(seeds)} seed(s), "
          f"{time.perf_counter() - t0:.1f} s -> {out / 'results.json'}", file=sys.stderr)
    return 0


def _write(out: Path, results: dict, rows: list[dict] | None) -> None:
    from unograsp.robot.results import markdown_table

    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    if rows is not None:
        (out / "episodes.jsonl").write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
    (out / "results.md").write_text(markdown_table(results))
