"""Run many scenes: in this process, on a local process pool, or as Ray tasks.

Every executor calls the same :func:`run_one` per scene index, and a scene's
content depends only on (config, index), so the outputs are identical
whatever runs them. Workers keep their generator (GL context, asset caches)
between scenes. A scene whose every attempt fails, or that hits an
unexpected error, is counted and skipped; when a worker process dies, the
scene that killed it is found by rerunning the suspects alone, and every
other scene is still made.
"""

from __future__ import annotations

import os
import resource
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path

from unograsp.runs import write_bytes_atomic
from unograsp.scene import DONE_MARKER, save_scene

from .generate import SceneGenerationError, SceneGenerator, scene_id
from .plan import GenConfig

_WORKER: dict = {}  # per process: the generator for the current config


def _generator(cfg: GenConfig) -> SceneGenerator:
    gen = _WORKER.get("gen")
    if gen is None or gen.cfg != cfg:
        if gen is not None:
            gen.close()
        gen = _WORKER["gen"] = SceneGenerator(cfg)
    return gen


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux reports KiB


def _failure_row(index: int, attempts: int, failures: list[str], error: str) -> dict:
    return {"index": index, "ok": False, "attempts": attempts, "failures": failures, "error": error,
            "pid": os.getpid(), "peak_rss_mb": _peak_rss_mb()}


def run_one(cfg: GenConfig, index: int, out: str | os.PathLike) -> dict:
    """Generate scene ``index`` and save it under ``out``; return its summary row.

    Never raises for a bad scene: every attempt failing, an unexpected error
    (a bug, a full disk) or a failed write all become a row with ``ok`` false,
    so one scene cannot end the run.
    """
    gen = _generator(cfg)
    try:
        res = gen.generate(index)
    except SceneGenerationError as exc:
        return _failure_row(index, cfg.max_attempts, exc.failures, str(exc))
    except Exception as exc:  # noqa: BLE001 - reported and counted, never lost
        # The generator's GL state may be half-way through a render: start afresh.
        _WORKER.pop("gen", None)
        gen.close()
        msg = f"{type(exc).__name__}: {exc}"
        return _failure_row(index, 1, [msg], f"{scene_id(index)}: unexpected error: {msg}")
    t = time.perf_counter()
    try:
        save_scene(res.scene, Path(out) / scene_id(index))
    except OSError as exc:
        import shutil

        from unograsp.runs import NO_SPACE

        shutil.rmtree(Path(out) / scene_id(index), ignore_errors=True)  # no half-written scene stays behind
        row = _failure_row(index, res.attempts, res.failures + [f"write: {exc}"],
                           f"{scene_id(index)}: could not write ({exc})")
        row["no_space"] = exc.errno in NO_SPACE  # the run stops: every later scene would fail the same way
        return row
    timings = dict(res.timings, save=time.perf_counter() - t)
    return {"timings": timings, "index": index, "ok": True, "attempts": res.attempts, "failures": res.failures,
            "views": len(res.scene.views), "objects": len(res.scene.objects), "seconds": res.seconds,
            "pid": os.getpid(), "peak_rss_mb": _peak_rss_mb()}


def _init_worker(threads_per_worker: int) -> None:
    # Mesa's llvmpipe starts a thread per core in every process; with one
    # process per core that oversubscribes the machine.
    os.environ.setdefault("LP_NUM_THREADS", str(threads_per_worker))
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _pool_task(cfg_dict: dict, out: str, index: int) -> dict:
    return run_one(GenConfig.from_dict(cfg_dict), index, out)


def _crash_row(index: int) -> dict:
    return {"index": index, "ok": False, "attempts": 0, "failures": ["worker process crashed"],
            "error": f"{scene_id(index)}: the worker process crashed on it (also when run alone)"}


def _error_row(index: int, exc: BaseException) -> dict:
    # e.g. a result that cannot be unpickled; run_one itself never raises for a bad scene
    return {"index": index, "ok": False, "attempts": 0, "failures": [repr(exc)],
            "error": f"{scene_id(index)}: worker error ({type(exc).__name__}: {exc})"}


def _close_generator() -> None:
    gen = _WORKER.pop("gen", None)
    if gen is not None:
        gen.close()


def run_local(cfg: GenConfig, indices: Iterable[int], out: str | os.PathLike, workers: int,
              on_result: Callable[[dict], None]) -> None:
    """Run the scenes on ``workers`` processes (in this process when 1); ``on_result`` gets each row.

    When a worker process dies (a driver segfault, the OOM killer), the scenes
    it and its siblings had in flight are each run again alone: an innocent
    one then succeeds, the culprit is reported as crashed, and the rest of the
    run continues on a fresh pool. No other scene is lost (:func:`unograsp.workers.run_units`).
    """
    from unograsp.workers import run_units

    threads = max(1, (os.cpu_count() or 1) // max(1, workers))
    run_units(partial(_pool_task, cfg.to_dict(), str(out)), indices, workers=workers,
              on_result=lambda _, row: on_result(row), on_error=_error_row, on_crash=_crash_row,
              initializer=partial(_init_worker, threads), cleanup=_close_generator)


def _ray_task(cfg_dict: dict, index: int) -> dict:
    """Generate one scene on a Ray worker and send its files back (no shared file system needed)."""
    tmp = Path(tempfile.mkdtemp(prefix="unograsp-ray-"))
    try:
        row = run_one(GenConfig.from_dict(cfg_dict), index, tmp)
        d = tmp / scene_id(index)
        if row["ok"]:
            row["files"] = {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.name != DONE_MARKER}
        return row
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _write_files(out: Path, index: int, files: dict[str, bytes]) -> None:
    d = out / scene_id(index)
    d.mkdir(parents=True, exist_ok=True)
    (d / DONE_MARKER).unlink(missing_ok=True)
    for name, data in files.items():
        write_bytes_atomic(d / name, data, durable=False)
    write_bytes_atomic(d / DONE_MARKER, b"")  # last, as save_scene does


def run_ray(cfg: GenConfig, indices: Iterable[int], out: str | os.PathLike, workers: int,
            address: str | None, on_result: Callable[[dict], None]) -> None:
    """Run the scenes as Ray tasks (``ray.init()`` locally with ``workers`` CPUs, or on ``address``)."""
    from unograsp.workers import run_units

    out = Path(out)

    def land(index: int, row: dict) -> None:
        files = row.pop("files", None)
        if row["ok"] and files is not None:
            try:
                _write_files(out, index, files)
            except OSError as exc:
                row.update(ok=False, error=f"{scene_id(index)}: could not write ({exc})")
        on_result(row)

    def failed(index: int, exc: BaseException) -> dict:  # a lost worker costs this scene only
        return {"index": index, "ok": False, "attempts": 0, "failures": [f"ray task failed: {type(exc).__name__}"],
                "error": f"{scene_id(index)}: ray task failed ({type(exc).__name__})"}

    run_units(partial(_ray_task, cfg.to_dict()), indices, backend="ray", workers=workers, ray_address=address,
              on_result=land, on_error=failed, ray_retries=2)
