"""The seam for a real robot: in-memory steps, operators (simulated and a scripted human), replay, the registry.

No simulator: the drawn-shape robot (:class:`unograsp.robot.fake.FakeRobot`)
stands in for the bin, is recorded into an episode folder and played back by
the ``replay`` robot; the ``unograsp robot run`` commands here use the replay
robot or an entry-point adapter, so nothing renders.
"""

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from unograsp import reasoners
from unograsp.errors import UsageError
from unograsp.robot.fake import FakeRobot
from unograsp.robot.loop import Contestant, Episode, Scenario, StepLog
from unograsp.robot.observe import current_graph, view_of
from unograsp.robot.operators import HumanOperator, SimOperator
from unograsp.robot.replay import Recorder, ReplayGap, ReplayRobot
from unograsp.robot.step import StepBench

# 3 (green) covers 2 (blue book), which covers the target 1 (red box); 4 lies apart.
STACK = [
    {"id": 1, "box": (20, 20, 70, 60), "depth": 0.9, "colour": "red", "category": "box"},
    {"id": 2, "box": (35, 10, 85, 50), "depth": 0.8, "colour": "blue", "category": "book"},
    {"id": 3, "box": (60, 30, 95, 75), "depth": 0.7, "colour": "green", "category": "box"},
    {"id": 4, "box": (2, 65, 15, 78), "depth": 0.8, "colour": "yellow", "category": "box"},
]
SCENARIO = Scenario("stack", "stack", 1, "grasp the red box", "Medium", 2, 2, 4)


def oracle():
    return Contestant("oracle", lambda answers: reasoners.make("oracle", {"answers": answers}))


def geometric():
    return Contestant("geometric", lambda answers: reasoners.make("geometric"))


def scripted(*answers):
    """A reasoner that names the given ids, one answer per request, in turn."""
    left = list(answers)

    class Scripted:
        inputs, reads_image_file = frozenset(), False

        def reason(self, requests):
            return [f"<answer>[{left.pop(0)}]</answer>" for _ in requests]

    return Contestant("scripted", lambda answers: Scripted())


def _rows(path: Path) -> list[dict]:
    """The log's lines without their timings (at any depth: episode results carry them too)."""
    timing = ("seconds_reason", "seconds_sim", "seconds_observe", "seconds")

    def strip(o):
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if k not in timing}
        return [strip(v) for v in o] if isinstance(o, list) else o

    return [strip(json.loads(x)) for x in path.read_text().splitlines()]


# ------------------------------------------------------------------ the step in memory equals the builder's folder

def _builder_folder(view, graph, folder: Path, scenario_id: str, seed: int):
    """What robot steps wrote before: a one-image bench made by process_view + assemble, every name given a query."""
    from unograsp.builder.build import BuildConfig, assemble, process_view
    from unograsp.query import ViewQueries
    from unograsp.scene import View

    cfg = BuildConfig(scenes="", out=str(folder), seed=seed, split=(0.0, 0.0, 1.0), keep_cycles=True, min_visible=0.0)
    view = View(scene_id=scenario_id, view_id=0, instance_map=view.instance_map, rgb=view.rgb, depth=view.depth,
                intrinsics=view.intrinsics, objects=view.objects)
    res = process_view(view, cfg, graph=graph)
    have = {q.target for q in res.queries}
    vq = ViewQueries(res.graph.obstructed_by_map())
    res.queries += [vq.query(t) for t in sorted(res.names) if t not in have]
    res.queries.sort(key=lambda q: q.target)
    folder.mkdir(parents=True)
    assemble([res], cfg, folder)


