"""Ctrl-C on long runs: a prompt exit (130), no traceback, no process left, finished work kept.

Each run is a real `unograsp` in its own session; SIGINT goes to its whole
process group, as a terminal sends it, once or twice. Afterwards no process
of that group may remain (workers, the multiprocessing resource tracker).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from support import LocalServer, QuietHandler, drawn_bench, gl_ok, robot_scenes, run_cli

SRC = Path(__file__).resolve().parents[2] / "src"
EXIT_S = 10.0  # a prompt exit: seconds from the last Ctrl-C to the process being gone


def group_members(pgid: int) -> list[str]:
    """Live processes of process group ``pgid`` (from /proc: pid and command name)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        comm, rest = stat[stat.index("(") + 1:stat.rindex(")")], stat[stat.rindex(")") + 2:].split()
        if int(rest[2]) == pgid and rest[0] != "Z":
            out.append(f"{d.name} {comm}")
    return out


def interrupt(argv: list[str], ready, times: int, cwd: Path, settle: float = 0.2, sig: int = signal.SIGINT,
              group: bool = True) -> dict:
    """Start ``unograsp ARGV``, wait until ``ready(stderr_so_far)``, send ``sig`` ``times`` times to its group.

    With ``group`` False the signal goes to the parent process only (as ``kill PID`` or a service manager sends it).

    Returns its exit code, stderr, the seconds from the last SIGINT to its
    exit, and the processes of its group still alive a few seconds later.
    """
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    err_path = cwd / f"stderr-{time.monotonic_ns()}.txt"
    with err_path.open("w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "unograsp.cli", *argv], stdout=subprocess.DEVNULL,
                                stderr=err, env=env, cwd=cwd, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not ready(err_path.read_text()) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, f"finished before it could be interrupted: {err_path.read_text()}"
        for k in range(times):
            if k:
                time.sleep(settle)
            if group:
                os.killpg(proc.pid, sig)
            else:
                os.kill(proc.pid, sig)
        t0 = time.monotonic()
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pass
        seconds = time.monotonic() - t0
        left = group_members(proc.pid)
        for _ in range(50):  # the resource tracker leaves when its pipe closes: give it a moment
            if not left:
                break
            time.sleep(0.1)
            left = group_members(proc.pid)
        return {"code": proc.returncode, "stderr": err_path.read_text(), "seconds": seconds, "left": left}
    finally:
        if proc.poll() is None or group_members(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)  # never leave a test's processes behind
            proc.wait()


def _assert_clean(got: dict, code: int = 130) -> None:
    assert "Traceback" not in got["stderr"] and "KeyboardInterrupt" not in got["stderr"], got["stderr"]
    assert got["code"] == code, got["stderr"]
    assert got["seconds"] < EXIT_S, f"took {got['seconds']:.1f} s to exit"
    assert got["left"] == [], f"processes left behind: {got['left']}"


def _scenes_done(out: Path):
    return lambda err: any(out.glob("scene_*/DONE"))


needs_gl = pytest.mark.skipif(not gl_ok(), reason="no headless OpenGL for MuJoCo here")
GEN = ["--scenes", "200", "--workers", "2", "--size", "160x120", "--objects", "5-8", "--views", "top",
       "--assets", "primitives", "--quiet"]


@needs_gl
@pytest.mark.parametrize("times,when", [
    (1, "scene"),  # once, after a scene is done: the summary says interrupted, the scene is kept
    (2, "scene"),  # twice: the second Ctrl-C ends it at once, still without a traceback
    (1, 0.5),      # once while the workers are still starting (their imports must not print tracebacks)
    (2, 0.5),      # twice while they start
    (1, 0.8),      # ... a little later in their start-up
    (2, 0.8),
])
def test_generate_with_workers_stops_at_once(tmp_path, times, when):
    out = tmp_path / "scenes"
    started = time.monotonic()
    ready = _scenes_done(out) if when == "scene" else (lambda err: time.monotonic() - started > when)
    got = interrupt(["generate", "--out", str(out), *GEN], ready, times, tmp_path)
    _assert_clean(got)
    from unograsp.scene import is_complete

    kept = [d for d in out.glob("scene_*") if is_complete(d)]
    if when == "scene":
        assert kept, "the finished scene was lost"
    if times == 1 and when == "scene":
        # the summary says so (it counts the scenes whose results arrived; a worker may have saved one more)
        summary = json.loads((out / "run_summary.json").read_text())
        assert summary["interrupted"] and summary["scenes"] <= len(kept)


@pytest.fixture(scope="module")
def big_scenes(tmp_path_factory):
    """Enough drawn scenes for a build with two workers to run for a few seconds."""
    from unograsp.scene import save_scene
    from unograsp.testing.drawn import random_scene

    root = tmp_path_factory.mktemp("big-scenes")
    for seed in range(120):
        save_scene(random_scene(seed, n_objects=(4, 8), shape_hw=(240, 320)), root / f"s{seed:03d}")
    return root


@pytest.mark.parametrize("times", [1, 2])  # once, and twice in a row
def test_build_with_workers_stops_at_once(tmp_path, big_scenes, times):
    started = time.monotonic()
    got = interrupt(["build", "--scenes", str(big_scenes), "--out", str(tmp_path / "bench"), "--workers", "2"],
                    lambda err: "building " in err or time.monotonic() - started > 2.0, times, tmp_path)
    _assert_clean(got)
    assert not (tmp_path / "bench" / "build_config.json").exists()  # an interrupted build writes no bench


class SlowServer(LocalServer):
    """An OpenAI-compatible server on 127.0.0.1 that takes ``delay`` seconds per answer."""

    def __init__(self, delay: float):
        self.requests = 0
        server = self

        class Handler(QuietHandler):
            def do_POST(self):
                self.rfile.read(int(self.headers["Content-Length"]))
                server.requests += 1
                time.sleep(delay)
                data = json.dumps({"id": "c", "object": "chat.completion", "created": 0, "model": "m",
                                   "choices": [{"index": 0, "finish_reason": "stop",
                                                "message": {"role": "assistant", "content": "<answer>[]</answer>"}}]
                                   }).encode()
                try:
                    self.send_response(200)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except OSError:
                    pass  # the client left (it was interrupted)

        self.serve(Handler, "/v1")


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("interrupt-bench"), 6, (3, 6), (120, 160))


