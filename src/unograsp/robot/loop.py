"""The step-wise protocol (spec §7): observe, reason, validate, execute, reset or not.

``paper`` mode is the paper's: at each step every reasoner still in sees the
same state; a prediction that is not a top-level obstructor of the target
(or names the bin, or nothing) puts that reasoner out; a valid one is
executed from the saved state (restored before *every* execution, the
solver's warm start included) and the bin is put back; then the operator
removes the correct obstructor. ``closed`` mode has no reset: each
reasoner's own removals make its next state, and an episode ends when the
target is lifted, when the steps its obstructors need (plus 3 for failed
tries) are spent, or after 2 failed grasps in a row.

``defer_below`` P (``robot run --defer-below``): a reasoner whose answer
confidence (a :class:`~unograsp.reasoners.confidence.ScoredOutput`'s) is
below P defers the step instead of acting, and the operator answers it.
A deferral is neither a valid nor an invalid step: it costs a person's
time, not the scene. In paper mode the deferring reasoner stays in; when
the target is obstructed nothing is executed for it (the operator's
removal of the correct obstructor follows, as after every step), and when
the target is free the operator names the target, which is executed and
decides the episode as the reasoner's own grasp would. In closed mode the
operator names the correct next removal (the first free obstructor, or the
target when it is free), which is executed in the reasoner's episode. A
reasoner that gives no confidence (None) never defers; P = 0 never defers.

Both truths (image and physics) are logged at every step; ``truth`` picks
the one that validates. Executions are keyed by what they are (scenario,
episode kind, the executions that made the state, step, object), never by
who asked: an execution that another reasoner already made from the same
state is shared, not repeated, and seeds never depend on a counter (a bin
put back by hand shares nothing: every try there is real).

Each step's request is made in memory by the builder's functions
(:mod:`unograsp.robot.step`), once per observed state and shared like the
observation; the operator (:mod:`unograsp.robot.operators`) supplies the
truths (the physics one only from a robot that knows its physics), judges
each prediction and resets the bin.

Every step is appended to the scenario's JSONL log (flushed and fsynced).
A rerun replays a logged step with the logged reasoner output instead of
asking again; the rest (physics included) is deterministic and the world
after a replayed step is the world after the step, so a killed run resumes
to the same results.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from unograsp.errors import UsageError
from unograsp.robot.interface import Outcome
from unograsp.robot.observe import predicted_ids, removal_level, truth_dict, view_of
from unograsp.robot.perceived import object_ids, step_bench
# validate: the protocol's rule, kept importable from here (the operators' home avoids an import cycle).
from unograsp.robot.operators import Bin, SimOperator, resets_itself, validate  # noqa: F401
from unograsp.robot.options import RunOptions
from unograsp.robot.step import StepAnswers, StepBench
from unograsp.robot.truths import TRUTHS

TRUTH_NAMES = tuple(TRUTHS)  # every step row logs each (None: the robot and operator cannot give it)

FAILS_IN_A_ROW = 2  # VGN/GIGA's clutter-removal rule
EXTRA_STEPS = 3  # closed mode's budget beyond the removals the target needs (failed tries)
TIMES = ("build", "render", "truth", "reason", "execute", "reset", "settle")
# Why an episode failed, by stage (results.json's "failures").
FAILURE_OF_STAGE = {"no_candidate": "no grasp candidate", "slipped": "grasp slipped", "pinned": "pinned",
                    "unplannable": "arm cannot execute"}


@dataclass
class Scenario:
    """One (scene, target, prompt) of a suite."""

    id: str
    scene: str
    target: int
    prompt: str
    difficulty: str
    k_min: int
    k_max: int
    num_objects: int

    @classmethod
    def from_dict(cls, d: dict) -> "Scenario":
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


@dataclass
class Contestant:
    """A reasoner in a run; ``make(answers)`` builds it once.

    ``answers`` (:class:`~unograsp.robot.step.StepAnswers`) is the current
    step's ground truth, for the oracle alone (``reasoners.make`` hands it
    only to a reasoner that takes ``answers``).
    """

    name: str
    make: Callable[[StepAnswers], Any]
    answers: StepAnswers = field(default_factory=StepAnswers)
    _built: Any = None

    def answer(self, step: StepBench, target: int, setting: str) -> tuple[str, float | None]:
        """The reasoner's text for ``target`` at ``step`` and its answer confidence (None when it gives none)."""
        from unograsp.reasoners.failures import FailedOutput

        if self._built is None:
            self._built = self.make(self.answers)
        reasoner = self._built
        req = step.request(target, setting, reasoner)
        if req is None:
            return "", None
        self.answers.step = step
        try:
            out = reasoner.reason([req])[0]
        except Exception as exc:  # noqa: BLE001 - a reasoner that breaks is an invalid step, not a crash
            return f"[reasoner error: {type(exc).__name__}: {exc}]", None
        finally:
            self.answers.step = None
        if isinstance(out, FailedOutput):
            return "", None
        conf = getattr(out, "confidence", None)  # a ScoredOutput's; any other text has none
        return str(out), None if conf is None else float(conf)

    def close(self) -> None:
        if self._built is not None and hasattr(self._built, "close"):
            self._built.close()