@pytest.mark.parametrize("setting", ["som", "nlp"])
def test_step_request_and_oracle_equal_the_builder_folder(tmp_path, setting):
    from unograsp.infer import build_request
    from unograsp.unobench import UnoBench

    view = view_of(FakeRobot(STACK).observe())
    graph, _ = current_graph(view)
    _builder_folder(view, graph, tmp_path / "bench", "stack", seed=3)
    bench = UnoBench(tmp_path / "bench")
    step = StepBench(view, graph, tmp_path / "step", "stack", seed=3)
    inputs = frozenset({"rgb", "depth", "instance_map", "intrinsics", "names"})

    class Sees:  # asks for everything a request can carry, and opens no image file
        reads_image_file = False

    Sees.inputs = inputs
    from_file = reasoners.make("oracle", bench=str(tmp_path / "bench"), split="test")
    in_memory = reasoners.make("oracle", {"answers": step})
    for rec in bench.records("test", setting):
        target = int(rec["query_object"])
        a = build_request(bench, rec, setting, inputs)
        b = step.request(target, setting, Sees())  # no reasoner here opens an image file: none is written
        assert not (tmp_path / "step").exists()
        for key in ("image_id", "question", "target_text", "system_prompt", "query_object", "names"):
            assert getattr(a, key) == getattr(b, key), key
        for key in ("rgb", "depth", "instance_map"):
            x, y = getattr(a, key), getattr(b, key)
            assert x.dtype == y.dtype and np.array_equal(x, y), key
        assert a.intrinsics == b.intrinsics
        assert from_file.reason([a]) == in_memory.reason([b])
    # A reasoner that opens its image gets the builder's bytes at the builder's relative path.
    rec = bench.records("test", setting)[0]
    path = step.write_image(step.record(int(rec["query_object"]), setting))
    assert path.read_bytes() == (tmp_path / "bench" / rec["image"][0]).read_bytes()


# ------------------------------------------------------------------ a scripted human at the terminal

class Person(io.StringIO):
    """Answers the operator's questions from a script, and does by hand what it is told to (a bin without software)."""

    def __init__(self, answers, bin_=None):
        super().__init__()
        self.answers, self.bin, self.asked = list(answers), bin_, []
        self.out = io.StringIO()

    def readline(self):
        question = self.out.getvalue().rsplit("\n", 1)[-1]
        self.asked.append(question)
        if self.bin is not None:
            if question.startswith("Put the bin back"):
                self.bin.restore(self.bin.saved)
            elif question.startswith("Take object"):
                self.bin.remove(int(question.split()[2]))
        return (self.answers.pop(0) + "\n") if self.answers else ""


class HandBin:
    """A real bin seen through the fake's camera: the robot has no software resets, the person's hands do them."""

    def __init__(self):
        self.fake = FakeRobot(STACK)
        self.saved = self.fake.save()

    def observe(self):
        self.saved = self.fake.save()  # what the person sees before a try is what they put back
        return self.fake.observe()

    def execute(self, object_id, observation):
        return self.fake.execute(object_id, observation)

    def restore(self, state):
        self.fake.restore(state)

    def remove(self, object_id):
        self.fake.remove(object_id)


@pytest.mark.parametrize("robot, answers, says, valid", [
    # The bin resets itself (a simulator or a replay): the person gives what lies on the target and which of
    # it can go now, and judges; three steps: 2 and 3 on it (3 first), then 2, then free (the target named:
    # valid without asking), every prediction judged valid.
    ("software", ["2 3", "3", "y", "2", "2", "y", ""], "put its bin back itself", 3),
    # A bin without software resets: the person also puts it back and takes the right object out by hand.
    ("hands", ["2 3", "3", "y", "", "", "2", "2", "y", "", "", "", ""], "Put the bin back", 3),
    # The person judges the first prediction invalid: the oracle is out at step 0.
    ("software", ["2 3", "3", "n"], None, 0),
])
def test_a_scripted_human_operator_runs_paper_mode(tmp_path, robot, answers, says, valid):
    bin_ = FakeRobot(STACK) if robot == "software" else HandBin()
    person = Person(answers, bin_ if robot == "hands" else None)
    op = HumanOperator(bin_, stdin=person, stdout=person.out)
    # The oracle has no graph to read with a person's truth; a scripted reasoner names 3, 2, then the target.
    res = Episode(bin_, SCENARIO, [scripted(3, 2, 1)], StepLog(tmp_path / "log.jsonl"), operator=op).run_paper()
    r = res["scripted"]
    assert r.valid_steps == valid and r.success is (valid == 3)
    assert not person.answers, f"questions left unasked: {person.answers}"
    assert says is None or says in person.out.getvalue()
    if valid == 0:
        assert "judged invalid by the operator" in r.status
    rows = _rows(tmp_path / "log.jsonl")
    assert [row["truth"]["tops"] for row in rows] == [[3], [2], [1]][:len(rows)]  # free: the target itself


