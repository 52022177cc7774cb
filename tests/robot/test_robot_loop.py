"""The step-wise loop on drawn shapes (the test fake robot): validation, both modes, failures, logs, results.

No simulator here: :class:`unograsp.robot.fake.FakeRobot` z-buffers flat
shapes, so the truth and every request are hand-checkable and the loop runs
in-process in milliseconds.
"""

import json

import pytest

from support import STACK, Fixed, stack_scenario
from unograsp import reasoners
from unograsp.robot.fake import FakeRobot
from unograsp.robot.loop import Contestant, Episode, StepLog, validate
from unograsp.robot.observe import Truth
from unograsp.robot.results import aggregate, bootstrap_average, mcnemar, wilson

# A on B on the target: 3 (green) covers 2 (blue book), which covers 1 (the red box, the target).
SCENARIO = stack_scenario()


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
    assert again["oracle"].to_dict() | {"seconds": 0} == first["oracle"].to_dict() | {"seconds": 0}
    assert [json.loads(x)["step"] for x in log_path.read_text().splitlines()] == [0, 1, 2]


def scripted(name, texts):
    """A reasoner that gives ``texts`` in turn."""
    answers = iter(texts)

    class Scripted(Fixed):
        def reason(self, requests):
            return [next(answers)]

    return Contestant(name, lambda b: Scripted(""))


# Objects 4..9 lie apart from the stack: removing them is legal in closed mode but never progress.
APART = [{"id": i, "box": (2 + 11 * (i - 4), 65, 10 + 11 * (i - 4), 78), "depth": 0.8, "colour": "yellow",
          "category": "box"} for i in range(4, 10)]


def test_closed_mode_tries_the_next_named_object_when_the_first_has_no_grasp(tmp_path):
    robot = FakeRobot(STACK, no_candidate=[3])
    c = scripted("s", ["<answer>[3, 2]</answer>", "<answer>[3]</answer>"])
    r = Episode(robot, SCENARIO, [c], StepLog(tmp_path / "log.jsonl")).run_closed(c)
    # Step 0: 3 has no grasp, so 2 is tried (and taken: out of order, 3 still hid it); step 1: 3 again, no grasp.
    assert robot.executed == [3, 2, 3]
    rows = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert rows[0]["skipped_no_candidate"] == [3] and rows[0]["outcome"]["object_id"] == 2
    assert rows[0]["out_of_order"] is True and r.out_of_order == 1


@pytest.mark.parametrize("no_candidate, steps, failure, fails_in_row", [
    # 3 (the one top) never has a grasp: each try finds none in the same bin, so they count once toward
    # "2 in a row"; every step was valid, so the spent budget is the grasp stage's failure.
    ([3], 6, "no grasp candidate", 1),
    # Nothing fails: the oracle's removals and then the target.
    ([], 3, None, 0),
])
def test_an_unchanged_no_candidate_try_counts_once_and_the_budget_names_the_grasp(tmp_path, no_candidate, steps,
                                                                                 failure, fails_in_row):
    c = oracle()
    r = Episode(FakeRobot(STACK, no_candidate=no_candidate), SCENARIO, [c],
                StepLog(tmp_path / "log.jsonl")).run_closed(c)
    assert (r.steps, r.failure, r.fails_in_row) == (steps, failure, fails_in_row)
    assert r.valid_steps == r.steps


def test_closed_mode_budget_is_the_obstructors_plus_target_plus_three(tmp_path):
    # The target needs 2 removals (3, then 2): 2 + 1 + 3 = 6 steps, however many extra objects get removed.
    c = scripted("s", [f"<answer>[{i}]</answer>" for i in range(4, 10)] + ["<answer>[3]</answer>"])
    r = Episode(FakeRobot(STACK + APART), SCENARIO, [c], StepLog(tmp_path / "log.jsonl")).run_closed(c)
    assert r.steps == 6 and r.failure == "step budget" and r.extra_removals == 6
    assert r.level == "Medium" and r.removals_needed == 2 and r.cleared == 0.0


