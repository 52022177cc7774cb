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

from support import gl_problem, robot_scenes, robot_suite, run_cli, run_script

pytestmark = pytest.mark.skipif(gl_problem() is not None, reason=f"needs MuJoCo and a headless GL ({gl_problem()})")


def _py(code: str, *args: str) -> subprocess.CompletedProcess:
    return run_script(code, *args)


_cli = run_cli


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return robot_scenes(tmp_path_factory.mktemp("robot"))


@pytest.fixture(scope="module")
def suite(scenes):
    return robot_suite(scenes)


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


# Hand-built: box 2 (4 x 4 x 2 cm) lies on box 1 (6 x 6 x 3 cm); box 3 stands apart.
STACKED = """
    import json
    import numpy as np
    from unograsp.robot.grasp import add_jaw, grasp, park_jaw
    from unograsp.robot.lift import add_lift_rig, lift
    from unograsp.robot.observe import physics_truth
    from unograsp.robot.physical import obstructions, rests_on
    from unograsp.sim.assets import primitive_assets
    from unograsp.sim.builder import ObjectPlan
    from unograsp.sim.layout import BinSpec, CameraSpec
    from unograsp.sim.world import World
    box = next(a for a in primitive_assets() if a.key == "primitive:box")
    plans = [ObjectPlan(1, box, "red", (0.03, 0.03, 0.015), 0.2), ObjectPlan(2, box, "blue", (0.02, 0.02, 0.01), 0.1),
             ObjectPlan(3, box, "green", (0.02, 0.02, 0.02), 0.1)]
    cams = [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)]
    poses = {1: ((0, 0, 0.015), (1, 0, 0, 0)), 2: ((0, 0, 0.0405), (1, 0, 0, 0)), 3: ((0.12, 0.08, 0.02), (1, 0, 0, 0))}

    def world(jaw=False):
        w = World(plans, BinSpec(), cams, 64, 48,
                  extras=lambda s, m: (add_lift_rig(s, m, [1, 2, 3]), jaw and add_jaw(s, m, [1, 2, 3])))
        w.set_poses(poses)
        if jaw:
            park_jaw(w)
        w.settle(1.0)
        return w
"""


def _stacked(code: str) -> dict:
    proc = _py(textwrap.dedent(STACKED) + textwrap.dedent(code))
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_lift_reports_what_it_moves_and_a_free_lift_moves_nothing():
    out = _stacked("""
        res = {}
        for oid in (1, 2, 3):
            w = world()
            o = lift(w, oid)
            res[oid] = [o.success, {str(k): v for k, v in o.displaced_mm.items()}, sorted(w.present)]
        print(json.dumps(res))
        """)
    # Box 2 rests on box 1: lifting 1 carries it up (far beyond the 10 mm of the extraction truth); the lift
    # itself refuses nothing (the loop asks the validating truth first).
    ok, moved, present = out["1"]
    assert ok and moved["2"] > 100 and "3" not in moved
    # The top box and the free one come up, leave the bin and move nothing beyond 10 mm.
    for oid, left in (("2", [1, 3]), ("3", [1, 2])):
        assert out[oid][0] and out[oid][2] == left and all(mm <= 10 for mm in out[oid][1].values())


def test_physics_truth_sees_the_support_and_leaves_the_bin_unchanged():
    out = _stacked("""
        w = world()
        before = w.state().integration.copy()
        rest = {f"{u}>{lo}": f for (u, lo), f in rests_on(w).items()}
        graph = obstructions(w)
        tr = physics_truth(obstructions(w, target=1), 1)
        print(json.dumps({"rest": rest, "graph": {str(b): sorted(a) for b, a in graph.items()},
                          "tops": list(tr.tops), "same": bool((w.state().integration == before).all())}))
        """)
    assert list(out["rest"]) == ["2>1"] and out["rest"]["2>1"] > 0.8  # box 1 carries (about) all of box 2
    assert out["graph"] == {"1": [2], "2": [], "3": []}
    assert out["tops"] == [2] and out["same"]


def test_restore_is_exact_warm_start_included():
    # From a moving pile (the warm start matters mid-motion): the live run and the restored run agree to the bit.
    out = _stacked("""
        w = world()
        w.data.qvel[w.objs.vadr[2]] = 0.3  # push box 2 sideways
        saved = w.state()
        w.mujoco.mj_step(w.model, w.data, nstep=200)
        live = w.data.qpos.copy()
        w.mujoco.mj_step(w.model, w.data, nstep=50)  # somewhere else
        w.restore(saved)
        w.mujoco.mj_step(w.model, w.data, nstep=200)
        print(json.dumps({"diff": float(np.abs(w.data.qpos - live).max())}))
        """)
    assert out["diff"] == 0.0