def test_the_person_is_not_asked_about_mechanical_faults_and_input_ending_is_one_usage_error(tmp_path):
    op = HumanOperator(FakeRobot(STACK), stdin=io.StringIO(""), stdout=io.StringIO())
    # Nothing named, the bin, an object not in the bin: judged without asking (the input is empty).
    for ids, says in (([], "no object named"), ([0], "names the bin"), ([9], "not in the bin")):
        assert says in op.judge(ids, None, [1, 2, 3, 4], 1)
    with pytest.raises(UsageError, match="input ended"):
        op.judge([3], None, [1, 2, 3, 4], 1)


@pytest.mark.parametrize("typed, tops, on, asked", [
    (["2 3", "3"], (3,), (2, 3), 2),              # two on the target, one of them can go now
    (["3, 2", "3 2"], (2, 3), (2, 3), 2),         # commas or spaces between ids
    ([""], (1,), (), 1),                          # an empty line: the target is free, no second question
    (["9", "1", "x", "2 3", "4", "", "3"], (3,), (2, 3), 7),  # not in the bin, the target, not a number, then
                                                  # not among those on it, and none at all: asked again each time
])
def test_the_person_names_what_lies_on_the_target_and_what_can_go(tmp_path, typed, tops, on, asked):
    robot = FakeRobot(STACK)
    out = io.StringIO()
    op = HumanOperator(robot, stdin=io.StringIO("".join(t + "\n" for t in typed)), stdout=out,
                       pictures=tmp_path / "pictures")
    obs = robot.observe()
    tr, graph = op.look(obs, view_of(obs), target=1)
    assert tr.tops == tops and tr.ancestors == on and tr.free is (not on) and graph is None
    text = out.getvalue()
    assert text.count("lie on or over the target") + text.count("can be removed now") == asked
    # The labelled picture of the state was written before the questions and its path printed.
    picture = tmp_path / "pictures" / "state_001.png"
    assert picture.is_file() and text.index(str(picture)) < text.index("lie on or over")


# ------------------------------------------------------------------ record, then replay with no simulator

def _record(tmp_path: Path, mode: str) -> tuple[Path, Path]:
    folder, log = tmp_path / "episode", tmp_path / f"sim_{mode}.jsonl"
    cs = [oracle(), geometric()]
    if mode == "paper":
        rec = Recorder(FakeRobot(STACK), folder, {"scenario": "stack"})
        Episode(rec, SCENARIO, cs, StepLog(log)).run_paper()
        rec.write()
    else:
        for c in cs:  # one episode per reasoner, each added to the same folder
            rec = Recorder(FakeRobot(STACK), folder, {"scenario": "stack"})
            Episode(rec, SCENARIO, [c], StepLog(log)).run_closed(c)
            rec.write()
    return folder, log


@pytest.mark.parametrize("mode", ["paper", "closed"])
def test_replaying_a_recorded_episode_gives_the_recorded_steps(tmp_path, mode):
    folder, log = _record(tmp_path, mode)
    replay_log = tmp_path / "replay.jsonl"
    cs = [oracle(), geometric()]
    if mode == "paper":
        Episode(ReplayRobot(folder), SCENARIO, cs, StepLog(replay_log)).run_paper()
    else:
        for c in cs:
            Episode(ReplayRobot(folder), SCENARIO, [c], StepLog(replay_log)).run_closed(c)
    assert _rows(replay_log) == _rows(log)


