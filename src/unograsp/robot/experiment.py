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
from unograsp.runs import (check_resume, file_digest, fingerprint, folder_digest, read_identity, write_json_atomic,
                           write_text_atomic)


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
_NOT_IN_IDENTITY = ("api_key_env", "rpm", "retries", "base_url")  # the server's address: the model is kept


def identity(specs: list, suite_path: Path, root: str, scene_names: list[str], *, mode: str, executor: str, arm: str,
             robot: str, operator: str, setting: str, seed: int, images: bool, icl_bench: str | None,
             icl_split: str, truth: str, min_overlap: float, seeds: int, defer_below: float,
             perception: str = "ideal") -> dict:
    """What this run's results depend on: the suite's and its scenes' content, the options, the reasoners.

    ``--limit``, ``--workers`` and ``--backend`` are left out: a scenario's
    result does not depend on them, so a longer run may continue a shorter one.
    ``icl_bench`` is the bench of the ICL examples (None: no ICL).
    """
    scenes = {name: folder_digest(Path(root) / name) for name in scene_names}
    icl = None
    if icl_bench is not None:
        bench = Path(icl_bench)
        files = sorted(p for p in bench.glob(f"{icl_split}_*") if p.is_file())
        icl = {"split": icl_split, "files": {p.name: file_digest(p) for p in files}}
    return fingerprint(command="robot run", suite=file_digest(suite_path), scenes=scenes,
                       reasoners=[{"name": s.name, "settings": {k: v for k, v in sorted(s.given.items())
                                                                if k not in _NOT_IN_IDENTITY}} for s in specs],
                       mode=mode, executor=executor, arm=arm, robot=robot, operator=operator,
                       setting=setting, seed=seed, images=images, icl=icl,
                       truth=truth, min_overlap=min_overlap, seeds=seeds, defer_below=defer_below,
                       **({} if perception == "ideal" else {"perception": perception}))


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


def run_seeds(out: Path, suite: dict, specs: list, *, reasoners: list[str], mode: str, executor: str, arm: str,
              truth: str, min_overlap: float, setting: str, seed: int, seeds: int, images: bool, animate: bool,
              workers: int, backend: str, robot: str, operator: str, defer_below: float, record: str | None,
              quiet: bool = False, perception: str = "ideal") -> dict:
    """Play the suite for every seed ``seed .. seed + seeds - 1``, write the results and print the table.

    The caller holds OUT's :class:`~unograsp.runs.OutputLock` and has called
    :func:`start`. One seed writes into OUT, several into OUT/seedS/ and their
    means with intervals into OUT. Returns the results written to OUT.
    """
    from unograsp.robot.results import aggregate, combine_seeds, print_table
    from unograsp.robot.runner import run_all

    if robot == "sim":
        from unograsp.sim.gl import check_gl

        check_gl()
    opts = {"reasoners": list(reasoners), "mode": mode, "executor": executor, "arm": arm,
            "out": str(out), "truth": truth, "min_overlap": min_overlap,
            "setting": setting, "seed": seed, "images": images, "animate": animate,
            "workers": workers, "backend": backend, "specs": specs, "robot": robot,
            "operator": operator, "defer_below": defer_below,
            "record": str(Path(record).resolve()) if record else None, "perception": perception}
    meta = {"robot": robot, "operator": operator, "arm": arm, "truth": truth,
            "min_overlap": min_overlap, "setting": setting, "defer_below": defer_below}
    if perception != "ideal":
        meta["perception"] = perception
    seed_list = [seed + k for k in range(seeds)]
    order = {s["id"]: k for k, s in enumerate(suite["scenarios"])}
    t0 = time.perf_counter()
    per_seed = []
    for seed in seed_list:
        sub = out if len(seed_list) == 1 else out / f"seed{seed}"
        rows: list[dict] = []
        label = "robot" if len(seed_list) == 1 else f"robot seed {seed}"
        # A person answering at the terminal gets no progress bar between the questions.
        with progress_bar(len(suite["scenarios"]), disable=quiet or operator == "human",
                          label=label) as advance:
            def on_rows(r: list[dict]) -> None:
                rows.extend(r)
                ok = sum(x["result"]["success"] for x in r)
                advance(note=f"{r[0]['scenario'] if r else ''}: {ok}/{len(r)} succeeded")

            run_all(suite, opts | {"seed": seed, "out": str(sub)}, on_rows)
        rows.sort(key=lambda r: (order[r["scenario"]], r["reasoner"]))
        results = aggregate(rows, mode, executor, seed, len(suite["scenarios"]), **meta)
        write(sub, results, rows)
        per_seed.append(results)
    results = per_seed[0]
    if len(seed_list) > 1:
        results = dict(results, over_seeds=combine_seeds(per_seed), per_seed=[f"seed{s}" for s in seed_list])
        write(out, results, None)
    if record:
        from unograsp.robot.scenarios import write_replay_suite

        print(f"recorded {len(suite['scenarios'])} episode(s): replay with --robot replay --suite "
              f"{write_replay_suite(suite, Path(record))}", file=sys.stderr)
    print_table(results)
    print(f"{len(suite['scenarios'])} scenarios, {len(reasoners)} reasoner(s), {len(seed_list)} seed(s), "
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
