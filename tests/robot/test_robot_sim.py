"""The simulated robot: re-rendering a stored scene, lift physics, and the `unograsp robot` command.

Everything that renders runs in a child process (tests/conftest.py explains
why: Mesa's LLVM and torch's triton must not meet in one process). Scenes
are small generated primitive bins (--robot-ready, 320x240, top view).
"""

import importlib.util
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from support import gl_problem, robot_scenes, run_cli

pytestmark = pytest.mark.skipif(gl_problem() is not None, reason=f"needs MuJoCo and a headless GL ({gl_problem()})")


def _py(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True, text=True,
                          timeout=300)


_cli = run_cli


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return robot_scenes(tmp_path_factory.mktemp("robot"))


@pytest.fixture(scope="module")
def suite(scenes):
    out = scenes.parent / "suite.json"
    proc = _cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(out), "--n", "3", "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["scenarios"], "the fixture scenes gave no scenario"
    return out


def test_rerendered_view_equals_the_stored_one(scenes):
    proc = _py("""
        import sys, numpy as np
        from unograsp.scene import iter_scene_dirs, load_scene
        from unograsp.sim.render import Renderer
        from unograsp.sim.world import World
        for d in iter_scene_dirs(sys.argv[1])[:3]:
            scene, world = load_scene(d), World.from_scene_dir(d)
            with Renderer(world.width, world.height, shadows=world.shadows) as r:
                for v in scene.views:
                    rv = world.render(r, v.meta["camera"])
                    both = (rv.depth > 0) & (v.depth > 0)
                    print(int((rv.instance_map != v.instance_map).sum()), float(np.abs(rv.depth - v.depth)[both].max()))
        """, str(scenes))
    assert proc.returncode == 0, proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines()]
    assert rows
    for differing, depth_err in rows:
        assert int(differing) == 0  # the same visible instance map, pixel for pixel
        assert float(depth_err) < 1e-3  # depth within 1 mm (the PNG stores 0.1 mm steps)


def test_lifting_a_supporter_moves_what_it_holds_and_a_free_lift_does_not():
    # Hand-built: box 2 (4 x 4 x 2 cm) lies on box 1 (6 x 6 x 3 cm); box 3 stands apart.
    proc = _py("""
        from unograsp.robot.lift import add_lift_rig, lift
        from unograsp.sim.assets import primitive_assets
        from unograsp.sim.builder import ObjectPlan
        from unograsp.sim.layout import BinSpec, CameraSpec
        from unograsp.sim.world import World
        box = next(a for a in primitive_assets() if a.key == "primitive:box")
        plans = [ObjectPlan(1, box, "red", (0.03, 0.03, 0.015), 0.2), ObjectPlan(2, box, "blue", (0.02, 0.02, 0.01), 0.1),
                 ObjectPlan(3, box, "green", (0.02, 0.02, 0.02), 0.1)]
        cams = [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)]
        poses = {1: ((0, 0, 0.015), (1, 0, 0, 0)), 2: ((0, 0, 0.0405), (1, 0, 0, 0)), 3: ((0.12, 0.08, 0.02), (1, 0, 0, 0))}
        for oid in (1, 3):
            w = World(plans, BinSpec(), cams, 64, 48, extras=lambda s, m: add_lift_rig(s, m, [1, 2, 3]))
            w.set_poses(poses)
            w.settle(1.0)
            out = lift(w, oid)
            print(oid, out.success, out.disturbance_max_mm, out.disturbance_settled_mm)
        """)
    assert proc.returncode == 0, proc.stderr
    rows = {int(r.split()[0]): r.split()[1:] for r in proc.stdout.splitlines()}
    assert rows[1][0] == "True" and float(rows[1][1]) > 30.0  # box 2 rides up with its support
    assert rows[3][0] == "True" and float(rows[3][1]) < 10.0  # nothing rests on box 3


def _results(out: Path) -> dict:
    r = json.loads((out / "results.json").read_text())
    for e in r["reasoners"].values():
        e.pop("seconds_per_step")  # the one timing key
    return r


@pytest.mark.parametrize("mode", ["paper", "closed"])
def test_same_seed_same_results_and_oracle_succeeds(tmp_path, suite, mode):
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        proc = _cli("robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--reasoner", "geometric",
                    "--mode", mode, "--out", str(out), "--quiet", "--no-images")
        assert proc.returncode == 0, proc.stderr
        runs.append(_results(out))
    assert runs[0] == runs[1]
    assert runs[0]["reasoners"]["oracle"]["Average"]["success"] == 1.0  # lift never fails the oracle
    assert runs[0]["reasoners"]["oracle"]["step_validity"] == 1.0


def test_ray_backend_gives_the_local_results(tmp_path, suite):
    pytest.importorskip("ray")
    argv = ["robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--reasoner", "geometric",
            "--mode", "paper", "--quiet", "--no-images", "--workers", "2"]
    for backend in ("local", "ray"):  # the command starts a local Ray itself
        proc = _cli(*argv, "--backend", backend, "--out", str(tmp_path / backend))
        assert proc.returncode == 0, proc.stderr
    assert _results(tmp_path / "ray") == _results(tmp_path / "local")