def test_replay_says_what_it_cannot_play(tmp_path):
    folder, _ = _record(tmp_path, "paper")
    robot = ReplayRobot(folder)
    obs = robot.observe()
    out = robot.execute(4, obs)  # never executed while recording: a failure that says so, the bin unchanged
    assert not out.success and "no recorded execution" in out.reason and robot.present() == [1, 2, 3, 4]
    robot.remove(4)  # the recording never took object 4 out
    with pytest.raises(ReplayGap, match=r"no state after \['remove 4'\]"):
        robot.observe()


def _break_depth_path(folder):
    meta = json.loads((folder / "scene.json").read_text())
    meta["views"][0]["meta"]["depth_m"] = "../elsewhere.npy"
    (folder / "scene.json").write_text(json.dumps(meta))


def _break_format(folder):
    meta = json.loads((folder / "scene.json").read_text())
    meta["meta"].pop("episode")
    (folder / "scene.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("damage, says", [
    (_break_depth_path, "is not a file name in the folder"),   # a path that leaves the folder
    (_break_format, "not a recorded episode"),                  # a plain scene folder
    (lambda f: (f / "executions.jsonl").write_text("{oops\n"), "not an execution"),  # a broken line
    (lambda f: (f / "DONE").unlink(), "no DONE marker"),        # cut short while being written
])
def test_a_damaged_recording_is_one_usage_error(tmp_path, damage, says):
    folder, _ = _record(tmp_path, "paper")
    damage(folder)
    with pytest.raises(UsageError) as err:
        ReplayRobot(folder)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_the_sim_operator_needs_amodal_masks(tmp_path):
    folder, _ = _record(tmp_path, "paper")
    robot = ReplayRobot(folder)
    for v in robot.states.values():  # as a real recording would be: no amodal masks
        for o in v.objects.values():
            o.bbox = o.amodal_crop = o.depth_crop = None
    with pytest.raises(UsageError, match="no amodal masks"):
        Episode(robot, SCENARIO, [oracle()], StepLog(tmp_path / "log.jsonl"), operator=SimOperator(robot)).run_paper()


# ------------------------------------------------------------------ the command line (replay and adapters)

def _cli(*argv, stdin="", env=None):
    return subprocess.run([sys.executable, "-m", "unograsp.cli", *argv], capture_output=True, text=True,
                          input=stdin, timeout=300, env=env)


def _suite(tmp_path: Path, root: Path) -> Path:
    suite = {"format": "unograsp-robot-suite/1", "seed": 0, "scenes": str(root), "counts": {},
             "scenarios": [{**SCENARIO.__dict__, "id": "stack", "scene": "episode"}]}
    path = tmp_path / "suite.json"
    path.write_text(json.dumps(suite))
    return path


def test_robot_run_replays_with_a_human_at_the_terminal(tmp_path):
    folder, _ = _record(tmp_path, "paper")
    suite = _suite(tmp_path, folder.parent)
    proc = _cli("robot", "run", "--suite", str(suite), "--robot", "replay", "--operator", "human",
                "--reasoner", "geometric", "--out", str(tmp_path / "out"), "--no-images",
                stdin="2 3\n3\ny\n2\n2\ny\n\n")
    assert proc.returncode == 0, proc.stderr
    assert "lie on or over the target" in proc.stderr and "a valid next removal" in proc.stderr
    assert list((tmp_path / "out" / "operator" / "stack").glob("state_*.png"))  # the pictures shown first
    res = json.loads((tmp_path / "out" / "results.json").read_text())["reasoners"]["geometric"]
    assert res["Average"]["success"] == 1.0 and res["step_validity"] == 1.0


