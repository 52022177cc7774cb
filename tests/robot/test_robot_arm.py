"""``--arm ur5e``: the UR5e built from its DH table, mink IK, reachability, the parked arm, a grasp with it.

MuJoCo work runs in child processes, as in tests/robot/test_robot_sim.py
(tests/conftest.py explains why). Hand-built bins: primitives only.
"""

import importlib.util
import json
import os
import subprocess
import sys
import textwrap

import pytest

from support import gl_problem, robot_scenes, robot_suite, run_cli

pytestmark = [
    pytest.mark.skipif(importlib.util.find_spec("mink") is None, reason="needs mink (the robot extra)"),
    pytest.mark.skipif(gl_problem() is not None, reason=f"needs MuJoCo and a headless GL ({gl_problem()})"),
]

# A world with the arm (or the floating jaw) and a 5 cm cube in the bin, for the child scripts.
WORLD = """
    import json, sys
    import numpy as np
    from unograsp.robot import arm
    from unograsp.robot.grasp import add_jaw, park_jaw
    from unograsp.robot.lift import add_lift_rig
    from unograsp.sim.assets import primitive_assets
    from unograsp.sim.builder import ObjectPlan
    from unograsp.sim.layout import BinSpec, CameraSpec
    from unograsp.sim.world import World
    box = next(a for a in primitive_assets() if a.key == "primitive:box")
    CAMS = [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)]
    PLANS = [ObjectPlan(1, box, "red", (0.025, 0.025, 0.025), 0.2), ObjectPlan(2, box, "blue", (0.06, 0.06, 0.02), 0.3)]

    def world(with_arm=True, cube=(-0.1, 0.0)):
        w = World(PLANS, BinSpec(), CAMS, 320, 240,
                  extras=lambda s, m: (add_lift_rig(s, m, [1, 2]),
                                       (arm.add_arm if with_arm else add_jaw)(s, m, [1, 2])))
        w.set_poses({1: ((cube[0], cube[1], 0.025), (1, 0, 0, 0)), 2: ((0.08, 0.0, 0.02), (1, 0, 0, 0))})
        hand = arm.ArmHand(w) if with_arm else None
        hand.park() if with_arm else park_jaw(w)
        w.settle(1.0)
        return w, hand
"""