def test_an_object_thrown_out_of_the_bin_is_gone():
    # Box 3 sits on the floor outside the bin's wall (where a failed grasp threw it): a grasp of it fails, and
    # it is no longer present but dropped.
    out = _stacked("""
        from unograsp.robot.interface import Observation
        from unograsp.sim.render import Renderer
        w = world(jaw=True)
        w.set_poses({3: ((0.45, 0.0, 0.02), (1, 0, 0, 0))})
        w.settle(0.5)
        with Renderer(64, 48) as r:
            rv = w.render(r, "top")
        fx, fy, cx, cy = cams[0].intrinsics(64, 48)
        obs = Observation(rv.rgb, rv.depth, rv.instance_map, dict(fx=fx, fy=fy, cx=cx, cy=cy, width=64, height=48),
                          cams[0].pose_opencv())
        o = grasp(w, 3, obs, np.random.default_rng(0))
        print(json.dumps({"ok": o.success, "stage": o.stage, "dropped": o.dropped, "present": sorted(w.present)}))
        """)
    assert out == {"ok": False, "stage": "no_candidate", "dropped": [3], "present": [1, 2]}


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


@pytest.fixture(scope="module")
def suite2(tmp_path_factory):
    """Two scenarios (an Easy and a deeper one) on fuller primitive bins, for fairness and resume."""
    scenes = robot_scenes(tmp_path_factory.mktemp("robot2"), n=6, seed=0, objects="12-16")
    return robot_suite(scenes, at_least=2)


def _steps(out: Path, reasoner: str | None = None) -> list[dict]:
    """Every logged row (steps and episode ends), timings dropped, in log order; one reasoner's when given."""
    rows = []
    for f in sorted((out / "steps").glob("*.jsonl")):
        for line in f.read_text().splitlines():
            r = json.loads(line)
            r.pop("seconds", None)
            if "result" in r:
                r["result"].pop("seconds", None)
            who = r.get("reasoner") or r["episode_done"].split(":", 1)[1]
            if reasoner is None or who == reasoner:
                rows.append(r)
    return rows


@pytest.mark.parametrize("mode, executor, truth", [
    ("paper", "lift", "image"),        # geometric's answers are valid under the image truth here: it executes
    ("paper", "grasp", "image"),
    ("closed", "grasp", "extraction"),  # closed mode executes whatever is named
    ("closed", "lift", "extraction"),   # the extraction probes are shared with the executions they stand for
])
def test_a_reasoners_results_do_not_depend_on_who_runs_beside_it(tmp_path, suite2, mode, executor, truth):
    # Paper mode shares the state, closed mode the world and shared executions: geometric alone, after the
    # oracle, and before it must see and do the same.
    runs = {}
    for label, names in (("alone", ["geometric"]), ("after", ["oracle", "geometric"]),
                         ("before", ["geometric", "oracle"])):
        out = tmp_path / label
        proc = _cli("robot", "run", "--suite", str(suite2), *[x for n in names for x in ("--reasoner", n)],
                    "--mode", mode, "--executor", executor, "--truth", truth, "--out", str(out), "--quiet",
                    "--no-images")
        assert proc.returncode == 0, proc.stderr
        runs[label] = (_steps(out, "geometric"), _results(out)["reasoners"]["geometric"])
    assert any(r.get("executed") for r in runs["alone"][0]), "geometric executed nothing: the test proves nothing"
    assert runs["after"] == runs["alone"] and runs["before"] == runs["alone"]


@pytest.mark.parametrize("mode, executor", [("paper", "grasp"), ("closed", "lift")])
def test_skipping_the_rgb_frame_changes_no_result(tmp_path, suite2, mode, executor):
    # With step images the simulator renders the shaded RGB frame; with --no-images (and reasoners that read
    # none) it skips it, and re-planning grasps render no amodal masks: the rows and results must not move.
    runs = {}
    for label, extra in (("images", []), ("no_images", ["--no-images"])):
        out = tmp_path / label
        proc = _cli("robot", "run", "--suite", str(suite2), "--reasoner", "oracle", "--reasoner", "geometric",
                    "--mode", mode, "--executor", executor, "--out", str(out), "--quiet", *extra)
        assert proc.returncode == 0, proc.stderr
        runs[label] = (_steps(out), _results(out)["reasoners"])
    assert list((tmp_path / "images" / "images").rglob("*.png")), "no step image: the RGB frame was not rendered"
    assert runs["no_images"] == runs["images"]


@pytest.mark.parametrize("mode, executor", [("paper", "lift"), ("paper", "grasp"), ("closed", "lift"),
                                            ("closed", "grasp")])
