"""Run a suite: scenarios on local worker processes (or Ray), each logging its steps, then the results.

A scenario is the unit of work. Its worker rebuilds the bin from the scene
folder, runs the episode(s) and appends every step to
``OUT/steps/{scenario}.jsonl``; a finished episode adds an ``episode_done``
line. A rerun skips finished episodes and replays logged steps, so results
after ``kill -9`` and a rerun are the same bytes as an uninterrupted run.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

from unograsp.robot.loop import Contestant, Episode, Scenario, StepLog
from unograsp.robot.observe import MIN_EDGE_RATIO

_WORKER: dict = {}

REASONER_FLAGS = ("model", "style", "base_url", "api_key_env", "temperature", "max_new_tokens", "min_pixels",
                  "max_pixels", "rpm", "retries")


def contestants(opts: dict) -> list[Contestant]:
    """The run's reasoners, built with ``infer``'s own construction (flags and ICL included)."""
    from unograsp import reasoners
    from unograsp.infer import make_reasoner

    reasoners.available()  # fills the registry (a fresh worker process starts empty)
    out = []
    for name in opts["reasoners"]:
        # A reasoner that reads the bench (the oracle and its GT) is built on every step's one-image folder.
        per_step = reasoners.takes(name, "bench")

        def make(bench_dir: str, name=name, per_step=per_step) -> Any:
            # ICL examples come from --icl-bench; a bench reader (the oracle) reads this step's folder.
            bench = bench_dir if per_step else (opts.get("icl_bench") or bench_dir)
            ns = argparse.Namespace(reasoner=name, bench=bench, split="test",
                                    setting=opts["setting"], set=list(opts.get("set", [])), icl=opts.get("icl", False),
                                    icl_split=opts.get("icl_split", "train"), no_cache=True, cache=None,
                                    **{k: opts.get(k) for k in REASONER_FLAGS})
            reasoner, _ = make_reasoner(ns, Path(bench_dir) / "robot.jsonl")
            return reasoner

        out.append(Contestant(name, make, per_step=per_step))
    return out


def _contestants_cached(opts: dict) -> list[Contestant]:
    key = repr(sorted((k, repr(v)) for k, v in opts.items()))
    if _WORKER.get("key") != key:
        _WORKER["key"], _WORKER["contestants"] = key, contestants(opts)
    return _WORKER["contestants"]


def run_scenario(sc_dict: dict, scenes_root: str, opts: dict) -> list[dict]:
    """Every episode of one scenario; returns rows {scenario, difficulty, reasoner, result}."""
    from unograsp.robot.sim import SimRobot

    sc = Scenario.from_dict(sc_dict)
    out_dir = Path(opts["out"])
    log = StepLog(out_dir / "steps" / f"{sc.id}.jsonl")
    images = out_dir / "images" if opts.get("images", True) else None
    scene_dir = Path(scenes_root) / sc.scene
    rows = []
    try:
        cs = _contestants_cached(opts)
        todo = [c for c in cs if _episode_key(opts["mode"], c.name) not in log.done]
        if todo:
            t = time.perf_counter()
            robot = SimRobot(scene_dir, executor=opts["executor"], camera=sc_dict.get("camera", "top"),
                             seed=opts["seed"], arm=opts.get("arm", "none"))
            # One world per scenario: closed episodes start from its first state, restored exactly.
            ep = Episode(robot, sc, cs if opts["mode"] == "paper" else todo, log, setting=opts["setting"],
                         seed=opts["seed"], images=images, truth=opts.get("truth", "image"),
                         min_overlap=opts.get("min_overlap", MIN_EDGE_RATIO))
            ep.seconds_build = time.perf_counter() - t
            try:
                if opts["mode"] == "paper":
                    # Paper mode shares one state among all reasoners: a partly done episode reruns them all
                    # (logged steps are replayed, not asked again).
                    res = ep.run_paper()
                    for c in cs:
                        if _episode_key("paper", c.name) not in log.done:
                            log.append({"episode_done": _episode_key("paper", c.name),
                                        "result": res[c.name].to_dict()})
                else:
                    for c in todo:
                        log.append({"episode_done": _episode_key("closed", c.name),
                                    "result": ep.run_closed(c).to_dict()})
            finally:
                ep.close()
        for c in cs:
            row = log.done[_episode_key(opts["mode"], c.name)]
            rows.append({"scenario": sc.id, "difficulty": sc.difficulty, "reasoner": c.name, "result": row["result"],
                         "worker_peak_rss_mb": _peak_rss_mb()})
    finally:
        log.close()
    if opts.get("animate"):
        _animate(images, sc.id)
    return rows


def _peak_rss_mb() -> float:
    import resource

    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)  # Linux reports KiB


def _episode_key(mode: str, name: str) -> str:
    return f"{mode}:{name}"


def _animate(images: Path | None, sid: str) -> None:
    from unograsp.robot.draw import save_animation

    if images is None or not (images / sid).is_dir():
        return
    frames = sorted((images / sid).glob("*.png"))
    save_animation(frames, images / f"{sid}.gif")


def _init_worker() -> None:
    import signal

    # Ctrl-C is the parent's to handle: it stops the workers itself, so they print no tracebacks of their own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("LP_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _close_worker() -> None:
    from unograsp.robot.sim import close_renderers

    close_renderers()


def run_all(suite: dict, opts: dict, on_rows) -> None:
    """Run every scenario (``opts['workers']`` processes, or Ray); ``on_rows`` gets each scenario's rows."""
    scs, root, workers = suite["scenarios"], suite["scenes"], int(opts.get("workers", 1))
    if opts.get("backend") == "ray":
        from unograsp.errors import require

        ray = require("ray", "ray")
        started = not ray.is_initialized()
        if started:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        try:
            task = ray.remote(num_cpus=1)(run_scenario)
            refs = [task.remote(s, root, opts) for s in scs]
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                on_rows(ray.get(done[0]))
        finally:
            if started:
                ray.shutdown()
        return
    if workers <= 1:
        try:
            for s in scs:
                on_rows(run_scenario(s, root, opts))
        finally:
            _close_worker()
        return
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, wait

    from unograsp.workers import WorkerPool

    # Ctrl-C or a broken worker ends the pool at once (WorkerPool); what is logged stays, and a rerun resumes.
    with WorkerPool(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker) as pool:
        futs = {pool.submit(run_scenario, s, root, opts) for s in scs}
        while futs:
            done, futs = wait(futs, return_when=FIRST_COMPLETED)
            for f in done:
                on_rows(f.result())
