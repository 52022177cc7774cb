"""unograsp.workers.run_units: one runner for generate, build and robot run, on every backend.

Units here are tiny functions of an int, so the pool cases cost process start-up only.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import time

import pytest

from unograsp.errors import UsageError
from unograsp.commands._backend_flag import add_backend_argument, backend_of
from unograsp.workers import WorkerCrashed, run_units

CRASH = 13  # the unit that kills its worker process
FAIL = 7  # the unit whose function raises


def _square(k: int) -> int:
    if k == CRASH:
        os._exit(70)  # what a segfault in a GL driver looks like to the parent
    if k == FAIL:
        raise ValueError(f"unit {k} is bad")
    time.sleep(0.01 * (k % 3))  # finish out of order
    return k * k


def _run(units, **kw):
    got = []
    run_units(_square, units, on_result=lambda u, r: got.append((u, r)), **kw)
    return got


# (units, options, expected {unit: result}): what every unit gives back
CASES = [
    ([1, 2, 3], {}, {1: 1, 2: 4, 3: 9}),  # in this process, in order
    ([1, 2, 3, 4, 5], {"workers": 2}, {k: k * k for k in range(1, 6)}),  # a pool of two
    ([FAIL, 2], {"on_error": lambda u, e: f"error {e}"}, {FAIL: f"error unit {FAIL} is bad", 2: 4}),  # fn raised
    ([FAIL, 2], {"workers": 2, "on_error": lambda u, e: type(e).__name__}, {FAIL: "ValueError", 2: 4}),
    # a worker that dies costs only its own unit: the siblings in flight are rerun alone
    ([1, CRASH, 2, 3, 4], {"workers": 2, "on_crash": lambda u: "crashed"},
     {1: 1, CRASH: "crashed", 2: 4, 3: 9, 4: 16}),
]


@pytest.mark.parametrize("units, options, expected", CASES)
def test_every_unit_gives_its_result_once(units, options, expected):
    got = _run(units, **options)
    assert sorted(u for u, _ in got) == sorted(units)
    assert dict(got) == expected
    if options.get("workers", 1) == 1:
        assert [u for u, _ in got] == units  # in this process: unit order


def test_a_crash_without_on_crash_names_the_unit():
    with pytest.raises(WorkerCrashed) as info:
        _run([CRASH, 1], workers=2)
    assert info.value.unit == CRASH


def test_an_error_without_on_error_ends_the_run():
    with pytest.raises(ValueError):
        _run([1, FAIL])


def test_cleanup_runs_after_units_in_this_process():
    calls = []
    run_units(_square, [1], on_result=lambda u, r: calls.append("result"), cleanup=lambda: calls.append("cleanup"))
    assert calls == ["result", "cleanup"]


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_ray_backend_gives_the_same_results():
    # a builtin as the unit function: Ray's workers import it by name, as they do unograsp's
    got = []
    run_units(int, ["1", "2", "x", "3"], backend="ray", workers=2, on_result=lambda u, r: got.append((u, r)),
              on_error=lambda u, e: "error")
    assert dict(got) == {"1": 1, "2": 2, "x": "error", "3": 3}


# (command line, backend or the error's words, whether a warning is printed)
FLAG_CASES = [
    ([], "local", False),  # the default
    (["--backend", "ray"], "ray", False),
    (["--executor", "ray"], "ray", True),  # the deprecated alias still works, with a warning
    (["--executor", "local", "--backend", "local"], "local", True),  # both, agreeing
    (["--executor", "ray", "--backend", "local"], "contradicts", False),  # both, disagreeing: refused
]


@pytest.mark.parametrize("argv, want, warned", FLAG_CASES)
def test_backend_flag_and_its_deprecated_alias(capsys, argv, want, warned):
    p = argparse.ArgumentParser()
    add_backend_argument(p)
    args = p.parse_args(argv)
    if want == "contradicts":
        with pytest.raises(UsageError, match="contradicts"):
            backend_of(args)
        return
    assert backend_of(args) == want
    err = capsys.readouterr().err
    assert ("deprecated" in err) == warned
    assert err.count("\n") == int(warned)  # one line


def test_workers_end_when_their_parent_is_killed(tmp_path):
    # kill -9 of the parent runs no clean-up: the workers must end on their own, not live on under init
    import signal
    import subprocess
    import sys
    from pathlib import Path

    code = ("import os, time, multiprocessing as mp\n"
            "from unograsp.workers import WorkerPool\n"
            "pool = WorkerPool(2, mp_context=mp.get_context('spawn'))\n"
            "futures = [pool.submit(time.sleep, 600) for _ in range(2)]\n"
            "time.sleep(0.5)\n"
            "while len(getattr(pool._pool, '_processes', {})) < 2: time.sleep(0.1)\n"
            "print(' '.join(str(p) for p in pool._pool._processes), flush=True)\n"
            "time.sleep(600)\n")
    src = Path(__file__).resolve().parents[2] / "src"
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ, PYTHONPATH=str(src)), start_new_session=True)
    workers = [int(p) for p in parent.stdout.readline().split()]
    assert len(workers) == 2
    time.sleep(1.0)  # the workers have run their initializer (the pool started them with it)
    parent.send_signal(signal.SIGKILL)
    parent.wait()

    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().split(")")[-1].split()[0] != "Z"  # a zombie is gone, only not yet reaped
        except FileNotFoundError:
            return False

    deadline = time.monotonic() + 10
    while any(alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [p for p in workers if alive(p)]
    for p in left:  # do not leave them behind when the test fails
        os.kill(p, signal.SIGKILL)
    assert not left, f"workers {left} outlived their parent"
