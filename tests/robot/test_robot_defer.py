"""``robot run --defer-below P``: a low-confidence answer defers the step to the operator, counted apart.

On drawn shapes (the fake robot), in-process: the stack 3 on 2 on the
target 1, whose correct removals are 3, 2, then the target. A scripted
reasoner gives each step's text with a confidence (a ScoredOutput, as the
learned and geometric reasoners do) or without one (a plain string).
"""

import json
import os
import subprocess
import sys

import pytest

from unograsp.reasoners.confidence import ScoredOutput
from unograsp.robot.fake import FakeRobot
from unograsp.robot.loop import Contestant, Episode, Scenario, StepLog
from unograsp.robot.results import aggregate, markdown_table

STACK = [
    {"id": 1, "box": (20, 20, 70, 60), "depth": 0.9, "colour": "red", "category": "box"},
    {"id": 2, "box": (35, 10, 85, 50), "depth": 0.8, "colour": "blue", "category": "book"},
    {"id": 3, "box": (60, 30, 95, 75), "depth": 0.7, "colour": "green", "category": "box"},
]
SCENARIO = Scenario("stack", "none", 1, "grasp the red box", "Medium", 2, 2, 3)
RIGHT = ["<answer>[3]</answer>", "<answer>[2]</answer>", "<answer>[1]</answer>"]  # the correct removals
WRONG = "<answer>[1]</answer>"  # the target while it is still obstructed


class Scripted:
    """Gives (text, confidence) in turn; a confidence of None gives a plain string (no confidence)."""

    name = "scripted"
    inputs = frozenset()

    def __init__(self, script, calls=None):
        self.script, self.calls = iter(script), calls if calls is not None else []

    def reason(self, requests):
        self.calls.extend(requests)
        text, conf = next(self.script)
        return [text if conf is None else ScoredOutput(text, conf, {})]


def contestant(script, calls=None):
    return Contestant("s", lambda answers: Scripted(script, calls))


def _log_rows(path):
    return [json.loads(x) for x in path.read_text().splitlines()]


@pytest.mark.parametrize("script, p, expect", [
    # wrong at every step but unsure: every step deferred, none invalid; the operator names the free target last
    ([(WRONG, 0.2)] * 3, 0.5, dict(success=True, deferrals=3, valid=0, executed=[1], failure=None)),
    # the same answers at P = 0: never deferred, out at once as an invalid step
    ([(WRONG, 0.2)] * 3, 0.0, dict(success=False, deferrals=0, valid=0, executed=[], failure="invalid reasoning")),
    # no confidence at all (plain text): never deferred, however high P is
    ([(WRONG, None)] * 3, 1.0, dict(success=False, deferrals=0, valid=0, executed=[], failure="invalid reasoning")),
    # sure and right: nothing deferred, its own executions 3, 2, 1
    ([(t, 0.9) for t in RIGHT], 0.5, dict(success=True, deferrals=0, valid=3, executed=[3, 2, 1], failure=None)),
    # unsure in the middle only: step 1 deferred, nothing of it executed (the operator removes 2 as every step)
    ([(RIGHT[0], 0.9), (WRONG, 0.3), (RIGHT[2], 0.8)], 0.5,
     dict(success=True, deferrals=1, valid=2, executed=[3, 1], failure=None)),
    # a confidence of exactly P is not below it: acted on (and invalid)
    ([(WRONG, 0.5)] * 3, 0.5, dict(success=False, deferrals=0, valid=0, executed=[], failure="invalid reasoning")),
])
def test_paper_mode_defers_below_p_and_counts_it_apart(tmp_path, script, p, expect):
    robot = FakeRobot(STACK)
    c = contestant(script)
    r = Episode(robot, SCENARIO, [c], StepLog(tmp_path / "log.jsonl"), defer_below=p).run_paper()["s"]
    assert r.success is expect["success"] and r.failure == expect["failure"]
    assert r.deferrals == expect["deferrals"] and r.valid_steps == expect["valid"]
    assert robot.executed == expect["executed"]
    rows = _log_rows(tmp_path / "log.jsonl")
    assert sum(row["deferred"] for row in rows) == r.deferrals and len(rows) == r.steps
    assert r.confident_steps == sum(row["confidence"] is not None for row in rows)


