"""The step-wise loop on drawn shapes (the test fake robot): validation, both modes, failures, logs, results.

No simulator here: :class:`unograsp.robot.fake.FakeRobot` z-buffers flat
shapes, so the truth and every request are hand-checkable and the loop runs
in-process in milliseconds.
"""

import json

import pytest

from unograsp import reasoners
from unograsp.robot.fake import FakeRobot
from unograsp.robot.loop import Contestant, Episode, Scenario, StepLog, validate
from unograsp.robot.observe import Truth
from unograsp.robot.results import aggregate

# A on B on the target: 3 (green) covers 2 (blue book), which covers 1 (the red box, the target).
STACK = [
    {"id": 1, "box": (20, 20, 70, 60), "depth": 0.9, "colour": "red", "category": "box"},
    {"id": 2, "box": (35, 10, 85, 50), "depth": 0.8, "colour": "blue", "category": "book"},
    {"id": 3, "box": (60, 30, 95, 75), "depth": 0.7, "colour": "green", "category": "box"},
]
SCENARIO = Scenario("stack", "none", 1, "grasp the red box", "Medium", 2, 2, 3)


class Fixed:
    """A reasoner that always says the same text."""

    name = "fixed"
    inputs = frozenset()

    def __init__(self, text):
        self.text = text

    def reason(self, requests):
        return [self.text] * len(requests)


class Broken:
    name = "broken"
    inputs = frozenset()

    def reason(self, requests):
        raise RuntimeError("model fell over")


def oracle():
    # The oracle reads the step's in-memory answers (the operator's graph), handed to it as ``answers``.
    return Contestant("oracle", lambda answers: reasoners.make("oracle", {"answers": answers}))


def fixed(name, text):
    return Contestant(name, lambda answers: Fixed(text))


@pytest.mark.parametrize("ids, expect", [
    ([3], None),                       # the one free top obstructor: valid
    ([], "no object named"),           # unreadable answer
    ([0], "names the bin"),            # a point on the bin
    ([9], "not in the bin"),           # an id nobody has
    ([1], "target while it is still obstructed"),  # the target itself, too early
    ([2], "not top-level"),            # an obstructor, but not a free one
    ([3, 2], "not top-level"),         # one wrong id spoils the answer
])
def test_validate(ids, expect):
    tr = Truth(tops=(3,), ancestors=(2, 3), k_min=2, k_max=2, difficulty="Medium")
    reason = validate(ids, tr, [1, 2, 3], target=1)
    assert (reason is None) if expect is None else (expect in reason)


def test_paper_mode_oracle_two_removals_then_grasp_and_self_answer_out_at_step_one(tmp_path):
    robot = FakeRobot(STACK)
    me = fixed("self", "<think>Object 1 is not occluded.</think>\n<answer>[1]</answer>")
    res = Episode(robot, SCENARIO, [oracle(), me], StepLog(tmp_path / "log.jsonl")).run_paper()
    assert res["oracle"].success and res["oracle"].valid_steps == 3
    # Executions are reset, so the oracle's tries are 3, 2, then the target; the operator removed 3 and 2.
    assert robot.executed == [3, 2, 1] and robot.present() == [1]
    assert not res["self"].success and res["self"].steps == 1 and "still obstructed" in res["self"].status


def test_closed_mode_oracle_removes_exactly_the_two_obstructors(tmp_path):
    robot = FakeRobot(STACK)
    r = Episode(robot, SCENARIO, [oracle()], StepLog(tmp_path / "log.jsonl")).run_closed(oracle())
    assert r.success and r.extra_removals == 0
    assert robot.executed == [3, 2, 1]


@pytest.mark.parametrize("contestant", [
    fixed("junk", "I would rather not say."),             # no answer block at all
    fixed("junk", "<answer>[banana]</answer>"),           # an answer that is no id list
    Contestant("broken", lambda answers: Broken()),       # a reasoner that raises
])
def test_junk_is_an_invalid_step_not_a_crash(tmp_path, contestant):
    res = Episode(FakeRobot(STACK), SCENARIO, [contestant], StepLog(tmp_path / "log.jsonl")).run_paper()
    r = res[contestant.name]
    assert not r.success and r.valid_steps == 0 and r.status.startswith("invalid at step 0")


