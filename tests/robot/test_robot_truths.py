"""The named truths (robot.truths): the extraction truth, its mutual-obstruction rule, and the lift's refusal.

Drawn shapes (the test fake robot) check the logic in-process: the fake
reports what taking an object out moves (``moves``), as the simulator's lift
does. Three bins built in MuJoCo check the cases the image and physics
truths get wrong (run in a child process, as every simulator test).
"""

import json

import pytest

from support import STACK, Fixed, gl_problem, run_script, stack_scenario
from unograsp import reasoners
from unograsp.robot import truths
from unograsp.robot.fake import FakeRobot
from unograsp.robot.interface import Outcome
from unograsp.robot.loop import Contestant, Episode, StepLog
from unograsp.robot.step import StepAnswers

# In the image 3 covers 2 and 1, and 2 covers 1 (the target): image tops [3].
SCENARIO = stack_scenario()
# Taking 1 out moves 2 (it rests on 1); 3 only hides a corner of both and moves nothing: extraction tops [2].
MOVES = {1: {2: 40.0}}
# 2 and 3 wedge each other: each one's extraction moves the other (3's the least, 20 mm).
MUTUAL = {1: {2: 40.0}, 2: {3: 30.0}, 3: {2: 20.0}}


def oracle(name="oracle"):
    answers = StepAnswers(getattr(reasoners.factory(name), "answers_from", "truth"))
    return Contestant(name, lambda a: reasoners.make(name, {"answers": a}), answers)


def fixed(name, ids):
    return Contestant(name, lambda a: Fixed(f"<think>x</think>\n<answer>{ids}</answer>"))


def _extraction(moves):
    """The extraction truth of the fake bin's first state, probing through the fake's own protocol."""
    robot = FakeRobot(STACK, moves=moves)

    def probe(oid):
        saved = robot.save()
        out = robot.extract(oid, None)
        robot.restore(saved)
        return out

    return truths.ExtractionState(truths.Context(None, None, None, 1, probe))


@pytest.mark.parametrize("moves, target, tops, ancestors, cyclic", [
    (MOVES, 1, [2], [2], False),    # 2 rests on the target; 3's overlap moves nothing
    (MOVES, 2, [2], [], False),     # 2 comes out cleanly: free
    (MOVES, 3, [3], [], False),     # 3 too
    (MUTUAL, 1, [3], [2, 3], True),  # 2 and 3 wedged: the least-disturbing one (3) is valid, marked
    (MUTUAL, 3, [3], [], True),     # ... so 3 is free by the rule
    (MUTUAL, 2, [3], [3], True),    # ... and 2 waits for it
    ({}, 1, [1], [], False),        # nothing moves anything: all free
])
def test_extraction_truth_and_the_mutual_rule(moves, target, tops, ancestors, cyclic):
    tr = _extraction(moves).of(target)
    assert sorted(tr.tops) == tops and sorted(tr.ancestors) == ancestors and tr.cyclic == cyclic


@pytest.mark.parametrize("order", [
    [1],        # the target first (what the loop does)
    [3, 1],     # the rule's pick asked first
    [2, 3, 1],  # the other member first
])
def test_the_mutual_rule_does_not_depend_on_who_asks_first(order):
    st = _extraction(MUTUAL)
    for oid in order:
        st.of(oid)
    tr = st.of(1)
    assert (sorted(tr.tops), sorted(tr.ancestors)) == ([3], [2, 3]) and st.mutual == [3]


def _rows(path):
    return [json.loads(x) for x in path.read_text().splitlines() if "episode_done" not in x]