def test_a_deferred_step_logs_what_its_answer_would_have_been_judged(tmp_path):
    c = contestant([(WRONG, 0.2)] * 3)
    Episode(FakeRobot(STACK), SCENARIO, [c], StepLog(tmp_path / "log.jsonl"), defer_below=0.5).run_paper()
    rows = _log_rows(tmp_path / "log.jsonl")
    # Steps 0 and 1: the target named while obstructed (would be invalid); step 2: the target is free (would be valid).
    assert ["still obstructed" in (row["would_be_invalid"] or "") for row in rows] == [True, True, False]
    assert [row["operator_named"] for row in rows] == [3, 2, 1]
    # neither valid nor invalid: the operator answered
    assert all(row["valid"] is None and row["deferred"] and row["confidence"] == 0.2 for row in rows)


@pytest.mark.parametrize("script, p, executed, deferrals, valid", [
    ([(WRONG, 0.2)] * 3, 0.5, [3, 2, 1], 3, 0),                           # all deferred: the operator's removals
    ([(RIGHT[0], 0.9), ("<answer>[2]</answer>", 0.1), (RIGHT[2], 0.9)], 0.5, [3, 2, 1], 1, 2),  # one deferred
    ([(WRONG, None)], 1.0, [1], 0, 0),                                    # no confidence: acted on (out of order)
])
def test_closed_mode_executes_the_operators_removal_for_a_deferral(tmp_path, script, p, executed, deferrals, valid):
    robot = FakeRobot(STACK)
    c = contestant(script)
    r = Episode(robot, SCENARIO, [c], StepLog(tmp_path / "log.jsonl"), defer_below=p).run_closed(c)
    assert robot.executed == executed and r.deferrals == deferrals and r.valid_steps == valid
    assert r.success is (deferrals > 0 or valid == 3) and r.extra_removals == 0


def test_resume_replays_the_logged_confidence_so_deferrals_are_exact(tmp_path):
    log_path = tmp_path / "log.jsonl"
    script = [(RIGHT[0], 0.9), (WRONG, 0.3), (RIGHT[2], 0.8)]
    first = Episode(FakeRobot(STACK), SCENARIO, [contestant(script)], StepLog(log_path),
                    defer_below=0.5).run_paper()["s"]
    lines = log_path.read_text().splitlines()
    log_path.write_text(lines[0] + "\n" + lines[1] + "\n")  # killed after step 1 (the deferred one)
    # Asked again, the reasoner would now be sure of a wrong answer: only step 2 may be asked.
    calls = []
    again = Episode(FakeRobot(STACK), SCENARIO, [contestant([(RIGHT[2], 0.8)], calls)], StepLog(log_path),
                    defer_below=0.5).run_paper()["s"]
    assert len(calls) == 1
    assert again.to_dict() | {"seconds": 0} == first.to_dict() | {"seconds": 0}
    assert again.deferrals == 1


@pytest.mark.parametrize("p", [-0.1, 1.5, float("nan")])  # outside [0, 1], and NaN
def test_a_bad_defer_below_is_a_usage_error(tmp_path, p):
    from unograsp.errors import UsageError

    with pytest.raises(UsageError, match="--defer-below"):
        Episode(FakeRobot(STACK), SCENARIO, [], StepLog(tmp_path / "log.jsonl"), defer_below=p)


def _ep(name, ok, steps, valid, deferrals, confident):
    return {"scenario": "s", "difficulty": "Easy", "reasoner": name,
            "result": {"success": ok, "steps": steps, "valid_steps": valid, "deferrals": deferrals,
                       "confident_steps": confident, "grasps": 1, "grasp_successes": 1, "extra_removals": 0,
                       "out_of_order": 0, "dropped": 0, "disturbance_mm": [], "failure": None if ok else "x",
                       "level": "Easy", "cleared": None, "seconds": {}, "status": ""}}


