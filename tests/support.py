"""Helpers shared by several test modules (imported as ``support``; pytest puts tests/ on the path)."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path


# The robot tests' drawn bin: 3 (green) covers 2 (blue book), which covers 1 (the red box, the target).
STACK = [
    {"id": 1, "box": (20, 20, 70, 60), "depth": 0.9, "colour": "red", "category": "box"},
    {"id": 2, "box": (35, 10, 85, 50), "depth": 0.8, "colour": "blue", "category": "book"},
    {"id": 3, "box": (60, 30, 95, 75), "depth": 0.7, "colour": "green", "category": "box"},
]


def stack_scenario():
    """The scenario of :data:`STACK`: grasp the red box, Medium, 2 removals."""
    from unograsp.robot.loop import Scenario

    return Scenario("stack", "none", 1, "grasp the red box", "Medium", 2, 2, 3)


class Fixed:
    """A reasoner that always says the same text."""

    name = "fixed"
    inputs = frozenset()

    def __init__(self, text):
        self.text = text

    def reason(self, requests):
        return [self.text] * len(requests)


def shared_data_dir() -> Path:
    """The MetaGraspNet annotation files: $UNOGRASP_SHARED_DATA, else shared/ beside the checkout."""
    override = os.environ.get("UNOGRASP_SHARED_DATA")
    if override:
        return Path(override)
    return Path(__file__).resolve().parents[2] / "shared" / "data" / "metagraspnet_text"


@functools.lru_cache(maxsize=1)
def gl_problem() -> str | None:
    """Why MuJoCo cannot render headless here (its one-line error), or None when it can.

    Probed in a child process: Mesa's GL loaded into the pytest process makes a
    later torch/triton import crash (two LLVMs), and the model tests share it.
    """
    probe = "from unograsp.sim.gl import check_gl; check_gl()"
    try:
        proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"GL probe failed: {exc}"
    return None if proc.returncode == 0 else (proc.stderr.strip().splitlines() or ["unknown"])[-1]


def gl_ok() -> bool:
    """Whether MuJoCo can render headless here."""
    return gl_problem() is None


def drawn_bench(root: Path, n_scenes: int, n_objects: tuple[int, int], shape_hw: tuple[int, int]) -> Path:
    """Save ``n_scenes`` drawn scenes (seeds 0..n-1) under root/scenes and build root/bench with the CLI."""
    from unograsp import cli
    from unograsp.scene import save_scene
    from unograsp.testing.drawn import random_scene

    for seed in range(n_scenes):
        save_scene(random_scene(seed, n_objects=n_objects, shape_hw=shape_hw), root / "scenes" / f"s{seed}")
    assert cli.main(["build", "--scenes", str(root / "scenes"), "--out", str(root / "bench")]) == 0
    return root / "bench"


def run_cli(*argv: str, env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m unograsp.cli ARGV`` in a child process (rendering never enters the pytest process)."""
    return subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], capture_output=True, text=True,
                          timeout=timeout, env=env)


def run_script(code: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -c CODE ARGS`` (dedented) in a child process that can ``import support`` too."""
    import textwrap

    path = os.pathsep.join(p for p in (str(Path(__file__).resolve().parent), os.environ.get("PYTHONPATH")) if p)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": path})


def settled_observation(world, camera, width: int, height: int):
    """A hand-built world's robot observation: the jaw parked, one second settled, ``camera`` rendered
    (for scripts run by :func:`run_script`: rendering never enters the pytest process)."""
    from unograsp.robot.grasp import park_jaw
    from unograsp.robot.interface import Observation
    from unograsp.sim.render import Renderer

    park_jaw(world)
    world.settle(1.0)
    with Renderer(width, height) as r:
        rv = world.render(r, camera.name)
    fx, fy, cx, cy = camera.intrinsics(width, height)
    return Observation(rv.rgb, rv.depth, rv.instance_map, dict(fx=fx, fy=fy, cx=cx, cy=cy, width=width, height=height),
                       camera.pose_opencv())


def robot_scenes(root: Path, n: int = 6, seed: int = 2, objects: str = "8-12", size: str = "320x240") -> Path:
    """Generate ``n`` robot-ready primitive scenes (top view) under root/scenes in a child process."""
    proc = run_cli("generate", "--out", str(root / "scenes"), "--scenes", str(n), "--seed", str(seed), "--robot-ready",
                   "--assets", "primitives", "--size", size, "--objects", objects, "--views", "top", "--quiet",
                   timeout=600)
    assert proc.returncode == 0, proc.stderr
    return root / "scenes"


def robot_suite(scenes: Path, n: int = 3, seed: int = 1, at_least: int = 1) -> Path:
    """``robot scenarios`` over ``scenes`` into scenes/../suite.json (a child process); it must hold ``at_least``."""
    out = scenes.parent / "suite.json"
    proc = run_cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(out), "--n", str(n), "--seed", str(seed))
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(out.read_text())["scenarios"]) >= at_least, "the fixture scenes gave too few scenarios"
    return out


class QuietHandler(BaseHTTPRequestHandler):
    """A request handler that keeps test output clean (no access log)."""

    def log_message(self, *args):
        pass


class LocalServer:
    """A threaded HTTP server on 127.0.0.1 (a free port) on a daemon thread; use ``with`` or :meth:`close`.

    Subclasses make their handler class and call :meth:`serve`; ``url`` is the
    base URL (``suffix`` appended, e.g. ``/v1``).
    """

    port = 0  # a free one; a subclass may ask for a given port (a server that comes back where it was)

    def serve(self, handler: type[BaseHTTPRequestHandler], suffix: str = "") -> None:
        self.httpd = ThreadingHTTPServer(("127.0.0.1", self.port), handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}{suffix}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class FakeServer(LocalServer):
    """A JSON-over-HTTP server: records every request, answers from ``reply(path, body)``.

    ``fail_first`` holds status codes to answer before any success (e.g. [429, 500]).
    """

    def __init__(self, reply, fail_first=()):
        self.requests: list[tuple[str, dict]] = []
        self.fail_first = list(fail_first)
        self.reply = reply
        server = self

        class Handler(QuietHandler):
            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])) or b"{}")
                server.requests.append((self.path, body))
                if server.fail_first:
                    code = server.fail_first.pop(0)
                    self._send(code, {"error": {"code": code, "message": "try again", "status": "UNAVAILABLE"}})
                    return
                self._send(200, server.reply(self.path, body))

            def _send(self, code, payload):
                data = json.dumps(payload).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self.serve(Handler)


#: A well-formed SoM answer the fake model servers give.
SOM_ANSWER = "<think>Object 1 is not occluded.</think>\n<answer>[1]</answer>"


def openai_reply(text):
    """A reply function for :class:`FakeServer`: an OpenAI chat completion whose content is ``text``."""
    def reply(path, body):
        return {"id": "c1", "object": "chat.completion", "created": 0, "model": body["model"],
                "choices": [{"index": 0, "finish_reason": "stop",
                             "message": {"role": "assistant", "content": text}}],
                "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}}
    return reply


def gemini_reply(text):
    """A reply function for :class:`FakeServer`: a Gemini generateContent answer whose text is ``text``."""
    def reply(path, body):
        return {"candidates": [{"content": {"role": "model", "parts": [{"text": text}]}, "finishReason": "STOP"}]}
    return reply