@pytest.mark.parametrize("outcome, moved", [
    (Outcome(False, 1, attempts=0, stage="pinned"), False),        # a refused lift: the weld never switched on
    (Outcome(False, 1, attempts=0, stage="no_candidate"), False),  # no grasp found: the jaw stayed parked
    (Outcome(False, 1, attempts=1, stage="unplannable"), False),   # the arm found no path: it never left
    (Outcome(False, 1, attempts=2, stage="slipped"), True),        # tried and dropped: the jaw moved
    (Outcome(False, 1, stage="slipped", reason="rose only 20 mm"), True),  # a lift that rose too little
    (Outcome(True, 1, disturbance_settled_mm=0.0), True),          # out cleanly: a real 0 mm counts
])
def test_what_counts_as_a_hand_that_moved(outcome, moved):
    assert outcome.hand_moved is moved


def test_disturbance_is_averaged_over_the_executions_that_moved_the_hand(tmp_path):
    # The reasoner names the pinned target first (refused: nothing moves), then 2 and the target: two lifts
    # moved the hand, and only they enter the disturbance.
    answers = iter(["<answer>[1]</answer>", "<answer>[2]</answer>", "<answer>[1]</answer>"])

    class Scripted(Fixed):
        def reason(self, requests):
            return [next(answers)]

    robot = FakeRobot(STACK, moves=MOVES, refuses_pinned=True)
    c = Contestant("me", lambda a: Scripted(""))
    r = Episode(robot, SCENARIO, [c], StepLog(tmp_path / "log.jsonl"), truth="extraction").run_closed(c)
    rows = _rows(tmp_path / "log.jsonl")
    assert [x["outcome"]["stage"] for x in rows] == ["pinned", None, None]
    assert r.grasps == 3 and len(r.disturbance_mm) == 2


@pytest.mark.parametrize("moves, truth", [
    (MOVES, "extraction"),   # extraction tops [2], then the target
    (MUTUAL, "extraction"),  # the mutual rule's pick first
    (MOVES, "image"),        # image tops [3], [2], then the target
])
@pytest.mark.parametrize("mode", ["paper", "closed"])
def test_the_oracle_of_the_validating_truth_always_succeeds_with_a_refusing_lift(tmp_path, moves, truth, mode):
    robot = FakeRobot(STACK, moves=moves, refuses_pinned=True)
    log = StepLog(tmp_path / "log.jsonl")
    c = oracle()
    ep = Episode(robot, SCENARIO, [c], log, truth=truth)
    res = ep.run_paper()["oracle"] if mode == "paper" else ep.run_closed(c)
    assert res.success and res.failure is None
    rows = _rows(tmp_path / "log.jsonl")
    # Every row logs every truth the fake gives (no physics: it has none), the validating one as "truth".
    assert all(set(r["truths"]) == {"image", "physics", "extraction"} and r["truths"]["physics"] is None
               and r["truth"] == r["truths"][truth] for r in rows)
    assert all(r["outcome"]["stage"] != "pinned" for r in rows if r["executed"])


@pytest.mark.parametrize("named, executed, stage", [
    (1, False, "pinned"),  # the target: 2 rests on it (extraction), refused and not moved
    (2, True, None),       # extraction-free: lifted
    (3, True, None),       # free too (its image overlap is no obstruction)
])
def test_the_lifts_refusal_is_the_truths_answer(tmp_path, named, executed, stage):
    robot = FakeRobot(STACK, moves=MOVES, refuses_pinned=True)
    c = fixed("me", [named])
    Episode(robot, SCENARIO, [c], StepLog(tmp_path / "log.jsonl"), truth="extraction").run_closed(c)
    first = _rows(tmp_path / "log.jsonl")[0]
    assert (named in robot.executed) == executed and first["outcome"]["stage"] == stage
    free = named != 1  # what the extraction truth says of the named object
    assert executed == free


def test_the_image_oracle_answers_the_image_gt_under_the_extraction_truth(tmp_path):
    robot = FakeRobot(STACK, moves=MOVES, refuses_pinned=True)
    res = Episode(robot, SCENARIO, [oracle(), oracle("oracle-image")], StepLog(tmp_path / "log.jsonl"),
                  truth="extraction").run_paper()
    first = {r["reasoner"]: r for r in _rows(tmp_path / "log.jsonl") if r["step"] == 0}
    assert first["oracle"]["predicted"] == [2] and first["oracle-image"]["predicted"] == [3]
    assert res["oracle"].success and not res["oracle-image"].success  # 3 is no extraction top