@pytest.mark.parametrize("times", [1, 2])  # once, and twice in a row
def test_infer_stops_at_once_with_requests_in_flight(tmp_path, bench, times):
    # the server needs 30 s per answer: an exit that waits for the requests in flight is not prompt
    srv = SlowServer(delay=30)
    try:
        got = interrupt(["infer", "--bench", str(bench), "--setting", "som", "--reasoner", "openai", "--model", "m",
                         "--base-url", srv.url, "--out", str(tmp_path / "p.jsonl"), "--no-progress", "--no-cache"],
                        lambda err: srv.requests >= 2, times, tmp_path)
    finally:
        srv.close()
    _assert_clean(got)


@pytest.fixture(scope="module")
def robot_suite(tmp_path_factory):
    """A 6-scenario robot suite on generated robot-ready scenes (made in child processes)."""
    root = tmp_path_factory.mktemp("robot-interrupt")
    scenes = robot_scenes(root, n=16, seed=0, objects="16-24")
    sc = run_cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(root / "suite.json"), "--n", "6")
    assert sc.returncode == 0, sc.stderr
    return root / "suite.json"


@needs_gl
@pytest.mark.parametrize("times", [1, 2])  # once, and twice in a row
def test_robot_run_with_workers_stops_at_once_and_resumes(tmp_path, robot_suite, times):
    out = tmp_path / "run"
    argv = ["robot", "run", "--suite", str(robot_suite), "--reasoner", "oracle", "--reasoner", "geometric",
            "--mode", "closed", "--executor", "lift", "--workers", "2", "--no-images", "--quiet", "--out", str(out)]
    got = interrupt(argv, lambda err: any(p.stat().st_size for p in out.glob("steps/*.jsonl")), times, tmp_path)
    _assert_clean(got)
    assert not (out / "results.json").exists()  # an interrupted run writes no results ...
    logged = {p.name: p.read_text() for p in out.glob("steps/*.jsonl") if p.stat().st_size}
    assert logged, "the finished steps were lost"
    # ... and the same command finishes it, keeping every step already logged.
    env = dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "results.json").read_text())["scenarios"] == 6
    for name, text in logged.items():
        # a torn last line may be dropped and redone; every complete line stays as it was
        complete = text[: text.rfind("\n") + 1]
        assert (out / "steps" / name).read_text().startswith(complete)


# SIGTERM and SIGHUP stop like Ctrl-C: workers ended, finished work kept, exit 128 + the signal's number.
STOPS = [
    (signal.SIGTERM, False),  # kill PID: to the parent alone, its workers must not outlive it
    (signal.SIGHUP, False),   # a lost terminal, to the parent alone
    (signal.SIGTERM, True),   # to the whole group, as a service manager stops a unit
    (signal.SIGHUP, True),    # a closed terminal hangs up its whole foreground group
]


@needs_gl
@pytest.mark.parametrize("sig,group", STOPS, ids=[f"{s.name}-{'group' if g else 'parent'}" for s, g in STOPS])
def test_generate_stops_on_sigterm_and_sighup(tmp_path, sig, group):
    out = tmp_path / "scenes"
    got = interrupt(["generate", "--out", str(out), *GEN], _scenes_done(out), 1, tmp_path, sig=sig, group=group)
    _assert_clean(got, 128 + sig)
    from unograsp.scene import is_complete

    assert any(is_complete(d) for d in out.glob("scene_*")), "the finished scene was lost"


@needs_gl
@pytest.mark.parametrize("sig,group", STOPS[:2], ids=["SIGTERM-parent", "SIGHUP-parent"])
def test_robot_run_stops_on_sigterm_and_sighup(tmp_path, robot_suite, sig, group):
    out = tmp_path / "run"
    argv = ["robot", "run", "--suite", str(robot_suite), "--reasoner", "oracle", "--reasoner", "geometric",
            "--mode", "closed", "--executor", "lift", "--workers", "2", "--no-images", "--quiet", "--out", str(out)]
    got = interrupt(argv, lambda err: any(p.stat().st_size for p in out.glob("steps/*.jsonl")), 1, tmp_path,
                    sig=sig, group=group)
    _assert_clean(got, 128 + sig)
    sizes = {p: p.stat().st_size for p in out.glob("steps/*.jsonl")}
    assert sizes and not (out / "results.json").exists()
    time.sleep(2.0)  # nothing appends after the stop (no orphaned worker goes on)
    assert {p: p.stat().st_size for p in out.glob("steps/*.jsonl")} == sizes