def test_a_thrown_out_target_is_gone_and_the_episode_failed(tmp_path):
    # Executing 3 throws the target (1) out of the bin: it is no longer present, the episode is over.
    robot = FakeRobot(STACK, throws={3: [1]})
    r = Episode(robot, SCENARIO, [oracle()], StepLog(tmp_path / "log.jsonl")).run_closed(oracle())
    assert 1 not in robot.present() and r.failure == "dropped" and r.dropped == 1 and not r.success


def test_closed_mode_target_pulled_out_while_obstructed_is_out_of_order(tmp_path):
    # Closed mode, the target named at once: lifted while obstructed counts as out of order, not success.
    c = scripted("s", ["<answer>[1]</answer>"])
    r = Episode(FakeRobot(STACK), SCENARIO, [c], StepLog(tmp_path / "log.jsonl")).run_closed(c)
    assert not r.success and r.failure == "out of order" and r.out_of_order == 1 and r.cleared == 1 / 3


@pytest.mark.parametrize("k, n, lo, hi", [
    (10, 10, 0.7225, 1.0),   # all succeeded: the interval still reaches below 100 %, never above
    (0, 10, 0.0, 0.2775),    # none: never below 0
    (5, 10, 0.2366, 0.7634),  # half
    (1, 1, 0.2065, 1.0),     # one episode: wide
])
def test_wilson_interval(k, n, lo, hi):
    assert wilson(k, n) == [lo, hi]


@pytest.mark.parametrize("won, inside", [
    ([True] * 10, (1.0, 1.0)),                 # every scenario succeeded: [100, 100]
    ([True, False] * 5, (0.1, 0.9)),           # half: a wide interval inside [0, 1]
])
def test_bootstrap_average_stays_inside_0_1(won, inside):
    lo, hi = bootstrap_average(["Easy"] * len(won), won, [f"s{i}" for i in range(len(won))])
    assert 0.0 <= lo <= hi <= 1.0 and lo >= inside[0] - 1e-9 and hi <= max(inside[1], lo) + 0.2


@pytest.mark.parametrize("a, b, only_a, only_b, p", [
    ([True] * 6, [False] * 6, 6, 0, 0.0312),        # 6 discordant, all one way: 2 / 2^6
    ([True, False], [False, True], 1, 1, 1.0),      # balanced: no evidence
    ([True] * 4, [True] * 4, 0, 0, 1.0),            # no discordant scenario
])
def test_mcnemar(a, b, only_a, only_b, p):
    out = mcnemar(a, b)
    assert (out["only_first"], out["only_second"], out["p"]) == (only_a, only_b, p)


def test_aggregate_by_hand():
    def ep(level, ok, steps, valid, dist, failure=None):
        return {"scenario": "s", "difficulty": "Easy", "reasoner": "r",
                "result": {"success": ok, "steps": steps, "valid_steps": valid, "grasps": valid,
                           "grasp_successes": valid, "extra_removals": 0, "out_of_order": 0, "dropped": 0,
                           "disturbance_mm": dist, "failure": failure, "level": level, "cleared": None,
                           "seconds": {"render": 0.25, "reason": 0.5, "execute": 0.25}, "status": ""}}
    rows = [ep("Easy", True, 2, 2, [1.0, 3.0]), ep("Easy", False, 1, 0, [], "invalid reasoning"),
            ep("Hard", True, 4, 4, [2.0] * 4)]
    r = aggregate(rows, "paper", "lift", 0, 3, truth="physics")
    assert r["truth"] == "physics"
    r = r["reasoners"]["r"]
    # Levels are the episodes' own (removals under the truth), the suite's kept apart (all Easy here).
    assert r["Easy"] == {"n": 2, "success": 0.5, "ci95": wilson(1, 2)}
    assert r["Medium"] == {"n": 0, "success": None, "ci95": None}
    # Mean of the levels that have scenarios: (0.5 + 1) / 2; all three rows are one scenario "s", so every
    # bootstrap resample of the scenarios is the same rows: a zero-width interval.
    assert r["Average"] == {"n": 3, "success": 0.75, "ci95": [0.75, 0.75]}
    assert r["suite_levels"]["Easy"] == {"n": 3, "success": round(2 / 3, 4), "ci95": wilson(2, 3)}
    assert r["step_validity"] == round(6 / 7, 4) and r["grasp_success"] == 1.0
    assert r["failures"] == {"invalid reasoning": 1}
    assert r["disturbance_mm"]["mean"] == 2.0
    assert r["seconds_per_step"]["total"] == round(3.0 / 7, 4) and r["seconds_per_step"]["reason"] == round(1.5 / 7, 4)