@pytest.mark.parametrize("truth, says", [
    ("nonsense", "choose one of image, physics, extraction"),  # an unknown truth
    ("physics", "gives no physics truth"),                     # the fake has no physics
])
def test_a_truth_that_cannot_be_given_is_one_usage_error(tmp_path, truth, says):
    from unograsp.errors import UsageError

    with pytest.raises(UsageError) as err:
        Episode(FakeRobot(STACK), SCENARIO, [oracle()], StepLog(tmp_path / "log.jsonl"), truth=truth)
    assert says in str(err.value) and "\n" not in str(err.value)


# Hand-built bins. The extraction truth is computed through the protocol (save, the lift, restore).
BUILT = """
    import json, math
    from unograsp.robot import truths
    from unograsp.robot.lift import add_lift_rig, lift
    from unograsp.robot.observe import physics_truth
    from unograsp.robot.physical import obstructions, rests_on
    from unograsp.sim.assets import primitive_assets
    from unograsp.sim.builder import ObjectPlan
    from unograsp.sim.layout import BinSpec, CameraSpec
    from unograsp.sim.world import World
    A = {a.key.split(":")[1]: a for a in primitive_assets()}
    S = math.sqrt(0.5)
    T = math.radians(10)
    CASES = {
        # a ball on the floor between two boxes, one with a box on it: nothing holds the ball
        "ball": {1: ("sphere", (0.0165,), 0.05, (0, 0, 0.0165), (1, 0, 0, 0)),
                 2: ("box", (0.03, 0.02, 0.015), 0.2, (0.047, 0, 0.015), (1, 0, 0, 0)),
                 3: ("box", (0.02, 0.03, 0.015), 0.2, (0, 0.047, 0.015), (1, 0, 0, 0)),
                 4: ("box", (0.02, 0.02, 0.01), 0.1, (0.047, 0, 0.04), (1, 0, 0, 0))},
        # a capsule on the floor with a plate leaning on its flank (about 40 % of the plate's weight)
        "lean": {1: ("capsule", (0.015, 0.05), 0.1, (0, 0, 0.015), (S, S, 0, 0)),
                 2: ("box", (0.05, 0.035, 0.006), 0.15, (-0.062, 0, 0.006 + 0.05 * math.sin(T)),
                     (math.cos(-T / 2), 0, math.sin(-T / 2), 0))},
        # a bottle-like capsule bridging two tall boxes 4 cm above a low box (the target): no contact
        "overhang": {1: ("box", (0.02, 0.02, 0.01), 0.1, (0, 0, 0.01), (1, 0, 0, 0)),
                     2: ("box", (0.02, 0.02, 0.03), 0.2, (-0.06, 0, 0.03), (1, 0, 0, 0)),
                     3: ("box", (0.02, 0.02, 0.03), 0.2, (0.06, 0, 0.03), (1, 0, 0, 0)),
                     4: ("capsule", (0.012, 0.06), 0.1, (0, 0, 0.072), (S, 0, S, 0))},
    }
    out = {}
    for name, objs in CASES.items():
        plans = [ObjectPlan(i, A[k], "red", size, mass) for i, (k, size, mass, _, _) in objs.items()]
        w = World(plans, BinSpec(), [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)], 64, 48,
                  extras=lambda s, m: add_lift_rig(s, m, list(objs)))
        w.set_poses({i: (pos, quat) for i, (_, _, _, pos, quat) in objs.items()})
        w.settle(1.5)

        def probe(oid):
            saved = w.state()
            o = lift(w, oid)
            w.restore(saved)
            return o

        ext = truths.ExtractionState(truths.Context(None, None, None, 1, probe)).of(1)
        phys = physics_truth(obstructions(w, 1), 1)
        rest = max((f for (u, lo), f in rests_on(w).items() if lo == 1), default=0.0)
        out[name] = {"extraction": sorted(ext.ancestors), "physics": sorted(phys.ancestors), "rest": rest}
    print(json.dumps(out))
"""