def test_aggregate_gives_success_with_and_without_help_and_the_deferral_rate():
    rows = [_ep("learned", True, 2, 1, 1, 2),    # succeeded with one deferral: helped
            _ep("learned", True, 2, 2, 0, 2),    # succeeded alone
            _ep("learned", False, 2, 1, 0, 2),   # failed (an invalid step)
            _ep("oracle", True, 2, 2, 0, 0)]     # no confidence: never defers
    res = aggregate(rows, "paper", "lift", 0, 3, defer_below=0.5)
    assert res["defer_below"] == 0.5
    e = res["reasoners"]["learned"]
    assert e["Easy"]["success"] == round(2 / 3, 4) and e["unaided"]["Easy"]["success"] == round(1 / 3, 4)
    assert e["deferrals"] == {"count": 1, "per_step": round(1 / 6, 4), "episodes": 1, "gives_confidence": True}
    assert e["step_validity"] == round(4 / 5, 4)  # over the 5 steps it answered itself, not the deferred one
    assert res["reasoners"]["oracle"]["deferrals"]["gives_confidence"] is False
    table = markdown_table(res)
    assert "Average unaided" in table and "never (no confidence)" in table and "17 (1)" in table
    # P = 0: the table is the one without deferral columns
    assert "Average unaided" not in markdown_table(aggregate(rows, "paper", "lift", 0, 3, defer_below=0.0))


ADAPTER = '''
from unograsp.robot.fake import FakeRobot

def make_robot(ctx):
    return FakeRobot([{"id": 1, "box": (20, 20, 70, 60), "depth": 0.9, "colour": "red", "category": "box"},
                      {"id": 2, "box": (35, 10, 85, 50), "depth": 0.8, "colour": "blue", "category": "book"}])
'''


def _cli(tmp_path, *argv):
    site = tmp_path / "site"
    (site / "toy_arm-0.1.dist-info").mkdir(parents=True, exist_ok=True)
    (site / "toy_arm.py").write_text(ADAPTER)
    (site / "toy_arm-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-arm\nVersion: 0.1\n")
    (site / "toy_arm-0.1.dist-info" / "entry_points.txt").write_text("[unograsp.robots]\ntoy = toy_arm:make_robot\n")
    suite = tmp_path / "suite.json"
    suite.write_text(json.dumps({"format": "unograsp-robot-suite/1", "seed": 0, "scenes": str(tmp_path), "counts": {},
                                 "scenarios": [{**SCENARIO.__dict__, "id": "pair", "scene": "bin"}]}))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "unograsp.cli", "robot", "run", "--suite", str(suite), "--robot",
                           "toy", "--reasoner", "oracle", "--out", str(tmp_path / "out"), "--no-images", "--quiet",
                           *argv], capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.parametrize("p", ["1.5", "-1", "nan"])  # outside [0, 1], and NaN
def test_cli_bad_defer_below_is_one_line_and_exit_2(tmp_path, p):
    proc = _cli(tmp_path, "--defer-below", p)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "--defer-below" in proc.stderr


def test_cli_records_defer_below_and_a_resume_with_another_p_is_refused(tmp_path):
    proc = _cli(tmp_path, "--defer-below", "0.5")
    assert proc.returncode == 0, proc.stderr
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert res["defer_below"] == 0.5
    assert res["reasoners"]["oracle"]["deferrals"] == {"count": 0, "per_step": 0.0, "episodes": 0,
                                                       "gives_confidence": False}  # the oracle gives none
    again = _cli(tmp_path, "--defer-below", "0.25")  # part of the run's identity: not resumed under another P
    assert again.returncode == 2 and "defer_below" in again.stderr, again.stderr


@pytest.mark.parametrize("p, columns", [
    (0.5, True),   # a run that could defer: the over-seeds table gives unaided success and the deferral rate
    (0.0, False),  # P = 0: the over-seeds table as without --defer-below
])
def test_over_seeds_table_gives_the_deferral_figures_when_p_is_set(p, columns):
    from unograsp.robot.results import combine_seeds, seed_rows

    rows = [_ep("learned", True, 2, 1, 1, 2), _ep("learned", True, 2, 2, 0, 2)]
    per_seed = [dict(aggregate(rows, "paper", "lift", s, 2, defer_below=p), seed=s) for s in (0, 1)]
    head, table = seed_rows(json.loads(json.dumps(combine_seeds(per_seed), sort_keys=True)))
    cell = dict(zip(head, table[0]))
    assert ("Average_unaided" in cell) is columns and ("deferred_per_step" in cell) is columns
    if columns:
        assert cell["Average_unaided"] == "50.0 [50.0, 50.0]" and cell["deferred_per_step"] == "25.0 [25.0, 25.0]"