def test_a_replay_run_loads_no_simulator(tmp_path):
    folder, _ = _record(tmp_path, "closed")
    suite = _suite(tmp_path, folder.parent)
    code = ("import sys; from unograsp.cli import main; "
            f"rc = main(['robot', 'run', '--suite', {str(suite)!r}, '--robot', 'replay', '--mode', 'closed', "
            f"'--reasoner', 'geometric', '--out', {str(tmp_path / 'out')!r}, '--quiet']); "
            "print(rc, sorted(m for m in ('mujoco', 'torch') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.stdout.split("\n")[-2] == "0 []", proc.stdout + proc.stderr
    assert list((tmp_path / "out" / "images" / "stack").glob("*.png"))  # the step pictures come from the recording


ADAPTER = '''
from unograsp.robot.fake import FakeRobot

def make_robot(ctx):
    shapes = [{"id": 1, "box": (20, 20, 70, 60), "depth": 0.9, "colour": "red", "category": "box"},
              {"id": 2, "box": (35, 10, 85, 50), "depth": 0.8, "colour": "blue", "category": "book"}]
    return FakeRobot(shapes)
'''


@pytest.fixture
def adapter_env(tmp_path):
    """An installed adapter: a module and a dist-info whose entry point names it in group unograsp.robots."""
    site = tmp_path / "site"
    (site / "toy_arm-0.1.dist-info").mkdir(parents=True)
    (site / "toy_arm.py").write_text(ADAPTER)
    (site / "toy_arm-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-arm\nVersion: 0.1\n")
    (site / "toy_arm-0.1.dist-info" / "entry_points.txt").write_text(
        "[unograsp.robots]\ntoy = toy_arm:make_robot\nbroken = toy_arm:no_such_factory\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}


def test_an_entry_point_adapter_runs_the_loop(tmp_path, adapter_env):
    suite = _suite(tmp_path, tmp_path / "bins")  # an adapter's bins need no folder
    proc = _cli("robot", "run", "--suite", str(suite), "--robot", "toy", "--reasoner", "oracle",
                "--out", str(tmp_path / "out"), "--no-images", "--quiet", env=adapter_env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "out" / "results.json").read_text())["reasoners"]["oracle"]["Average"]["success"]


@pytest.mark.parametrize("argv, says", [
    (["--robot", "nobody"], "unknown robot 'nobody'; choose one of broken, replay, sim, toy"),  # unknown robot
    (["--robot", "broken"], "does not load"),                                # an adapter that does not import
    (["--operator", "nobody"], "unknown operator 'nobody'; choose one of sim, human"),  # unknown operator
    (["--operator", "human", "--workers", "2"], "one person answers at one terminal"),  # a person per worker
    (["--operator", "human"], "the oracle reads the operator's graph"),      # a person gives the oracle no graph
    (["--reasoner", "geometric", "--model", "m"], "model does not apply to the geometric reasoner"),  # a bad setting
])
def test_bad_robot_input_is_one_line_and_exit_2(tmp_path, adapter_env, argv, says):
    folder, _ = _record(tmp_path, "paper")
    suite = _suite(tmp_path, folder.parent)
    if "--robot" not in argv:
        argv = ["--robot", "replay", *argv]
    if "--reasoner" not in argv:
        argv = [*argv, "--reasoner", "oracle"]
    proc = _cli("robot", "run", "--suite", str(suite), "--out", str(tmp_path / "out"), *argv, env=adapter_env)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and says in proc.stderr, proc.stderr


# ------------------------------------------------------------------ the reasoner spec

@pytest.mark.parametrize("flags, name, given", [
    ({}, "geometric", {}),                                                    # nothing given: the defaults
    ({"style": "ratio_point"}, "oracle", {"style": "ratio_point"}),           # a flag that applies
    ({"set": ["cache-size=3"]}, "geometric", {"cache_size": 3}),              # --set, dashes to underscores
    ({"set": ["style=null"]}, "oracle", {}),                                  # null: left to the default
])
def test_a_reasoner_spec_is_typed_and_builds_what_make_builds(flags, name, given):
    import argparse

    from unograsp.commands import _reasoner_flags

    p = argparse.ArgumentParser()
    _reasoner_flags.add_arguments(p)
    args = p.parse_args([])
    for k, v in flags.items():
        setattr(args, k, v)
    rs = _reasoner_flags.from_args(args, name)
    assert dict(rs.given) == given
    settings = rs.settings({"answers": None, "bench": "", "split": "test"})
    assert type(settings) is rs.settings_type and all(getattr(settings, k) == v for k, v in given.items())
    context = {"answers": StepBench(view_of(FakeRobot(STACK).observe()), None, Path("."), "s")}
    built = rs.build(context)
    assert built.config == rs.settings(context)  # the typed settings are the ones the reasoner runs with
    assert built.settings() == reasoners.make(name, context, **given).settings()


# ------------------------------------------------------------------ a simulator's run, recorded and replayed

def test_a_recorded_simulator_run_replays_to_the_same_steps(tmp_path):
    from support import gl_problem, robot_scenes

    problem = gl_problem()
    if problem is not None:
        pytest.skip(f"needs MuJoCo and a headless GL ({problem})")
    scenes = robot_scenes(tmp_path, n=8, objects="12-18")
    suite = tmp_path / "suite.json"
    assert _cli("robot", "scenarios", "--scenes", str(scenes), "--out", str(suite), "--n", "3").returncode == 0
    # Closed mode: each reasoner's own trajectory is recorded, and replayed state by state.
    argv = ["--reasoner", "oracle", "--reasoner", "geometric", "--mode", "closed", "--quiet", "--no-images"]
    sim = _cli("robot", "run", "--suite", str(suite), "--out", str(tmp_path / "sim"),
               "--record", str(tmp_path / "rec"), *argv)
    assert sim.returncode == 0, sim.stderr
    replay = _cli("robot", "run", "--suite", str(tmp_path / "rec" / "suite.json"), "--robot", "replay",
                  "--out", str(tmp_path / "replay"), *argv)
    assert replay.returncode == 0, replay.stderr
    logs = sorted((tmp_path / "sim" / "steps").glob("*.jsonl"))
    assert logs
    for log in logs:
        assert _rows(tmp_path / "replay" / "steps" / log.name) == _rows(log), log.name


# ------------------------------------------------------------------ the physics truth through the operator

class PhysicsFake(FakeRobot):
    """The drawn stack with a physics of its own: 2 rests on the target 1; 3 only hides 2 (presses nothing)."""

    def physics_obstructions(self, target=None):
        here = set(self.present())
        return {b: ({2: {"rests": 0.5}} if b == 1 and 2 in here else {}) for b in sorted(here)}


def test_the_physics_truth_validates_and_a_recording_replays_it(tmp_path):
    folder, log, replay_log = tmp_path / "episode", tmp_path / "sim.jsonl", tmp_path / "replay.jsonl"
    rec = Recorder(PhysicsFake(STACK), folder, {"scenario": "stack"})
    Episode(rec, SCENARIO, [geometric()], StepLog(log), truth="physics").run_paper()
    rec.write()
    first = _rows(log)[0]
    # Both truths logged; the physics one (2 holds the target down) validates, so the image's top 3 is invalid.
    assert first["truths"]["image"]["tops"] == [3] and first["truths"]["physics"]["tops"] == [2]
    assert first["truth_used"] == "physics" and first["predicted"] == [3] and not first["valid"]
    # The recording keeps each state's physics truth: the replay robot gives it back, step for step.
    Episode(ReplayRobot(folder), SCENARIO, [geometric()], StepLog(replay_log), truth="physics").run_paper()
    assert _rows(replay_log) == _rows(log)


@pytest.mark.parametrize("make", [
    lambda tmp: (FakeRobot(STACK), None),                                   # a robot with no physics at all
    lambda tmp: (ReplayRobot(_record(tmp, "paper")[0]), None),              # a recording made without physics
    lambda tmp: (PhysicsFake(STACK), HumanOperator(PhysicsFake(STACK), stdin=io.StringIO(""),
                                                   stdout=io.StringIO())),  # a person gives no physics truth
])
def test_truth_physics_without_a_physics_truth_is_one_usage_error(tmp_path, make):
    robot, op = make(tmp_path)
    with pytest.raises(UsageError) as err:
        Episode(robot, SCENARIO, [oracle()], StepLog(tmp_path / "log.jsonl"), operator=op, truth="physics")
    assert "gives no physics truth" in str(err.value) and "\n" not in str(err.value)


def test_a_bin_put_back_by_hand_shares_no_execution(tmp_path):
    # Two reasoners name the same object from the same state: a simulator shares the execution, a bin put
    # back by hand makes both for real (and asks the person to put it back between them, not before the first).
    counts = {}
    for kind in ("software", "hands"):
        robot = FakeRobot(STACK) if kind == "software" else HandBin()
        inner = robot if kind == "software" else robot.fake
        made = []
        real = inner.execute
        inner.execute = lambda oid, obs, key=(), _real=real: made.append(oid) or _real(oid, obs)
        out = io.StringIO()
        op = HumanOperator(robot, stdin=io.StringIO("2 3\n3\ny\ny\n\n\n\n" * 3), stdout=out)
        cs = [scripted(3), Contestant("again", scripted(3).make)]
        Episode(robot, SCENARIO, cs, StepLog(tmp_path / f"{kind}.jsonl"), operator=op).run_paper()
        counts[kind] = (made, out.getvalue().count("Put the bin back"))
    assert counts["software"] == ([3], 0)
    assert counts["hands"][0] == [3, 3] and counts["hands"][1] == 2  # between the two tries, and after the step


def test_every_look_of_a_bin_put_back_by_hand_writes_its_own_image_file(tmp_path):
    # Looks of a bin put back by hand are not cached: each step's image file must be that step's, not a
    # file left by an earlier look (the bin loses an object per step, so the three images differ).
    import hashlib

    seen, left = [], [3, 2, 1]

    class ReadsFile:
        inputs, reads_image_file = frozenset(), True

        def reason(self, requests):
            seen.append((requests[0].image_path, hashlib.sha256(Path(requests[0].image_path).read_bytes()).digest()))
            return [f"<answer>[{left.pop(0)}]</answer>"]

    bin_ = HandBin()
    person = Person(["2 3", "3", "y", "", "", "2", "2", "y", "", "", "", ""], bin_)
    op = HumanOperator(bin_, stdin=person, stdout=person.out)
    res = Episode(bin_, SCENARIO, [Contestant("reads", lambda a: ReadsFile())], StepLog(tmp_path / "log.jsonl"),
                  operator=op).run_paper()
    assert res["reads"].success and len(seen) == 3
    assert len({p for p, _ in seen}) == 3 and len({h for _, h in seen}) == 3


@pytest.mark.parametrize("asked, says", [
    ({"executor": "lift", "mode": "paper", "truth": "extraction"}, None),  # the recorded run: replays
    ({"executor": "grasp"}, "recorded with --executor lift; this run asks --executor grasp"),  # another executor
    ({"mode": "closed"}, "recorded with --mode paper"),                     # another mode
    ({"truth": "image"}, "recorded with --truth extraction"),               # another truth
    ({"min_overlap": 0.05}, "recorded with --min-overlap 0.01"),            # other truth options
    ({"arm": "ur5e"}, None),  # a key the recording did not keep is not checked
])
def test_replay_refuses_a_run_that_differs_from_the_recording(tmp_path, asked, says):
    folder = tmp_path / "episode"
    rec = Recorder(FakeRobot(STACK), folder, {"scenario": "stack", "executor": "lift", "mode": "paper",
                                              "truth": "extraction", "min_overlap": 0.01})
    c = Contestant("oracle", lambda answers: reasoners.make("oracle", {"answers": answers}))
    Episode(rec, SCENARIO, [c], StepLog(tmp_path / "log.jsonl")).run_paper()
    rec.write()
    robot = ReplayRobot(folder)
    if says is None:
        robot.check_run(asked)
        return
    with pytest.raises(UsageError) as err:
        robot.check_run(asked)
    assert says in str(err.value) and "\n" not in str(err.value)
