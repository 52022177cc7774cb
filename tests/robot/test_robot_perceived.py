"""The perception seam of the robot loop (robot.perceived) on drawn shapes: no simulator needed.

What is checked: every observation is degraded and repeatable, the
reasoner's request is made from the observation only (never from the
simulator's full view), targets and answers cross between segment ids and
object ids correctly, and a whole episode runs under a perception model.
"""

import numpy as np
import pytest

from support import STACK, stack_scenario
from unograsp import reasoners
from unograsp.robot.fake import FakeRobot
from unograsp.robot.interface import Observation
from unograsp.robot.loop import Contestant, Episode, StepLog
from unograsp.robot.perceived import (PerceivedObservation, PerceivedRobot, frame_key, object_ids, step_bench,
                                      target_segment, wrap)

SCENARIO = stack_scenario()


class Reads:
    """A reasoner that records the depth and instance map of its requests."""

    name = "reads"
    inputs = frozenset({"depth", "instance_map"})

    def __init__(self):
        self.seen = []

    def reason(self, requests):
        self.seen.extend(requests)
        return ["<answer>object 3</answer>"] * len(requests)


def test_every_observation_is_degraded_and_repeatable():
    robot = PerceivedRobot(FakeRobot(STACK), "stereo+ragged", key="stack")
    a, b = robot.observe(), robot.observe()
    ideal = FakeRobot(STACK).observe()
    assert isinstance(a, PerceivedObservation) and a.perception == "stereo+ragged"
    assert a.depth.tobytes() == b.depth.tobytes() and a.instance_map.tobytes() == b.instance_map.tobytes()
    assert (a.depth == 0).any() and not (ideal.depth == 0).any()          # the sensor invalidated pixels
    assert (a.instance_map != ideal.instance_map).any()                   # the segmenter moved boundaries
    assert a.view is not None and np.array_equal(a.view.instance_map, ideal.instance_map)  # the truth's view stays
    # Another scenario key, another draw.
    c = PerceivedRobot(FakeRobot(STACK), "stereo+ragged", key="other").observe()
    assert c.depth.tobytes() != a.depth.tobytes()
    # Ideal perception leaves the robot unwrapped.
    bare = FakeRobot(STACK)
    assert wrap(bare, "ideal", "stack") is bare


@pytest.mark.parametrize("perceived", [True, False])  # a degraded observation; a plain one whose view differs
def test_the_request_is_built_from_the_observation_only(tmp_path, perceived):
    if perceived:
        obs = PerceivedRobot(FakeRobot(STACK), "stereo+ragged", key="stack").observe()
    else:
        full = FakeRobot(STACK).observe()
        # The camera's frame differs from the simulator's view: the request must carry the frame.
        inst = full.instance_map.copy()
        inst[inst == 2] = 0
        obs = Observation(rgb=full.rgb, depth=full.depth * 1.1, instance_map=inst, intrinsics=full.intrinsics,
                          words=full.words, view=full.view)
    reader = Reads()
    req = step_bench(obs, None, tmp_path / "look", "stack").request(1, "som", reader)
    assert np.array_equal(req.instance_map, obs.instance_map)
    # Depth passes through the bench's millimetre files, as in `unograsp infer`.
    assert np.allclose(req.depth, np.rint(obs.depth * 1000) / 1000, atol=1e-6)
    assert not np.array_equal(req.instance_map, obs.view.instance_map)


def _obs(segments, inst):
    return PerceivedObservation(rgb=None, depth=None, instance_map=np.asarray(inst), intrinsics={},
                                segments=segments)


@pytest.mark.parametrize("segments,answer,expect", [
    ({1: (1,), 2: (2,)}, [2], [2]),                 # identity
    ({4: (2, 4), 1: (1,)}, [4], [4]),               # a merged segment: the object whose id it kept
    ({3: (3,), 9: (3,)}, [9, 3], [3]),              # a split part: its object (named once)
    ({3: (3,)}, [0, 7], [0, 7]),                    # the bin and an id that is no segment stay as named
    (None, [5], [5]),                               # no mapping: nothing to translate
])
def test_answers_map_back_to_object_ids(segments, answer, expect):
    assert object_ids(answer, _obs(segments, [[0]])) == expect


@pytest.mark.parametrize("segments,target,expect", [
    ({1: (1,), 2: (2,)}, 2, 2),            # its own segment
    ({4: (2, 4), 1: (1,)}, 2, 4),          # merged into 4: the user points at 4
    ({5: (1,), 6: (1,), 2: (2,)}, 1, 5),   # split and its own id lost to both parts: the larger part (5)
    ({2: (2,)}, 1, 1),                     # missed: no segment, the id itself (no mark, no request)
    ({4: (2, 1), 6: (1,)}, 1, 6),          # its own (relabelled) segment before a larger merged one of 2
])
def test_the_target_is_its_segment(segments, target, expect):
    inst = np.array([[5, 5, 5, 6, 2, 4, 4]])
    assert target_segment(_obs(segments, inst), target) == expect