def _py(code: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(WORLD) + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


_cli = run_cli


def test_built_arm_matches_the_dh_forward_kinematics():
    # The flange of the compiled world (jaw attached) against the DH product, at zero, the ready and park poses
    # and three random configurations.
    out = _py("""
        w, hand = world()
        m, d, mj = w.model, w.data, w.mujoco
        fl = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "ur5e_flange")
        rng = np.random.default_rng(3)
        qs = [np.zeros(6), np.array(arm.READY_Q), np.array(arm.PARK_Q)] + [rng.uniform(-3, 3, 6) for _ in range(3)]
        errs = []
        for q in qs:
            d.qpos[hand.arm_q] = q
            mj.mj_kinematics(m, d)
            T = arm.dh_forward(q)
            errs.append([float(np.abs(d.xpos[fl] - (T[:3, 3] + arm.BASE_POS)).max()),
                         float(np.abs(d.xmat[fl].reshape(3, 3) - T[:3, :3]).max())])
        print(json.dumps(errs))
        """)
    assert len(out) == 6
    for pos_err, rot_err in out:
        assert pos_err < 1e-3  # metres: mm tolerance
        assert rot_err < 1e-3


def test_ik_reaches_above_the_bin_and_refuses_what_is_out_of_reach():
    out = _py("""
        from unograsp.robot.grasp import Candidate
        w, hand = world()
        res = {}
        # IK above the bin centre; the world's own tool site is checked at the solution, not mink's error.
        q, pe, re = hand.ik.solve((0.0, 0.0, 0.25), 0.7, arm.READY_Q)
        w.data.qpos[hand.arm_q] = q
        w.mujoco.mj_kinematics(w.model, w.data)
        res["centre_mm"] = float(np.linalg.norm(w.data.site_xpos[hand.site] - (0.0, 0.0, 0.25))) * 1000
        res["centre_ik_mm"] = pe * 1000
        hand.park()
        cases = {
            "far": Candidate(1.5, 0.0, 0.0, 0.03, 0.05, 0.0),        # 1.9 m from the base: out of reach
            "wall": Candidate(0.19, 0.0, 0.0, 0.03, 0.05, 0.0),      # the fingers straddle the +x wall
            "floor": Candidate(0.0, 0.0, 0.0, -0.03, 0.05, 0.0),     # the fingertips 3 cm into the floor
            "fine": Candidate(-0.1, 0.0, 0.0, 0.005, 0.05, 0.0),     # the cube itself: plannable
        }
        for name, c in cases.items():
            if name == "fine":
                hand.place((c.x, c.y, c.z_tip + 0.05 + 0.10), c.yaw, 0.07)
                res[name] = "planned"
                hand.park()
            else:
                res[name] = hand.attempt(1, [c], None)[1]
        print(json.dumps(res))
        """)
    assert out["centre_mm"] < 1.0 and out["centre_ik_mm"] < 1.0
    assert out["far"] == "unreachable"
    assert out["wall"] == "arm collides with the bin"
    assert out["floor"] == "arm collides with the bin"
    assert out["fine"] == "planned"


def test_the_parked_arm_is_outside_the_camera_view():
    # The same bin with the parked arm and with the floating jaw (parked far away): the same pixels. The arm
    # at its ready pose above the bin does show up, so the comparison can tell.
    out = _py("""
        from unograsp.sim.render import Renderer
        with Renderer(320, 240) as r:
            wa, hand = world(with_arm=True)
            parked = wa.render(r, "top")
            seen_parked = hand.pixels_in_view(r, "top")
            hand._set_arm(np.array(arm.READY_Q), 0.0)
            ready = wa.render(r, "top")
            seen_ready = hand.pixels_in_view(r, "top")
            wj, _ = world(with_arm=False)
            none = wj.render(r, "top")
        print(json.dumps({
            "inst_parked": int((parked.instance_map != none.instance_map).sum()),
            "depth_parked": int((np.abs(parked.depth - none.depth) > 1e-4).sum()),
            "rgb_parked": int((parked.rgb != none.rgb).any(-1).sum()),
            "depth_ready": int((np.abs(ready.depth - none.depth) > 1e-4).sum()),
            "seen_parked": seen_parked, "seen_ready": seen_ready}))
        """)
    assert out["inst_parked"] == 0 and out["depth_parked"] == 0 and out["rgb_parked"] == 0
    assert out["depth_ready"] > 1000  # the arm above the bin covers thousands of pixels
    # The arm's own pixel count (a render with only its geoms marked) agrees.
    assert out["seen_parked"] == 0 and out["seen_ready"] > 1000


def test_the_arm_grasps_a_free_5cm_cube():
    out = _py("""
        from unograsp.robot.grasp import grasp
        from unograsp.robot.interface import Observation
        from unograsp.sim.render import Renderer
        w, hand = world()
        with Renderer(320, 240) as r:
            rv = w.render(r, "top")
        fx, fy, cx, cy = CAMS[0].intrinsics(320, 240)
        obs = Observation(rv.rgb, rv.depth, rv.instance_map, dict(fx=fx, fy=fy, cx=cx, cy=cy, width=320, height=240),
                          CAMS[0].pose_opencv())
        z0 = float(w.data.xpos[w.objs.body[1]][2])
        risen = []
        # Record the cube's rise and the pads' hold at the top of the lift, inside the executor's own run.
        real_attempt = arm._attempt
        def watched(world_, jaw, oid, c, on_chunk):
            ok, reason = real_attempt(world_, jaw, oid, c, on_chunk)
            risen.append((float(world_.data.xpos[world_.objs.body[oid]][2]) - z0, len(jaw.touching(oid))))
            return ok, reason
        arm._attempt = watched
        out = grasp(w, 1, obs, np.random.default_rng(0), hand=hand)
        print(json.dumps({"success": out.success, "removed": out.removed, "risen": risen, "reason": out.reason}))
        """)
    assert out["success"], out["reason"]
    assert out["removed"] == [1]
    rise, pads = out["risen"][-1]
    assert rise >= 0.10 and pads == 2  # 10 cm up, between both pads


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    return robot_suite(robot_scenes(tmp_path_factory.mktemp("arm")))


@pytest.mark.parametrize("argv, code, says", [
    (["--executor", "grasp", "--arm", "ur5e"], 0, None),                 # the oracle, the arm, paper mode
    (["--executor", "lift", "--arm", "ur5e"], 2, "needs --executor grasp"),  # the arm only carries the jaw
])
def test_robot_run_with_the_arm(tmp_path, suite, argv, code, says):
    out = tmp_path / "run"
    # Without MUJOCO_GL set, as from a shell: importing mink (which imports mujoco) must not pick the GL backend.
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = _cli("robot", "run", "--suite", str(suite), "--reasoner", "oracle", "--out", str(out), "--quiet",
                "--no-images", *argv, env=env)
    assert proc.returncode == code, proc.stderr
    if says:
        assert len(proc.stderr.strip().splitlines()) == 1 and says in proc.stderr
    else:
        r = json.loads((out / "results.json").read_text())
        assert r["reasoners"]["oracle"]["step_validity"] == 1.0
        assert r["reasoners"]["oracle"]["grasp_success"] > 0  # the arm did take objects out
        assert json.loads((out / "run_config.json").read_text())["identity"]["arm"] == "ur5e"
