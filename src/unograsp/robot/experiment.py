"""One ``robot run`` in its folder: the run's identity, the resume check, the seeds played, the results files.

:func:`identity` says what the results depend on, :func:`start` refuses to
resume another run's folder (or clears it), :func:`run_seeds` plays the suite
per seed through :func:`unograsp.robot.runner.run_all` and writes
OUT/results.json, OUT/results.md and OUT/episodes.jsonl (per seed folder when
there are several seeds). :func:`print_suite` says what ``robot scenarios`` chose.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from unograsp.errors import UsageError
from unograsp.progress import progress_bar
from unograsp.robot.options import RunOptions
from unograsp.runs import (check_resume, file_digest, fingerprint, folder_digest, read_identity, settings_identity,
                           write_json_atomic, write_text_atomic)


def print_suite(suite: dict, out: Path, n: int) -> None:
    """What ``robot scenarios`` says of the suite it wrote: counts, the image/physics agreement, a shortfall."""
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
    if len(suite["scenarios"]) < n:
        print(f"fewer than the {n} asked for: the scenes hold too few targets of some level; "
              "generate more scenes", file=sys.stderr)


def _lv(counts: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items())


# Reasoner flags that change how answers are fetched, not what they are.
_NOT_IN_IDENTITY = ("api_key_env", "rpm", "retries")  # how it asks; the server (base_url) is part of the run


def identity(options: RunOptions, suite_path: Path, root: str, scene_names: list[str]) -> dict:
    """What this run's results depend on: the suite's and its scenes' content, the options, the reasoners.

    The options' part is :meth:`RunOptions.identity_parts`; the ICL examples
    (the reasoners' ``--icl-bench`` and split) enter by the content of their files.
    """
    scenes = {name: folder_digest(Path(root) / name) for name in scene_names}
    icl = None
    source = next((s.icl for s in options.specs if s.icl is not None), None)
    if source is not None:
        bench = Path(source.bench)
        files = sorted(p for p in bench.glob(f"{source.split}_*") if p.is_file())
        icl = {"split": source.split, "files": {p.name: file_digest(p) for p in files}}
    return fingerprint(command="robot run", suite=file_digest(suite_path), scenes=scenes,
                       reasoners=[{"name": s.name, "settings": settings_identity(s.given, _NOT_IN_IDENTITY)}
                                  for s in options.specs],
                       icl=icl, **options.identity_parts())


def start(out: Path, identity: dict, restart: bool = False, options: dict | None = None) -> None:
    """Resume only what this very run made (else a UsageError naming what differs); ``restart`` clears OUT first.

    Writes OUT/run_config.json with the identity and ``options`` (the command's).
    """
    import shutil

    cfg = out / "run_config.json"
    if restart:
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
                            "args": dict(sorted((options or {}).items()))})


def run_seeds(out: Path, suite: dict, options: RunOptions) -> dict:
    """Play the suite for every seed ``seed .. seed + seeds - 1``, write the results and print the table.

    The caller holds OUT's :class:`~unograsp.runs.OutputLock` and has called
    :func:`start`. One seed writes into OUT, several into OUT/seedS/ and their
    means with intervals into OUT. Returns the results written to OUT.
    """
    from unograsp.robot.results import aggregate, combine_seeds, print_table
    from unograsp.robot.runner import run_all

    if options.robot == "sim":
        from unograsp.sim.gl import check_gl

        check_gl()
    seed_list = [options.seed + k for k in range(options.seeds)]
    order = {s["id"]: k for k, s in enumerate(suite["scenarios"])}
    t0 = time.perf_counter()
    per_seed = []
    for seed in seed_list:
        sub = out if len(seed_list) == 1 else out / f"seed{seed}"
        rows: list[dict] = []
        label = "robot" if len(seed_list) == 1 else f"robot seed {seed}"
        # A person answering at the terminal gets no progress bar between the questions.
        with progress_bar(len(suite["scenarios"]), disable=options.quiet or options.operator == "human",
                          label=label) as advance:
            def on_rows(r: list[dict]) -> None:
                rows.extend(r)
                ok = sum(x["result"]["success"] for x in r)
                advance(note=f"{r[0]['scenario'] if r else ''}: {ok}/{len(r)} succeeded")

            run_all(suite, options.with_seed(seed), sub, on_rows)
        rows.sort(key=lambda r: (order[r["scenario"]], r["reasoner"]))
        results = aggregate(rows, options.mode, options.executor, seed, len(suite["scenarios"]), **options.meta())
        write(sub, results, rows)
        per_seed.append(results)
    results = per_seed[0]
    if len(seed_list) > 1:
        results = dict(results, over_seeds=combine_seeds(per_seed), per_seed=[f"seed{s}" for s in seed_list])
        write(out, results, None)
    if options.record:
        from unograsp.robot.scenarios import write_replay_suite

        print(f"recorded {len(suite['scenarios'])} episode(s): replay with --robot replay --suite "
              f"{write_replay_suite(suite, Path(options.record))}", file=sys.stderr)
    print_table(results)
    print(f"{len(suite['scenarios'])} scenarios, {len(options.specs)} reasoner(s), {len(seed_list)} seed(s), "
          f"{time.perf_counter() - t0:.1f} s -> {out / 'results.json'}", file=sys.stderr)
    return results


def write(out: Path, results: dict, rows: list[dict] | None) -> None:
    """results.json, results.md and (one seed's folder) episodes.jsonl, each written atomically."""
    from unograsp.robot.results import markdown_table

    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "results.json", results, sort_keys=True)
    if rows is not None:
        write_text_atomic(out / "episodes.jsonl", "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
    write_text_atomic(out / "results.md", markdown_table(results))