def test_kill_and_resume_give_the_same_results(tmp_path, suite2, mode, executor):
    argv = ["robot", "run", "--suite", str(suite2), "--reasoner", "oracle", "--reasoner", "geometric",
            "--mode", mode, "--executor", executor, "--quiet", "--no-images"]
    whole = tmp_path / "whole"
    assert _cli(*argv, "--out", str(whole)).returncode == 0
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "unograsp.cli", *argv, "--out", str(cut)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not any((cut / "steps").glob("*.jsonl")):
        time.sleep(0.01)
    while time.time() < deadline and not any(p.stat().st_size for p in (cut / "steps").glob("*.jsonl")):
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (cut / "results.json").exists(), "the run finished before it could be killed"
    assert _cli(*argv, "--out", str(cut)).returncode == 0
    assert _results(cut) == _results(whole)
    assert _steps(cut) == _steps(whole)


@pytest.mark.parametrize("keep", [1, 2, 3])  # logged lines kept per scenario (then a torn one), as kill -9 leaves
def test_resume_after_any_step_replays_to_the_uninterrupted_world(tmp_path, suite2, keep):
    argv = ["robot", "run", "--suite", str(suite2), "--reasoner", "oracle", "--reasoner", "geometric",
            "--mode", "paper", "--executor", "grasp", "--quiet", "--no-images"]
    whole = tmp_path / "whole"
    assert _cli(*argv, "--out", str(whole)).returncode == 0
    import shutil

    cut = tmp_path / "cut"
    shutil.copytree(whole, cut)
    (cut / "results.json").unlink()
    for f in (cut / "steps").glob("*.jsonl"):
        lines = f.read_text().splitlines(keepends=True)
        f.write_text("".join(lines[:keep]) + lines[keep][:25])
    assert _cli(*argv, "--out", str(cut)).returncode == 0
    assert _results(cut) == _results(whole)
    assert _steps(cut) == _steps(whole)