@pytest.mark.skipif(gl_problem() is not None, reason=f"needs MuJoCo ({gl_problem()})")
def test_the_three_judged_cases_come_out_as_judged():
    proc = run_script(BUILT)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["ball"]["extraction"] == []  # the ball on the floor is free
    # The leaning plate carries weight on the capsule (physics: an obstructor), yet lifting the capsule moves
    # it less than the threshold: free under the extraction truth.
    assert out["lean"]["rest"] > 0.2 and out["lean"]["physics"] == [2] and out["lean"]["extraction"] == []
    # The bridging capsule touches nothing of the target (physics: free) but blocks its lift: an obstructor.
    assert out["overhang"]["physics"] == [] and out["overhang"]["extraction"] == [4]


# A 3 cm cube boxed in by four light 6 cm balls, 2 mm away: the lift alone touches none of them, but no finger
# line of the jaw is free (every footprint lies on a ball, higher than the cube's top), so the jaw's fingers
# come down on the two balls across its closing line and push them away.
JAW = """
    import json, math
    import numpy as np
    from unograsp.robot import truths
    from support import settled_observation
    from unograsp.robot.grasp import add_jaw, candidates, extraction
    from unograsp.robot.lift import add_lift_rig, lift
    from unograsp.sim.assets import primitive_assets
    from unograsp.sim.builder import ObjectPlan
    from unograsp.sim.layout import BinSpec, CameraSpec
    from unograsp.sim.world import World
    a = {x.key: x for x in primitive_assets()}
    plans = [ObjectPlan(1, a["primitive:box"], "red", (0.015, 0.015, 0.015), 0.1)]
    poses = {1: ((0, 0, 0.015), (1, 0, 0, 0))}
    for k in range(4):
        th = k * math.pi / 2
        plans.append(ObjectPlan(2 + k, a["primitive:sphere"], "blue", (0.03,), 0.02))
        poses[2 + k] = ((0.047 * math.cos(th), 0.047 * math.sin(th), 0.03), (1, 0, 0, 0))
    cams = [CameraSpec("top", (0, 0, 0.8), (0, 0.001, 0), 30.0)]
    w = World(plans, BinSpec(), cams, 320, 240,
              extras=lambda s, m: (add_lift_rig(s, m, list(poses)), add_jaw(s, m, list(poses))))
    w.set_poses(poses)
    obs = settled_observation(w, cams[0], 320, 240)
    why = {}
    candidates(obs, 1, (w.bin_spec.half_x, w.bin_spec.half_y), np.random.default_rng(0), why=why)
    out = {"crowded": "crowded fallback" in why}
    for name, extract in (("lift", lambda oid: lift(w, oid)),
                          ("jaw", lambda oid: extraction(w, oid, obs, np.random.default_rng(0)))):
        def probe(oid):
            saved = w.state()
            o = extract(oid)
            w.restore(saved)
            return o

        out[name] = sorted(truths.ExtractionState(truths.Context(None, obs, None, 1, probe)).of(1).ancestors)
    print(json.dumps(out))
"""


@pytest.mark.skipif(gl_problem() is not None, reason=f"needs MuJoCo ({gl_problem()})")
def test_the_grasp_probe_counts_what_the_jaws_fingers_hit():
    proc = run_script(JAW)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["crowded"]  # no free finger line: the fingers must land on the balls
    assert out["lift"] == []  # straight up, the cube touches no ball: free for the lift
    # The jaw's approach and closing push the two balls across its closing line: they obstruct the grasp.
    assert len(out["jaw"]) == 2 and set(out["jaw"]) <= {2, 3, 4, 5} and sum(out["jaw"]) in (6, 8)