@pytest.mark.parametrize("fail, success", [
    ([3], True),   # an obstructor slips: physical, counted, and the operator removes it anyway
    ([1], False),  # the target itself slips: the episode fails (physically)
])
def test_paper_mode_grasp_failures_are_physical(tmp_path, fail, success):
    res = Episode(FakeRobot(STACK, fail=fail), SCENARIO, [oracle()], StepLog(tmp_path / "log.jsonl")).run_paper()
    r = res["oracle"]
    assert r.success is success and r.valid_steps == 3 and r.grasps == 3 and r.grasp_successes == 2


def test_closed_mode_stops_after_two_failed_grasps_in_a_row(tmp_path):
    robot = FakeRobot(STACK, fail=[3])
    r = Episode(robot, SCENARIO, [oracle()], StepLog(tmp_path / "log.jsonl")).run_closed(oracle())
    assert not r.success and robot.executed == [3, 3] and "2 failed grasps" in r.status


def test_an_extra_removal_is_counted(tmp_path):
    # Object 4 lies apart from the stack: removing it first is legal in closed mode but extra.
    shapes = STACK + [{"id": 4, "box": (2, 65, 15, 78), "depth": 0.8, "colour": "yellow", "category": "box"}]
    answers = iter(["<answer>[4]</answer>", "<answer>[3]</answer>", "<answer>[2]</answer>", "<answer>[1]</answer>"])

    class Scripted(Fixed):
        def reason(self, requests):
            return [next(answers)]

    c = Contestant("scripted", lambda answers: Scripted(""))
    r = Episode(FakeRobot(shapes), SCENARIO, [c], StepLog(tmp_path / "log.jsonl")).run_closed(c)
    assert r.success and r.extra_removals == 1 and r.valid_steps == 3


def test_logged_steps_are_replayed_not_asked_again(tmp_path):
    log_path = tmp_path / "log.jsonl"
    first = Episode(FakeRobot(STACK), SCENARIO, [oracle()], StepLog(log_path)).run_paper()
    lines = log_path.read_text().splitlines()
    # Keep step 0, tear step 1 in half (kill -9 mid-write), drop the rest.
    log_path.write_text(lines[0] + "\n" + lines[1][:20])
    calls = []

    class Counted:
        """The oracle, counting the requests it is asked."""

        def __init__(self, answers):
            self.inner = reasoners.make("oracle", {"answers": answers})
            self.inputs, self.reads_image_file = self.inner.inputs, False

        def reason(self, requests):
            calls.extend(requests)
            return self.inner.reason(requests)

    c = Contestant("oracle", Counted)
    again = Episode(FakeRobot(STACK), SCENARIO, [c], StepLog(log_path)).run_paper()
    assert len(calls) == 2  # steps 1 and 2 asked again, step 0 replayed
    assert again["oracle"].to_dict() | {"seconds_reason": 0} == first["oracle"].to_dict() | {"seconds_reason": 0}
    assert [json.loads(x)["step"] for x in log_path.read_text().splitlines()] == [0, 1, 2]


def test_aggregate_by_hand():
    def ep(level, ok, steps, valid, dist):
        return {"scenario": "s", "difficulty": level, "reasoner": "r",
                "result": {"success": ok, "steps": steps, "valid_steps": valid, "grasps": valid,
                           "grasp_successes": valid, "extra_removals": 0, "disturbance_mm": dist,
                           "seconds_reason": 0.5, "seconds_sim": 0.5, "status": ""}}
    rows = [ep("Easy", True, 2, 2, [1.0, 3.0]), ep("Easy", False, 1, 0, []), ep("Hard", True, 4, 4, [2.0] * 4)]
    r = aggregate(rows, "paper", "lift", 0, 3)["reasoners"]["r"]
    assert r["Easy"] == {"n": 2, "success": 0.5} and r["Medium"] == {"n": 0, "success": None}
    assert r["Average"] == {"n": 3, "success": 0.75}  # mean of the levels that have scenarios: (0.5 + 1) / 2
    assert r["step_validity"] == round(6 / 7, 4) and r["grasp_success"] == 1.0
    assert r["disturbance_mm"]["mean"] == 2.0 and r["seconds_per_step"] == round(3.0 / 7, 4)