def test_physics_truth_seeds_and_what_results_record(tmp_path, suite2):
    out = tmp_path / "run"
    proc = _cli("robot", "run", "--suite", str(suite2), "--reasoner", "oracle", "--truth", "physics",
                "--min-overlap", "0.03", "--seeds", "2", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    r = json.loads((out / "results.json").read_text())
    assert (r["robot"], r["arm"], r["truth"], r["min_overlap"]) == ("sim", "none", "physics", 0.03)
    assert r["over_seeds"]["seeds"] == [0, 1] and set(r["over_seeds"]["reasoners"]["oracle"]) >= {"Average"}
    assert (out / "seed0" / "results.json").is_file() and (out / "seed1" / "results.json").is_file()
    rows = _steps(out / "seed0", "oracle")
    steps = [x for x in rows if "step" in x]
    # Every step logs all three truths and validates with the chosen one.
    assert steps and all(x["truth_used"] == "physics" and x["truth"] == x["truths"]["physics"] for x in steps)
    assert all(x["truths"]["image"] is not None and x["truths"]["extraction"] is not None for x in steps)
    pictures = list((out / "seed0" / "images").rglob("*.png"))
    assert pictures and not list(out.rglob("*:*"))  # step pictures, and no ':' in any file name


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


@pytest.mark.parametrize("extra, says", [
    (["--min-overlap", "1.5"], "--min-overlap 1.5: must be above 0 and below 1"),  # an overlap beyond the mask
    (["--min-overlap", "0"], "--min-overlap 0.0: must be above 0 and below 1"),    # every touch an edge
    (["--seeds", "0"], "--seeds 0: must be at least 1"),                       # no seed at all
    (["--truth", "physics", "--operator", "human"], "the human operator gives no physics truth"),  # a person
    (["--record", "rec", "--seeds", "2"], "--record: one seed per recording"),  # one episode folder, two seeds
])
def test_bad_truth_and_seed_flags_are_one_line_and_exit_2(tmp_path, suite, extra, says):
    proc = _cli("robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--out", str(tmp_path / "o"), *extra)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and says in proc.stderr


def test_scenarios_report_image_against_physics(suite2):
    data = json.loads(suite2.read_text())
    a = data["agreement"]
    # Counts are parts of wholes, and every scenario has its removals and levels under both truths.
    assert 0 <= a["image_edges_unconfirmed"] <= a["image_edges"] and 0 <= a["supports_missed"] <= a["supports"]
    assert a["supports"] <= a["physics_edges"] and a["scenes"] == len({s["scene"] for s in data["scenarios"]})
    for s in data["scenarios"]:
        assert set(s["removals"]) == {"image", "physics"} and set(s["levels"]) == {"image", "physics"}
    assert sum(a["levels"]["image"].values()) == len(data["scenarios"])


def test_sampler_refuses_a_wide_object_and_the_jaw_lifts_a_5cm_box():
    # Hand-built: a 5 cm cube, a 12 x 12 cm slab (wider than the 85 mm stroke every way), a can.
    proc = _py("""
        import numpy as np
        from support import settled_observation
        from unograsp.robot.grasp import add_jaw, candidates, grasp
        from unograsp.robot.lift import add_lift_rig
        from unograsp.sim.assets import primitive_assets
        from unograsp.sim.builder import ObjectPlan
        from unograsp.sim.layout import BinSpec, CameraSpec
        from unograsp.sim.world import World
        box = next(a for a in primitive_assets() if a.key == "primitive:box")
        plans = [ObjectPlan(1, box, "red", (0.025, 0.025, 0.025), 0.2), ObjectPlan(2, box, "blue", (0.06, 0.06, 0.02), 0.3)]
        cams = [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)]
        w = World(plans, BinSpec(), cams, 320, 240,
                  extras=lambda s, m: (add_lift_rig(s, m, [1, 2]), add_jaw(s, m, [1, 2])))
        w.set_poses({1: ((-0.1, 0.0, 0.025), (1, 0, 0, 0)), 2: ((0.08, 0.0, 0.02), (1, 0, 0, 0))})
        obs = settled_observation(w, cams[0], 320, 240)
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


def test_a_ball_wedged_between_taller_boxes_gets_a_candidate_and_a_try():
    # Hand-built: a 33 mm ball boxed in by four 6 cm tall boxes (1 mm away on two sides, 12 mm on the others):
    # no finger footprint is free below the ball's equator. The sampler still proposes the least crowded
    # lines, and the jaw tries them: a failure here is the grasp's (slipped), never "no candidate".
    proc = _py("""
        import numpy as np
        from support import settled_observation
        from unograsp.robot.grasp import add_jaw, candidates, grasp
        from unograsp.robot.lift import add_lift_rig
        from unograsp.sim.assets import primitive_assets
        from unograsp.sim.builder import ObjectPlan
        from unograsp.sim.layout import BinSpec, CameraSpec
        from unograsp.sim.world import World
        a = {x.key: x for x in primitive_assets()}
        box, ball = a["primitive:box"], a["primitive:sphere"]
        plans = [ObjectPlan(1, ball, "black", (0.0165,), 0.05), ObjectPlan(2, box, "blue", (0.02, 0.04, 0.03), 0.3),
                 ObjectPlan(3, box, "green", (0.02, 0.04, 0.03), 0.3), ObjectPlan(4, box, "red", (0.017, 0.02, 0.03), 0.3),
                 ObjectPlan(5, box, "grey", (0.017, 0.02, 0.03), 0.3)]
        cams = [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)]
        w = World(plans, BinSpec(), cams, 320, 240,
                  extras=lambda s, m: (add_lift_rig(s, m, [1, 2, 3, 4, 5]), add_jaw(s, m, [1, 2, 3, 4, 5])))
        w.set_poses({1: ((0, 0, 0.0165), (1, 0, 0, 0)), 2: ((-0.0375, 0, 0.03), (1, 0, 0, 0)),
                     3: ((0.0375, 0, 0.03), (1, 0, 0, 0)), 4: ((0, 0.0485, 0.03), (1, 0, 0, 0)),
                     5: ((0, -0.0485, 0.03), (1, 0, 0, 0))})
        obs = settled_observation(w, cams[0], 320, 240)
        why = {}
        n = len(candidates(obs, 1, (0.2, 0.15), np.random.default_rng(0), why=why))
        print("candidates", n, int("crowded fallback" in why))
        out = grasp(w, 1, obs, np.random.default_rng(0))
        print("grasp", out.attempts, out.stage)
        """)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines())
    n, crowded = map(int, lines["candidates"].split())
    assert n > 0 and crowded == 1  # no free line: the crowded ones are proposed
    attempts, stage = lines["grasp"].split()
    assert int(attempts) >= 1 and stage in ("None", "slipped")  # tried: held, or a grasp failure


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


# A missing and a damaged step image (a byte flipped mid-file: signature and end intact) of a finished run
# are redrawn by the same command; the whole ones are kept as they are, and so are the results.
def test_a_rerun_redraws_missing_and_damaged_step_images(tmp_path, suite):
    out = tmp_path / "run"
    argv = ("robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--limit", "1", "--quiet", "--out", str(out))
    assert _cli(*argv).returncode == 0
    frames = sorted((out / "images").rglob("*.png"))
    assert len(frames) >= 2
    whole = {f: f.read_bytes() for f in frames}
    results = (out / "results.json").read_bytes()
    frames[0].unlink()
    data = bytearray(whole[frames[1]])
    data[len(data) // 2] ^= 0xFF
    frames[1].write_bytes(bytes(data))
    proc = _cli(*argv)
    assert proc.returncode == 0, proc.stderr
    assert {f: f.read_bytes() for f in frames} == whole  # redrawn exactly, the others untouched
    assert json.loads((out / "results.json").read_bytes()) == json.loads(results)
