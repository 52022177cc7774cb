"""Run a suite: scenarios on local worker processes (or Ray), each logging its steps, then the results.

A scenario is the unit of work. Its worker rebuilds the bin from the scene
folder, runs the episode(s) and appends every step to
``OUT/steps/{scenario}.jsonl``; a finished episode adds an ``episode_done``
line. A rerun skips finished episodes and replays logged steps, so results
after ``kill -9`` and a rerun are the same bytes as an uninterrupted run.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError
from unograsp.robot.loop import Contestant, Episode, Scenario, StepLog
from unograsp.robot.options import RunOptions

_WORKER: dict = {}


def contestants(opts: RunOptions) -> list[Contestant]:
    """The run's reasoners from their specs (:class:`unograsp.reasoners.spec.ReasonerSpec`, as ``infer`` builds them).

    Each is built once; the oracle is given the step's in-memory answers (the validating truth's graph;
    ``oracle-image``: the image truth's).
    """
    from unograsp import reasoners
    from unograsp.robot.step import StepAnswers

    reasoners.available()  # fills the registry (a fresh worker process starts empty)

    def make(spec) -> Any:
        return lambda answers: spec.build({"setting": opts.setting, "answers": answers})

    return [Contestant(spec.name, make(spec),
                       StepAnswers(getattr(reasoners.factory(spec.name), "answers_from", "truth")))
            for spec in opts.specs]


def _contestants_cached(opts: RunOptions) -> list[Contestant]:
    key = opts.worker_key()
    if _WORKER.get("key") != key:
        _WORKER["key"], _WORKER["contestants"] = key, contestants(opts)
    return _WORKER["contestants"]


def needs_rgb(opts: RunOptions) -> bool:
    """Whether anything in the run reads an observation's RGB frame (a simulator may skip rendering it).

    Step images, animations and recordings do, and so does any reasoner that takes ``rgb`` or opens its
    image file (an unknown factory without these class attributes is assumed to).
    """
    from unograsp import reasoners

    if opts.images or opts.animate or opts.record:
        return True
    reasoners.available()
    for spec in opts.specs:
        f = reasoners.factory(spec.name)
        if "rgb" in getattr(f, "inputs", {"rgb"}) or getattr(f, "reads_image_file", True):
            return True
    return False


def _images_whole(log: StepLog, folder: Path, name: str) -> bool:
    """Whether every logged step of reasoner ``name`` has its whole image in ``folder`` (names as the loop's)."""
    from unograsp.runs import image_whole

    return all(image_whole(folder / f"{episode.replace(':', '-')}_{step:02d}_{reasoner}.png")
               for episode, step, reasoner in log.rows if reasoner == name)


def run_scenario(sc_dict: dict, scenes_root: str, opts: RunOptions, out: str) -> list[dict]:
    """Every episode of one scenario, logged under ``out``; returns rows {scenario, difficulty, reasoner, result}."""
    from unograsp.robot import robots
    from unograsp.robot.operators import make_operator
    from unograsp.runs import safe_name

    sc = Scenario.from_dict(sc_dict)
    out_dir = Path(out)
    log = StepLog(out_dir / "steps" / f"{safe_name(sc.id, 'scenario id')}.jsonl")  # an id never leaves OUT
    images = out_dir / "images" if opts.images else None
    scene_dir = Path(scenes_root) / sc.scene
    rows = []
    try:
        cs = _contestants_cached(opts)
        # A finished episode runs again (its steps replayed from the log, nothing asked) when one of its
        # step images is missing or damaged: that is how a rerun redraws them.
        todo = [c for c in cs if _episode_key(opts.mode, c.name) not in log.done
                or (images is not None and not _images_whole(log, images / sc.id, c.name))]
        if todo:
            t = time.perf_counter()
            ctx = robots.RobotContext(scene_dir, dict(sc_dict), executor=opts.executor, arm=opts.arm,
                                      seed=opts.seed, camera=sc_dict.get("camera", "top"))
            robot = robots.make(opts.robot, ctx)
            if opts.perception != "ideal":  # every observation through the models (robot.perceived)
                from unograsp.robot.perceived import frame_key, wrap

                robot = wrap(robot, opts.perception, frame_key(sc.id, opts.seed))
            if callable(getattr(robot, "check_run", None)):  # a recording replays only the run it recorded
                robot.check_run(opts.recorded())
            if opts.animate and hasattr(robot, "films"):  # a simulator: a GIF per execution too
                robot.films = out_dir / "images"
            if hasattr(robot, "render_rgb"):
                robot.render_rgb = needs_rgb(opts)
            recorder = None
            if opts.record:
                from unograsp.robot.operators import resets_itself
                from unograsp.robot.replay import Recorder

                if not resets_itself(robot):
                    raise UsageError(f"--record: the {opts.robot} robot cannot reset its bin in software, "
                                     "so its states cannot be named; record a simulator or a replay")
                robot = recorder = Recorder(robot, Path(opts.record) / sc.id,
                                            {"scenario": sc.id, "seed": opts.seed, **opts.recorded()})
            pictures = out_dir / "operator" / safe_name(sc.id, "scenario id")  # a person's labelled states
            # One world per scenario: closed episodes start from its first state, restored exactly.
            ep = Episode(robot, sc, cs if opts.mode == "paper" else todo, log, opts, images=images,
                         operator=make_operator(opts.operator, robot, min_overlap=opts.min_overlap,
                                                pictures=pictures))
            ep.seconds_build = time.perf_counter() - t
            try:
                if opts.mode == "paper":
                    # Paper mode shares one state among all reasoners: a partly done episode reruns them all
                    # (logged steps are replayed, not asked again).
                    res = ep.run_paper()
                    if recorder is not None:
                        recorder.write()
                    for c in cs:
                        if _episode_key("paper", c.name) not in log.done:
                            log.append({"episode_done": _episode_key("paper", c.name),
                                        "result": res[c.name].to_dict()})
                else:
                    for c in todo:
                        result = ep.run_closed(c)
                        if recorder is not None:
                            recorder.write()  # after each episode: a killed run keeps the finished ones
                        if _episode_key("closed", c.name) not in log.done:
                            log.append({"episode_done": _episode_key("closed", c.name), "result": result.to_dict()})
            finally:
                ep.close()
        for c in cs:
            row = log.done[_episode_key(opts.mode, c.name)]
            rows.append({"scenario": sc.id, "difficulty": sc.difficulty, "reasoner": c.name, "result": row["result"],
                         "worker_peak_rss_mb": _peak_rss_mb()})
    finally:
        log.close()
    if opts.animate:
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
    # "0": llvmpipe rasterizes in the calling thread. With "1" every frame is handed to a helper thread and
    # waited for; the robot renders dozens of small frames per step, and on a busy machine that hand-off
    # cost about 70 ms of wall time per observation for the same CPU (same pixels either way).
    os.environ.setdefault("LP_NUM_THREADS", "0")
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _close_worker() -> None:
    from unograsp.robot.sim import close_renderers

    for c in _WORKER.pop("contestants", []):
        c.close()  # API clients, engines: built once per worker, released at its end
    _WORKER.pop("key", None)
    close_renderers()


def _expected_cost(sc: dict) -> tuple:
    """A scenario's likely run time, for ordering: the removals it needs, then how many objects it holds."""
    return (int(sc.get("k_max") or 0), int(sc.get("num_objects") or 0), {"Hard": 2, "Medium": 1}.get(
        sc.get("difficulty"), 0))


def run_all(suite: dict, opts: RunOptions, out: str | Path, on_rows) -> None:
    """Run every scenario into ``out`` (``opts.workers`` processes, or Ray); ``on_rows`` gets each scenario's rows.

    Through :func:`unograsp.workers.run_units`, the one runner of generate, build
    and robot run: in this process with one worker, else a pool of spawned
    processes (Ctrl-C ends it at once; what is logged stays and a rerun resumes)
    or Ray tasks. Rows come in completion order; the caller sorts them.
    """
    from functools import partial

    from unograsp.workers import run_units

    workers = opts.workers
    scenarios = suite["scenarios"]
    if workers > 1:  # longest first: a long scenario started last would leave the other workers idle at the end
        scenarios = sorted(scenarios, key=_expected_cost, reverse=True)  # results do not depend on the order
    run_units(partial(run_scenario, scenes_root=suite["scenes"], opts=opts, out=str(out)), scenarios,
              backend=opts.backend, workers=workers, on_result=lambda _scenario, rows: on_rows(rows),
              initializer=_init_worker, cleanup=_close_worker)