@pytest.mark.parametrize("perception", ["stereo+ragged", "structured_light+realistic"])
def test_an_episode_runs_under_a_perception_model(tmp_path, perception):
    robot = PerceivedRobot(FakeRobot(STACK), perception, key="stack")
    oracle = Contestant("oracle", lambda answers: reasoners.make("oracle", {"answers": answers}))
    reader = Reads()
    seen = Contestant("reads", lambda answers: reader)
    ep = Episode(robot, SCENARIO, [oracle, seen], StepLog(tmp_path / "log.jsonl"))
    res = ep.run_paper()
    # The oracle answers from the operator's graph in object ids: still right under degraded perception.
    assert res["oracle"].success
    assert reader.seen and all((r.depth == 0).any() or perception.startswith("ideal") for r in reader.seen)


class PointsAt:
    """A reasoner that answers, at its k-th request, the segment under the k-th pixel (x, y) of its own frame."""

    name = "points"
    inputs = frozenset({"instance_map"})

    def __init__(self, points):
        self.points, self.seen = points, []

    def reason(self, requests):
        out = []
        for r in requests:
            x, y = self.points[min(len(self.seen), len(self.points) - 1)]
            self.seen.append(r)
            out.append(f"<answer>[{int(r.instance_map[y, x])}]</answer>")
        return out


def test_ids_change_between_steps_and_answers_in_each_steps_ids_are_judged_right(tmp_path):
    # The realistic segmenter numbers every frame afresh. Pixels inside 3 (the top at step 0), inside 2 (the
    # top once 3 is out) and inside the target 1 (free at the last step), away from every boundary.
    robot = PerceivedRobot(FakeRobot(STACK), "realistic", key="stack")
    reader = PointsAt([(88, 68), (45, 15), (25, 55)])
    oracle = Contestant("oracle", lambda answers: reasoners.make("oracle", {"answers": answers}))
    ep = Episode(robot, SCENARIO, [Contestant("points", lambda answers: reader), oracle],
                 StepLog(tmp_path / "log.jsonl"))
    res = ep.run_paper()
    assert res["points"].success and res["points"].valid_steps == 3
    assert res["oracle"].success  # the oracle's answers come in the step's segment ids too
    target_ids = [int(r.instance_map[55, 25]) for r in reader.seen]
    assert all(int(i) > 3 for r in reader.seen for i in np.unique(r.instance_map) if i)  # no object's id
    assert len(set(target_ids)) > 1                              # the target's id changed between steps
    assert [r.query_object for r in reader.seen] == target_ids   # each question names the target's segment
    rows = [row for row in ep.log.rows.values() if row["reasoner"] == "points"]
    assert sorted(row["predicted"] for row in rows) == [[1], [2], [3]]  # judged in object ids


@pytest.mark.parametrize("segments,inst,expect,named", [
    ({7: (2,), 9: (1, 3)}, [[7, 9, 0]], [[2, 1, 0]], {2, 1}),   # relabelled: each segment as the object it stands for
    ({1: (1,), 5: (1,)}, [[1, 5]], [[1, 1]], {1}),             # a split part joins its object
    ({1: (1,), 2: (2,)}, [[1, 2]], [[1, 2]], {1, 2}),          # identity: the frame itself
])
def test_the_executor_reads_the_frame_in_object_ids(segments, inst, expect, named):
    from unograsp.robot.perceived import in_object_ids

    obs = PerceivedObservation(rgb=None, depth=None, instance_map=np.asarray(inst), intrinsics={},
                               segments=segments, words={s: ("box", None, None) for s in segments})
    out = in_object_ids(obs)
    assert np.array_equal(out.instance_map, expect)
    assert set(out.words) == named  # the words too are the objects'


def test_each_run_seed_draws_its_own_observation_of_a_state():
    keys = [frame_key("stack", seed) for seed in (0, 1, 2)]
    assert keys[0] == "stack" and len(set(keys)) == 3  # seed 0: the scenario id alone
    frames = [PerceivedRobot(FakeRobot(STACK), "stereo+ragged", key=k).observe() for k in keys]
    assert len({f.depth.tobytes() for f in frames}) == 3
    again = PerceivedRobot(FakeRobot(STACK), "stereo+ragged", key=keys[1]).observe()
    assert again.depth.tobytes() == frames[1].depth.tobytes()  # the same seed: the same observation