@pytest.mark.parametrize("values, mean, ci", [
    ([0.5, 0.7, 0.6], 0.6, round(4.303 * 0.1 / 3 ** 0.5, 4)),  # t(2) = 4.303, sd 0.1
    ([0.8, 0.8], 0.8, 0.0),                                     # equal seeds: no spread
    ([0.4], 0.4, None),                                          # one seed: no interval
    ([None, 0.3, 0.5], 0.4, round(12.706 * 0.1414214 / 2 ** 0.5, 4)),  # a seed without the figure is left out
])
def test_interval_by_hand(values, mean, ci):
    from unograsp.robot.results import interval

    got = interval(values)
    assert got["mean"] == pytest.approx(mean)
    assert got["ci95"] is None if ci is None else got["ci95"] == pytest.approx(ci, abs=1e-4)


def test_gif_frames_last_what_they_say(tmp_path):
    imageio = pytest.importorskip("imageio")
    from PIL import Image

    from unograsp.robot.draw import save_animation

    frames = []
    for k in range(3):
        f = tmp_path / f"f{k}.png"
        imageio.imwrite(f, (k * 60 + 40) * __import__("numpy").ones((8, 8, 3), "uint8"))
        frames.append(f)
    assert save_animation(frames, tmp_path / "a.gif", fps=2.0)
    with Image.open(tmp_path / "a.gif") as im:
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
    assert durations == [500] * 3  # milliseconds: 2 frames a second


def test_over_seeds_table_survives_the_json_round_trip():
    # results.json stores keys sorted: the table must still put each figure under its own header.
    from unograsp.robot.results import combine_seeds, seed_rows

    def res(seed, avg, valid):
        e = {"Average": {"success": avg}, "Easy": {"success": 1.0}, "Medium": {"success": 0.5},
             "Hard": {"success": 0.25}, "step_validity": valid, "grasp_success": 0.9, "cleared": None,
             "disturbance_mm": {"mean": 3.0}}
        return {"mode": "paper", "seed": seed, "reasoners": {"r": e}}

    combined = json.loads(json.dumps(combine_seeds([res(0, 0.6, 0.8), res(1, 0.8, 0.8)]), sort_keys=True))
    head, rows = seed_rows(combined)
    cell = dict(zip(head, rows[0]))
    # The t interval of two seeds is 70 ± 127: a success never leaves [0, 100], so it is clipped.
    assert cell["Average"] == "70.0 [0.0, 100.0]"
    assert combined["reasoners"]["r"]["Average"]["ci95"] == round(12.706 * 0.1414214 / 2 ** 0.5, 4)
    assert cell["Medium"] == "50.0 [50.0, 50.0]" and cell["Hard"] == "25.0 [25.0, 25.0]" and cell["cleared"] == "-"
    assert cell["step_validity"] == "80.0 [80.0, 80.0]" and cell["disturbance_mean_mm"] == "3.0 [3.0, 3.0]"


@pytest.mark.parametrize("names, opts, expect", [
    (["oracle", "geometric"], {"images": False}, False),  # neither reads RGB nor opens an image file
    (["oracle", "geometric"], {"images": True}, True),  # step images are drawn on the RGB frame
    (["oracle"], {"images": False, "animate": True}, True),  # the GIF is made of the step images
    (["oracle"], {"images": False, "record": "/tmp/rec"}, True),  # a recording keeps the RGB
    (["oracle", "learned"], {"images": False}, False),  # learned reads depth, instances and names only
    (["oracle", "openai"], {"images": False}, True),  # a model reasoner sends its image file
])
def test_the_simulator_skips_the_rgb_frame_only_when_nothing_reads_it(names, opts, expect):
    from unograsp.reasoners.spec import ReasonerSpec
    from unograsp.robot.options import RunOptions
    from unograsp.robot.runner import needs_rgb

    assert needs_rgb(RunOptions(**opts, specs=[ReasonerSpec(n) for n in names])) is expect