def test_kill_and_resume_give_the_same_results(tmp_path, suite):
    argv = ["robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--reasoner", "geometric",
            "--mode", "closed", "--quiet", "--no-images"]
    whole = tmp_path / "whole"
    assert _cli(*argv, "--out", str(whole)).returncode == 0
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "unograsp.cli", *argv, "--out", str(cut)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not any((cut / "steps").glob("*.jsonl")):
        time.sleep(0.05)
    while time.time() < deadline and not any(p.stat().st_size for p in (cut / "steps").glob("*.jsonl")):
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (cut / "results.json").exists(), "the run finished before it could be killed"
    assert _cli(*argv, "--out", str(cut)).returncode == 0
    assert _results(cut) == _results(whole)


@pytest.mark.parametrize("argv, says", [
    (["--suite", "/nonexistent/suite.json"], "no such file"),          # a missing suite
    (["--reasoner-swap"], "unknown reasoner 'nobody'"),                 # an unknown reasoner
    (["--scene-gone"], "is missing"),                                   # a suite whose scene folder is gone
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, suite, argv, says):
    suite_path = str(suite)
    reasoner = "oracle"
    if argv == ["--reasoner-swap"]:
        reasoner = "nobody"
    if argv == ["--scene-gone"]:
        data = json.loads(suite.read_text())
        data["scenes"] = str(tmp_path / "moved")
        suite_path = str(tmp_path / "suite.json")
        Path(suite_path).write_text(json.dumps(data))
    if argv[0] == "--suite":
        suite_path = argv[1]
    proc = _cli("robot", "run", "--suite", suite_path, "--reasoner", reasoner, "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and says in proc.stderr


def test_sampler_refuses_a_wide_object_and_the_jaw_lifts_a_5cm_box():
    # Hand-built: a 5 cm cube, a 12 x 12 cm slab (wider than the 85 mm stroke every way), a can.
    proc = _py("""
        import numpy as np
        from unograsp.robot.grasp import add_jaw, candidates, grasp, park_jaw
        from unograsp.robot.interface import Observation
        from unograsp.robot.lift import add_lift_rig
        from unograsp.sim.assets import primitive_assets
        from unograsp.sim.builder import ObjectPlan
        from unograsp.sim.layout import BinSpec, CameraSpec
        from unograsp.sim.render import Renderer
        from unograsp.sim.world import World
        box = next(a for a in primitive_assets() if a.key == "primitive:box")
        plans = [ObjectPlan(1, box, "red", (0.025, 0.025, 0.025), 0.2), ObjectPlan(2, box, "blue", (0.06, 0.06, 0.02), 0.3)]
        cams = [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)]
        w = World(plans, BinSpec(), cams, 320, 240,
                  extras=lambda s, m: (add_lift_rig(s, m, [1, 2]), add_jaw(s, m, [1, 2])))
        w.set_poses({1: ((-0.1, 0.0, 0.025), (1, 0, 0, 0)), 2: ((0.08, 0.0, 0.02), (1, 0, 0, 0))})
        park_jaw(w)
        w.settle(1.0)
        with Renderer(320, 240) as r:
            rv = w.render(r, "top")
        fx, fy, cx, cy = cams[0].intrinsics(320, 240)
        obs = Observation(rv.rgb, rv.depth, rv.instance_map, dict(fx=fx, fy=fy, cx=cx, cy=cy, width=320, height=240),
                          cams[0].pose_opencv())
        rng = np.random.default_rng(0)
        print("candidates", len(candidates(obs, 1, (0.2, 0.15), rng)), len(candidates(obs, 2, (0.2, 0.15), rng)))
        out = grasp(w, 1, obs, rng)
        print("grasp", out.success, out.attempts, out.removed)
        """)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines())
    n_cube, n_slab = map(int, lines["candidates"].split())
    assert n_cube > 0 and n_slab == 0
    assert lines["grasp"] == "True 1 [1]"  # first attempt, the cube left the bin in the jaw


@pytest.mark.skipif(importlib.util.find_spec("mink") is None, reason="needs mink (the robot extra)")
@pytest.mark.parametrize("x, y, ok", [
    (0.0, 0.0, True),     # the bin's centre: reachable, tool down
    (0.14, 0.09, True),   # towards the far corner, the open jaw still clear of the walls
    (0.19, 0.14, False),  # the far corner: the open jaw's fingers (and the coupling) would meet the walls
    (0.90, 0.0, False),   # beyond the UR5e's 850 mm reach from its base beside the bin
])
def test_ur5e_reachability(x, y, ok):
    proc = _py(f"""
        from unograsp.robot.arm import reachable
        from unograsp.sim.layout import BinSpec
        print(reachable(BinSpec(), {x}, {y}, 0.02, 0.3)[0])
        """)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(ok)