class StepLog:
    """One scenario's steps in a :class:`unograsp.runs.JsonlLog` (its rules for a torn or damaged line)."""

    def __init__(self, path: Path):
        from unograsp.runs import JsonlLog

        self.path = path
        self.rows: dict[tuple, dict] = {}
        self.done: dict[str, dict] = {}
        self._log = JsonlLog(path, accept=_step_row, sort_keys=True)
        for row in self._log.records:
            self._keep(row)
        if self._log.damaged:  # without the damaged lines: their steps run again
            self._log.rewrite(self._log.records)

    def _keep(self, row: dict) -> None:
        if "episode_done" in row:
            self.done[row["episode_done"]] = row
        else:
            self.rows[(row["episode"], row["step"], row["reasoner"])] = row

    def append(self, row: dict) -> None:
        self._log.append(row)
        self._keep(row)

    def close(self) -> None:
        self._log.close()


def _step_row(row: dict) -> dict | None:
    """A logged line as a step or an episode's end, or None (damaged)."""
    if "episode_done" in row:
        return row if isinstance(row["episode_done"], str) and isinstance(row.get("result"), dict) else None
    ok = (isinstance(row.get("episode"), str) and isinstance(row.get("step"), int)
          and isinstance(row.get("reasoner"), str) and isinstance(row.get("output"), str))
    return row if ok else None


@dataclass
class EpisodeResult:
    success: bool = False
    status: str = "running"
    failure: str | None = None  # the stage that failed the episode (FAILURE_OF_STAGE, "invalid reasoning", ...)
    level: str | None = None  # by the removals the target needed at the start, under the validating truth
    removals_needed: int = 0
    steps: int = 0
    valid_steps: int = 0
    deferrals: int = 0  # steps the reasoner deferred to the operator (--defer-below)
    confident_steps: int = 0  # steps whose answer came with a confidence
    grasps: int = 0
    grasp_successes: int = 0
    fails_in_row: int = 0
    extra_removals: int = 0
    out_of_order: int = 0
    dropped: int = 0
    cleared: float | None = None  # closed mode: share of the target and its first obstructors taken out
    declutter_rate: float | None = None  # closed mode: objects removed / objects present at the start (VGN's)
    disturbance_mm: list = field(default_factory=list)
    # Wall seconds by stage (TIMES), and the truths' CPU seconds in this process (truth_cpu: their cost apart).
    seconds: dict = field(default_factory=lambda: dict.fromkeys((*TIMES, "truth_cpu"), 0.0))
    planning: list = field(default_factory=list)  # each step's reasoning seconds (its planning time)

    def fail(self, failure: str, status: str) -> None:
        self.success, self.failure, self.status = False, failure, status

    def to_dict(self) -> dict:
        return {"success": self.success, "status": self.status, "failure": self.failure, "level": self.level,
                "removals_needed": self.removals_needed, "steps": self.steps,
                "valid_steps": self.valid_steps, "deferrals": self.deferrals,
                "confident_steps": self.confident_steps, "grasps": self.grasps, "grasp_successes": self.grasp_successes,
                "extra_removals": self.extra_removals, "out_of_order": self.out_of_order, "dropped": self.dropped,
                "cleared": None if self.cleared is None else round(self.cleared, 4),
                "declutter_rate": None if self.declutter_rate is None else round(self.declutter_rate, 4),
                "disturbance_mm": [round(x, 3) for x in self.disturbance_mm],
                "seconds": {**{k: round(v, 4) for k, v in self.seconds.items()},
                            "planning": [round(x, 4) for x in self.planning]}}


@dataclass
class Look:
    """One observation with its truths (:mod:`unograsp.robot.truths`, computed when asked) and the step's bench."""

    obs: Any
    truths: dict
    folder: Path
    seconds_render: float
    seconds_truth: float
    validating: str = "image"
    cpu_truth: float = 0.0  # this process's CPU seconds for the truths (the wall time is ``seconds_truth``)

    @property
    def state(self):
        """The validating truth's :class:`~unograsp.robot.truths.State`."""
        return self.truths[self.validating]

    def truth(self, target: int, name: str | None = None):
        """The target's :class:`~unograsp.robot.observe.Truth` under ``name`` (default: the validating truth)."""
        st = self.truths.get(name or self.validating)
        return None if st is None else st.of(target)

    def truth_seconds(self) -> float:
        return sum(st.seconds for st in self.truths.values())


class Episode:
    """Runs one scenario in one mode for a set of contestants, logging every step.

    Args:
        options: the run's (:class:`~unograsp.robot.options.RunOptions`: setting, seed, truth, min_overlap,
            defer_below); default: the paper's image truth. ``fields``: any of its fields, over ``options``.
            ``truth`` names the one that validates the steps (:data:`unograsp.robot.truths.TRUTHS`); every
            truth the robot gives is logged.
        operator: supplies the truths, judges and resets (default: a :class:`~unograsp.robot.operators.SimOperator`
            of ``robot`` with the options' ``min_overlap``).

    Raises:
        UsageError: an option out of range, an unknown ``truth``, or one that the operator and robot cannot give.
    """

    def __init__(self, robot, scenario: Scenario, contestants: list[Contestant], log: StepLog,
                 options: RunOptions | None = None, *, style: str = "ratio_only",
                 on_step: Callable[[dict], None] | None = None, images: Path | None = None, operator=None,
                 **fields):
        opts = options if options is not None else RunOptions(truth="image")
        self.options = opts = dataclasses.replace(opts, **fields) if fields else opts  # checked again
        self.defer_below, self.truth, self.min_overlap = opts.defer_below, opts.truth, opts.min_overlap
        truth = opts.truth
        # The operator (default: the simulator's own) supplies the truths and the resets; the loop drives a Bin.
        self.operator = operator if operator is not None else SimOperator(robot, opts.min_overlap)
        from unograsp.robot import truths

        k = truths.kind(truth)
        if not k.available(robot, self.operator):
            raise UsageError(f"--truth {truth}: the {type(robot).__name__} robot with the {self.operator.name} "
                             f"operator gives no {truth} truth (it needs {k.needs})")
        self.robot, self.sc, self.contestants, self.log = Bin(robot, self.operator), scenario, contestants, log
        # A bin that resets in software shares looks and executions between reasoners (the same state is
        # the same bin); a bin put back by hand cannot be made the same again, so every try there is real.
        self._software = resets_itself(robot)
        self._moved = False  # whether the bin changed since it was last put back (a person is asked only then)
        self.setting, self.seed, self.style = opts.setting, opts.seed, style
        self.on_step = on_step or (lambda row: None)
        self.images = images
        self._tmp = tempfile.TemporaryDirectory(prefix="unograsp-robot-")
        self._initial = self.robot.save()
        self._n_looks = 0
        self._looks: dict[tuple, Look] = {}  # by the executions that made the state (closed mode shares them)
        self._done: dict[tuple, tuple] = {}  # execution key -> (outcome dict, state after, seconds)
        self._probes: dict[tuple, tuple] = {}  # the extraction truth's probes, by the execution key they stand for
        self._refuses = bool(getattr(robot, "refuses_pinned", False)) and self._software
        self.seconds_build = 0.0  # the runner's world building, shared by the episodes run here

    def close(self) -> None:
        self._tmp.cleanup()

    # ------------------------------------------------------------ one observation, one answer
    def _look(self, step: int, history: tuple = (), key_of: Callable[[int], tuple] | None = None) -> Look:
        """The observation of the current state with its truths; ``key_of(oid)``: the key the loop would
        execute ``oid`` under from this state (the extraction truth's probes use it)."""
        from unograsp.robot import truths

        hit = self._looks.get(history)
        if hit is not None:
            return Look(hit.obs, hit.truths, hit.folder, 0.0, 0.0, self.truth, 0.0)  # seen already: costs nothing
        t = time.perf_counter()
        obs = self.robot.observe()
        t_render = time.perf_counter() - t  # rendering (simulation) or the camera and segmenter (real)
        view = view_of(obs)
        key_of = key_of or (lambda oid: ("look", history, oid))
        ctx = truths.Context(self.operator, obs, view, self.sc.target,
                             probe=lambda oid: self._probe(key_of(oid), oid, obs))
        states = truths.states(ctx, self.robot.robot, self.operator)
        t, c = time.perf_counter(), time.process_time()
        for st in states.values():
            st.of(self.sc.target)  # every truth of the target is logged
        graph = truths.oracle_graph(states[self.truth], self.sc.target, states["image"].graph,
                                    sorted(view.objects))
        t_truth, c_truth = time.perf_counter() - t, time.process_time() - c
        t = time.perf_counter()
        # The builder's one-image benchmark of this view, in memory (a model reasoner's image file alone is
        # written, once per look: reasoners that share the look share the file).
        self._n_looks += 1  # each look its own folder: a look that is not cached never reuses another's image
        # The request sees the observation only (never the simulator's full view): one seam, robot.perceived.
        folder = step_bench(obs, graph, Path(self._tmp.name) / f"look{self._n_looks:03d}", self.sc.id,
                            self.seed, self.style, image_graph=states["image"].graph)
        t_render += time.perf_counter() - t  # the request's marks and names: part of observing
        look = Look(obs, states, folder, t_render, t_truth + states["image"].seconds, self.truth,
                    c_truth + states["image"].cpu_seconds)
        if self._software:
            self._looks[history] = look
        return look

    def _probe(self, key: tuple, oid: int, obs) -> Outcome:
        """The extraction of ``oid`` from a scratch copy of the current state (kept by ``key``); the bin is
        left as it was. A robot whose probe is its execution (the lift) shares it with the real execution."""
        hit = self._probes.get(key)
        if hit is not None:
            return Outcome(**hit[0])
        robot = self.robot.robot
        extract = getattr(robot, "extract", None) or robot.execute
        saved = self.robot.save()
        t = time.perf_counter()
        out = extract(oid, obs, key=(self.sc.id, *key))
        secs = time.perf_counter() - t
        self._probes[key] = (out.to_dict(), self.robot.save(), secs)
        self.robot.restore(saved)
        return out

    def _chosen(self, look: Look):
        return look.truth(self.sc.target)

    def judge(self, ids: list[int], tr, present: list[int], target: int) -> str | None:
        """Why the prediction just asked for is not a valid next removal, by the operator (None when it is)."""
        name, old = getattr(self, "_asked", ("", None))
        if old is not None and self.operator.asks_person:
            return old["invalid_reason"]  # a person is not asked twice about a logged step
        return self.operator.judge(ids, tr, present, target, who=name)

    def _ask(self, c: Contestant, episode: str, step: int, folder: StepBench,
             obs) -> tuple[str, float, dict | None, float | None]:
        """(text, seconds reasoning, the logged row when replayed, confidence): a logged step is not asked again."""
        row = self.log.rows.get((episode, step, c.name))
        self._asked = (c.name, row)
        self.seconds_image = 0.0
        if row is not None:
            secs = row["seconds"]["reason"] if "seconds" in row else row["seconds_reason"]
            return row["output"], secs, row, row.get("confidence")  # the logged confidence: deferrals replay exactly
        written = folder.seconds_written
        t = time.perf_counter()
        text, conf = c.answer(folder, self.sc.target, self.setting)
        # The step's image file (written once, by the first reasoner that opens one) is part of observing.
        self.seconds_image = folder.seconds_written - written
        return text, time.perf_counter() - t - self.seconds_image, None, conf

    def defers(self, conf: float | None) -> bool:
        """Whether an answer of confidence ``conf`` is deferred (never without a confidence, never at P = 0)."""
        return conf is not None and conf < self.defer_below

    def _judge_deferred(self, ids, tr, present) -> str | None:
        """What the deferred prediction would have been judged (logged only; a person is not asked about it)."""
        if self.operator.asks_person:
            return None
        return self.operator.judge(ids, tr, present, self.sc.target, who="")

    @staticmethod
    def _operator_pick(tr, target: int) -> int:
        """The operator's answer to a deferred step: the correct next removal."""
        return target if tr.free else sorted(tr.tops)[0]

    def _execute(self, key: tuple, oid: int, look: Look, start=None) -> tuple[Outcome, float, float]:
        """The execution ``key`` (made once, then shared): (outcome, seconds executing, seconds restoring).

        ``start``: the state to restore first (paper mode restores the step's state before every execution).
        A robot that refuses pinned objects (the lift) first asks the validating truth
        (:func:`unograsp.robot.truths.refusal`): a refused object is not moved and the bin stays as it was.
        The world is left as the execution left it.
        """
        from unograsp.robot import truths

        hit = self._done.get(key) if self._software else None
        t = time.perf_counter()
        if hit is not None:
            out, after, _ = hit
            self.robot.restore(after)
            self._moved = True  # the bin is as the shared execution left it
            return Outcome(**out), 0.0, time.perf_counter() - t
        if start is not None:
            self._put_back(start)
        t_reset = time.perf_counter() - t
        t = time.perf_counter()
        refused = truths.refusal(look.state, oid) if self._refuses else None
        probe = self._probes.get(key) if getattr(self.robot.robot, "extract_is_execute", False) else None
        if refused is not None:
            outcome = Outcome(False, oid, attempts=0, reason=refused, stage="pinned")
        elif probe is not None:  # the extraction truth's probe was this very execution: its outcome and state
            outcome = Outcome(**probe[0])
            self.robot.restore(probe[1])
        else:
            outcome = self.robot.execute(oid, look.obs, key=(self.sc.id, *key))
        # A reused probe was paid for as the truth's cost (``truth``): it is not counted twice.
        t_exec = time.perf_counter() - t if probe is None else 0.0
        self._moved = refused is None
        if self._software:
            self._done[key] = (outcome.to_dict(), self.robot.save(), t_exec)
        return outcome, t_exec, t_reset

    def _put_back(self, state) -> None:
        """The bin back in ``state``: always when it resets in software (exact: the solver's warm start too),
        and by a person only when something moved it since it was last put back."""
        if self._software or self._moved:
            self.robot.restore(state)
        self._moved = False

    def _record(self, episode: str, step: int, c: Contestant, text: str, ids, reason, look: Look, outcome,
                seconds: dict, old: dict | None, extra: dict | None = None) -> dict:
        row = {"scenario": self.sc.id, "episode": episode, "step": step, "reasoner": c.name, "output": text,
               "predicted": ids, "valid": reason is None, "invalid_reason": reason, "truth_used": self.truth,
               "truth": truth_dict(self._chosen(look)),
               "truths": {name: None if (tr := look.truth(self.sc.target, name)) is None else truth_dict(tr)
                          for name in TRUTH_NAMES},
               "executed": outcome is not None, "outcome": outcome.to_dict() if outcome is not None else None,
               "seconds": {k: round(v, 4) for k, v in seconds.items()}, **(extra or {})}
        deferred = bool((extra or {}).get("deferred"))
        if deferred:
            row["valid"] = None  # neither valid nor invalid: the operator answered
        if old is None:
            self.log.append(row)
        if self.images is not None:
            from unograsp.robot.draw import save_step_image
            from unograsp.runs import image_whole

            # No ':' in file names (closed episodes are "closed:NAME" in the log).
            image = self.images / self.sc.id / f"{episode.replace(':', '-')}_{step:02d}_{c.name}.png"
            if old is None or not image_whole(image):  # a resumed step's image is redrawn unless it is whole
                save_step_image(image, look.obs, ids, self._chosen(look), self.sc.target,
                                f"{c.name} step {step}: "
                                + ("DEFERRED" if deferred else "valid" if reason is None else "INVALID"))
        if old is not None:
            row = old
        self.on_step(row)
        return row

    def _start(self, r: EpisodeResult, tr) -> None:
        r.removals_needed = len(tr.ancestors)
        # A person's answer names what lies on the target, not how deep the chain goes: the level stays the
        # suite's (a person is not asked about it).
        r.level = self.sc.difficulty if self.operator.asks_person else removal_level(len(tr.ancestors))

    def _remove(self, oid: int) -> tuple[float, float]:
        """The operator takes ``oid`` out and the rest settles: (seconds removing, seconds settling)."""
        t = time.perf_counter()
        self.robot.remove(oid)
        self._moved = True
        total = time.perf_counter() - t
        settle = min(total, float(getattr(self.robot, "last_settle_seconds", 0.0)))
        return total - settle, settle

    # ------------------------------------------------------------ paper mode
    def run_paper(self) -> dict[str, EpisodeResult]:
        res = {c.name: EpisodeResult() for c in self.contestants}
        for r in res.values():
            r.seconds["build"] = self.seconds_build / max(1, len(res))
        active = list(self.contestants)
        budget = self.sc.num_objects + 1
        for step in range(budget):
            look = self._look(step, ("paper", step), key_of=lambda oid, step=step: ("paper", step, oid))
            tr = self._chosen(look)
            share = 1.0 / len(active)
            for c in active:
                res[c.name].seconds["render"] += look.seconds_render * share
                res[c.name].seconds["truth"] += look.seconds_truth * share
                res[c.name].seconds["truth_cpu"] += look.cpu_truth * share
                if step == 0:
                    self._start(res[c.name], tr)
            saved = self.robot.save()
            present = self.robot.present()  # the step's bin, whatever the executions below do to the live one
            for c in active:
                r = res[c.name]
                text, t_reason, old, conf = self._ask(c, "paper", step, look.folder, look.obs)
                r.seconds["render"] += self.seconds_image
                ids = object_ids(predicted_ids(text, self.setting, self.sc.target, look.obs.instance_map), look.obs)
                deferred = self.defers(conf)
                extra = {"confidence": conf, "deferred": deferred}
                if deferred:
                    # The operator answers: nothing of the reasoner's is executed; a free target is named
                    # by the operator and executed (it decides the episode), else the operator's removal follows.
                    reason = None
                    extra["would_be_invalid"] = self._judge_deferred(ids, tr, present)
                    act = [self.sc.target] if tr.free else []
                    extra["operator_named"] = self._operator_pick(tr, self.sc.target)
                else:
                    reason = self.judge(ids, tr, present, self.sc.target)
                    act = ids[:1] if reason is None else []
                outcome, t_exec, t_reset = None, 0.0, 0.0
                if act:
                    key = ("paper", step, act[0])
                    if old is not None and old.get("outcome") is not None and key not in self._done:
                        # Replayed: the logged outcome; the world is restored below as after any execution.
                        outcome = Outcome(**old["outcome"])
                        self._done[key] = (old["outcome"], saved, 0.0)
                    else:
                        outcome, t_exec, t_reset = self._execute(key, act[0], look, start=saved)
                secs = {"reason": t_reason, "execute": t_exec, "reset": t_reset}
                self._record("paper", step, c, text, ids, reason, look, outcome, secs, old, extra)
                for k, v in secs.items():
                    r.seconds[k] += v
                r.planning.append(t_reason)
                r.steps += 1
                r.confident_steps += int(conf is not None)
                if reason is not None:
                    r.fail("invalid reasoning", f"invalid at step {step}: {reason}")
                    continue
                if deferred:
                    r.deferrals += 1
                else:
                    r.valid_steps += 1
                if outcome is None:
                    continue  # deferred while the target is obstructed: the operator's removal follows
                r.grasps += 1
                r.grasp_successes += int(outcome.success)
                r.dropped += len(outcome.dropped)
                if outcome.hand_moved:  # a refused lift or a grasp that found nothing disturbed nothing
                    r.disturbance_mm.append(outcome.disturbance_settled_mm)
                # A failed grasp of an obstructor is physical, not reasoning: it is counted (grasp success)
                # and the operator's removal goes on; only the target's grasp decides the episode.
                if act[0] == self.sc.target:
                    if outcome.success:
                        r.success, r.status = True, "target grasped"
                    else:
                        stage = outcome.stage or "slipped"
                        r.fail(FAILURE_OF_STAGE.get(stage, stage),
                               f"target grasp failed (physical): {outcome.reason}")
            # The bin as it was at the step's start, whatever was executed (replayed steps included).
            t = time.perf_counter()
            self._put_back(saved)
            t_restore = time.perf_counter() - t
            active_now = [c for c in active if res[c.name].status == "running"]
            if active_now and not tr.free:
                t_remove, t_settle = self._remove(sorted(tr.tops)[0])  # the operator takes the correct obstructor
            else:
                t_remove = t_settle = 0.0
            for c in active:
                res[c.name].seconds["reset"] += (t_restore + t_remove) * share
                res[c.name].seconds["settle"] += t_settle * share
            active = active_now
            if not active or tr.free:
                break
        for r in res.values():
            if r.status == "running":
                r.fail("step budget", "step budget exhausted")
        return res

    # ------------------------------------------------------------ closed mode
    def run_closed(self, c: Contestant) -> EpisodeResult:
        """One reasoner's own episode from the scenario's first state (restored: episodes share one world)."""
        r = EpisodeResult()
        r.seconds["build"] = self.seconds_build / max(1, len(self.contestants))
        episode = f"closed:{c.name}"
        t = time.perf_counter()
        self._put_back(self._initial)
        r.seconds["reset"] += time.perf_counter() - t
        history: tuple = ()  # the executions (step, object) that made the current state
        at_start = self.robot.present()
        unchanged_since = None  # the bin as the last no-candidate try left it (unchanged), if the last was one
        last_stage = None  # what failed in the last failed execution
        first: set[int] = set()
        needed: set[int] = set()  # every obstructor the target had at some step
        step = 0
        while True:
            if self.sc.target not in self.robot.present():
                r.fail("dropped", "the target left the bin")
                break
            look = self._look(step, ("closed", history),
                              key_of=lambda oid, h=history, step=step: ("closed", h, step, oid))
            tr = self._chosen(look)
            r.seconds["render"] += look.seconds_render
            r.seconds["truth"] += look.seconds_truth
            r.seconds["truth_cpu"] += look.cpu_truth
            if step == 0:
                self._start(r, tr)
                first = set(tr.ancestors) | {self.sc.target}
            needed |= set(tr.ancestors)
            if step >= len(needed) + 1 + EXTRA_STEPS:
                why = f"step budget exhausted ({len(needed)} obstructors + target + {EXTRA_STEPS} failed tries)"
                # Every step valid: the budget went to failed grasps, so the failure is the grasp stage's.
                grasp_only = last_stage is not None and r.valid_steps + r.deferrals == r.steps
                r.fail(FAILURE_OF_STAGE.get(last_stage, last_stage) if grasp_only else "step budget", why)
                break
            text, t_reason, old, conf = self._ask(c, episode, step, look.folder, look.obs)
            r.seconds["render"] += self.seconds_image
            ids = object_ids(predicted_ids(text, self.setting, self.sc.target, look.obs.instance_map), look.obs)
            present = self.robot.present()
            deferred = self.defers(conf)
            named = ids
            if deferred:  # the operator names the correct next removal, executed in this episode
                reason = None
                named = [self._operator_pick(tr, self.sc.target)]
                would = self._judge_deferred(ids, tr, present)
            else:
                reason = self.judge(ids, tr, present, self.sc.target)
            secs = {"reason": t_reason, "execute": 0.0, "reset": 0.0}
            outcome, tried = None, []
            # Beyond the paper: whatever names an object in the bin is executed, valid or not; when the
            # first named object has no grasp candidate, the next named one is tried.
            for oid in [i for i in named if i in present]:
                key = ("closed", history, step, oid)
                outcome, t_exec, t_reset = self._execute(key, oid, look)
                secs["execute"] += t_exec
                secs["reset"] += t_reset
                history = (*history, (step, oid))
                tried.append(oid)
                if outcome.stage != "no_candidate":
                    break
            ooo = None
            if outcome is not None and outcome.success:
                oid = outcome.object_id
                if oid == self.sc.target:
                    ooo = not tr.free
                else:
                    ooo = oid in tr.ancestors and oid not in tr.tops
            extra = {"skipped_no_candidate": tried[:-1], "out_of_order": ooo, "confidence": conf,
                     "deferred": deferred}
            if deferred:
                extra |= {"would_be_invalid": would, "operator_named": named[0]}
            self._record(episode, step, c, text, ids, reason, look, outcome, secs, old, extra)
            for k, v in secs.items():
                r.seconds[k] += v
            r.planning.append(t_reason)
            r.steps += 1
            r.confident_steps += int(conf is not None)
            r.deferrals += int(deferred)
            r.valid_steps += int(reason is None and not deferred)
            step += 1
            if outcome is None:
                r.fails_in_row += 1
            else:
                r.grasps += 1
                r.grasp_successes += int(outcome.success)
                # A try that found no grasp and changed nothing, in the bin the last such try left, is the same
                # failure again: it does not count twice toward FAILS_IN_A_ROW (the step budget still ends it).
                still = outcome.stage == "no_candidate" and not outcome.attempts
                if not (still and unchanged_since == present):
                    r.fails_in_row = 0 if outcome.success else r.fails_in_row + 1
                unchanged_since = present if still else None
                if not outcome.success:
                    last_stage = outcome.stage or "slipped"
                r.dropped += len(outcome.dropped)
                if outcome.hand_moved:  # a refused lift or a grasp that found nothing disturbed nothing
                    r.disturbance_mm.append(outcome.disturbance_settled_mm)
                oid = outcome.object_id
                if outcome.success and oid != self.sc.target and oid not in tr.ancestors:
                    r.extra_removals += 1
                if ooo:
                    r.out_of_order += 1  # each removal of an object that something still held down or hid
                if outcome.success and oid == self.sc.target:
                    if tr.free:
                        r.success, r.status = True, "target lifted"
                    else:
                        r.fail("out of order", "target pulled out while still obstructed")
                    break
                if self.sc.target in outcome.dropped:
                    r.fail("dropped", f"the target left the bin (executing {oid})")
                    break
            if r.fails_in_row >= FAILS_IN_A_ROW:
                if outcome is None:
                    r.fail("invalid reasoning", f"{FAILS_IN_A_ROW} failed grasps in a row (no object named)")
                else:
                    stage = outcome.stage or "slipped"
                    r.fail(FAILURE_OF_STAGE.get(stage, stage), f"{FAILS_IN_A_ROW} failed grasps in a row")
                break
        left = set(self.robot.present())
        gone = set(first) - left
        r.cleared = len(gone) / len(first) if first else None
        r.declutter_rate = len(set(at_start) - left) / len(at_start) if at_start else None
        return r
