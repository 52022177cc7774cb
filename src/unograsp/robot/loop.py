"""The step-wise protocol (spec §7): observe, reason, validate, execute, reset or not.

``paper`` mode is the paper's: at each step every reasoner still in sees the
same state; a prediction that is not a top-level obstructor of the target
(or names the bin, or nothing) puts that reasoner out; a valid one is
executed and the bin is put back; then the operator removes the correct
obstructor. ``closed`` mode has no reset: each reasoner's own removals make
its next state, and an episode ends when the target is lifted, after
k_max + 3 steps, or after 2 failed grasps in a row.

Each step's request is made in memory by the builder's functions
(:mod:`unograsp.robot.step`); the operator (:mod:`unograsp.robot.operators`)
supplies the truth, judges each prediction and resets the bin.

Every step is appended to the scenario's JSONL log (flushed and fsynced).
A rerun replays a logged step with the logged reasoner output instead of
asking again; the rest (physics included) is deterministic, so a killed
run resumes to the same results.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from unograsp.robot.observe import predicted_ids, view_of
from unograsp.robot.step import StepAnswers, StepBench

FAILS_IN_A_ROW = 2  # VGN/GIGA's clutter-removal rule
EXTRA_STEPS = 3  # closed mode's budget beyond k_max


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

    def answer(self, step: StepBench, target: int, setting: str) -> str:
        from unograsp.reasoners.failures import FailedOutput

        if self._built is None:
            self._built = self.make(self.answers)
        reasoner = self._built
        req = step.request(target, setting, reasoner)
        if req is None:
            return ""
        self.answers.step = step
        try:
            out = reasoner.reason([req])[0]
        except Exception as exc:  # noqa: BLE001 - a reasoner that breaks is an invalid step, not a crash
            return f"[reasoner error: {type(exc).__name__}: {exc}]"
        finally:
            self.answers.step = None
        return "" if isinstance(out, FailedOutput) else str(out)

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


def validate(ids: list[int], tr, present: list[int], target: int) -> str | None:
    """Why a prediction is not a valid next removal (None when it is)."""
    if not ids:
        return "no object named (unreadable or empty answer)"
    if 0 in ids:
        return "names the bin or a point on no object"
    missing = [i for i in ids if i not in present]
    if missing:
        return f"names objects not in the bin: {missing}"
    if target in ids and not tr.free:
        return "names the target while it is still obstructed"
    wrong = [i for i in ids if i not in tr.tops]
    if wrong:
        return f"not top-level obstructors of the target: {wrong}"
    return None


@dataclass
class EpisodeResult:
    success: bool = False
    status: str = "running"
    steps: int = 0
    valid_steps: int = 0
    grasps: int = 0
    grasp_successes: int = 0
    fails_in_row: int = 0
    extra_removals: int = 0
    disturbance_mm: list = field(default_factory=list)
    seconds_reason: float = 0.0
    seconds_sim: float = 0.0

    def to_dict(self) -> dict:
        return {"success": self.success, "status": self.status, "steps": self.steps,
                "valid_steps": self.valid_steps, "grasps": self.grasps, "grasp_successes": self.grasp_successes,
                "extra_removals": self.extra_removals,
                "disturbance_mm": [round(x, 3) for x in self.disturbance_mm],
                "seconds_reason": round(self.seconds_reason, 4), "seconds_sim": round(self.seconds_sim, 4)}


class Episode:
    """Runs one scenario in one mode for a set of contestants, logging every step."""

    def __init__(self, robot, scenario: Scenario, contestants: list[Contestant], log: StepLog, setting: str = "som",
                 seed: int = 0, style: str = "ratio_only", on_step: Callable[[dict], None] | None = None,
                 images: Path | None = None, operator=None):
        from unograsp.robot.operators import Bin, SimOperator

        # The operator (default: the simulator's own) supplies the truth and the resets; the loop drives a Bin.
        self.operator = operator if operator is not None else SimOperator(robot)
        self.robot, self.sc, self.contestants, self.log = Bin(robot, self.operator), scenario, contestants, log
        self.setting, self.seed, self.style = setting, seed, style
        self.on_step = on_step or (lambda row: None)
        self.images = images

    # ------------------------------------------------------------ one observation, one answer
    def _look(self, tmp: Path, step: int):
        t = time.perf_counter()
        obs = self.robot.observe()
        self._t_observe = time.perf_counter() - t  # rendering (simulation) or the camera and segmenter (real)
        view = view_of(obs)
        tr, graph = self.operator.look(obs, view, self.sc.target)
        # The builder's one-image benchmark of this view, in memory (a model reasoner's image file alone is written).
        folder = StepBench(view, graph, tmp / f"step{step:02d}", self.sc.id, self.seed, self.style)
        return obs, view, tr, folder

    def judge(self, ids: list[int], tr, present: list[int], target: int) -> str | None:
        """Why the prediction just asked for is not a valid next removal, by the operator (None when it is)."""
        name, old = getattr(self, "_asked", ("", None))
        if old is not None and self.operator.asks_person:
            return old["invalid_reason"]  # a person is not asked twice about a logged step
        return self.operator.judge(ids, tr, present, target, who=name)

    def _ask(self, c: Contestant, episode: str, step: int, folder: StepBench, obs) -> tuple[str, float, dict | None]:
        row = self.log.rows.get((episode, step, c.name))
        self._asked = (c.name, row)
        if row is not None:
            return row["output"], row["seconds_reason"], row
        t = time.perf_counter()
        text = c.answer(folder, self.sc.target, self.setting)
        return text, time.perf_counter() - t, None

    def _record(self, episode: str, step: int, c: Contestant, text: str, ids, reason, tr, outcome, t_reason,
                t_sim, old: dict | None, obs) -> dict:
        row = {"scenario": self.sc.id, "episode": episode, "step": step, "reasoner": c.name, "output": text,
               "predicted": ids, "valid": reason is None, "invalid_reason": reason,
               "truth": {"tops": list(tr.tops), "ancestors": list(tr.ancestors), "free": tr.free,
                         "cyclic": tr.cyclic},
               "executed": outcome is not None, "outcome": outcome.to_dict() if outcome is not None else None,
               "seconds_reason": round(t_reason, 4), "seconds_sim": round(t_sim, 4),
               "seconds_observe": round(getattr(self, "_t_observe", 0.0), 4)}
        if old is None:
            self.log.append(row)
        if self.images is not None:
            from unograsp.robot.draw import save_step_image
            from unograsp.runs import png_ok

            image = self.images / self.sc.id / f"{episode}_{step:02d}_{c.name}.png"
            if old is None or not png_ok(image):  # a resumed step's image is redrawn when it is not whole
                save_step_image(image, obs, ids, tr, self.sc.target,
                                f"{c.name} step {step}: {'valid' if reason is None else 'INVALID'}")
        self.on_step(row)
        return row

    # ------------------------------------------------------------ paper mode
    def run_paper(self) -> dict[str, EpisodeResult]:
        res = {c.name: EpisodeResult() for c in self.contestants}
        active = list(self.contestants)
        budget = self.sc.num_objects + 1
        with tempfile.TemporaryDirectory(prefix="unograsp-robot-") as tmp:
            for step in range(budget):
                obs, view, tr, folder = self._look(Path(tmp), step)
                saved = self.robot.save()
                for c in active:
                    r = res[c.name]
                    text, t_reason, old = self._ask(c, "paper", step, folder, obs)
                    ids = predicted_ids(text, self.setting, self.sc.target, obs.instance_map)
                    reason = self.judge(ids, tr, self.robot.present(), self.sc.target)
                    outcome, t_sim = None, 0.0
                    if reason is None:
                        if old is not None and old.get("outcome") is not None:
                            from unograsp.robot.interface import Outcome

                            outcome = Outcome(**old["outcome"])
                            t_sim = old["seconds_sim"]
                        else:
                            t = time.perf_counter()
                            outcome = self.robot.execute(ids[0], obs)
                            t_sim = time.perf_counter() - t
                            self.robot.restore(saved)
                    self._record("paper", step, c, text, ids, reason, tr, outcome, t_reason, t_sim, old, obs)
                    r.steps += 1
                    r.seconds_reason += t_reason
                    r.seconds_sim += t_sim
                    if reason is not None:
                        r.status = f"invalid at step {step}: {reason}"
                        continue
                    r.valid_steps += 1
                    r.grasps += 1
                    r.grasp_successes += int(outcome.success)
                    r.disturbance_mm.append(outcome.disturbance_settled_mm)
                    # A failed grasp of an obstructor is physical, not reasoning: it is counted (grasp success)
                    # and the operator's removal goes on; only the target's grasp decides the episode.
                    if ids[0] == self.sc.target:
                        r.success = outcome.success
                        r.status = ("target grasped" if outcome.success
                                    else f"target grasp failed (physical): {outcome.reason}")
                active = [c for c in active if res[c.name].status == "running"]
                if not active or tr.free:
                    break
                self.robot.remove(sorted(tr.tops)[0])  # the operator takes the correct obstructor
        for r in res.values():
            if r.status == "running":
                r.status = "step budget exhausted"
        return res

    # ------------------------------------------------------------ closed mode
    def run_closed(self, c: Contestant) -> EpisodeResult:
        r = EpisodeResult()
        episode = f"closed:{c.name}"
        with tempfile.TemporaryDirectory(prefix="unograsp-robot-") as tmp:
            for step in range(self.sc.k_max + EXTRA_STEPS):
                if self.sc.target not in self.robot.present():
                    r.status = "the target left the bin with another object"
                    break
                obs, view, tr, folder = self._look(Path(tmp), step)
                text, t_reason, old = self._ask(c, episode, step, folder, obs)
                ids = predicted_ids(text, self.setting, self.sc.target, obs.instance_map)
                present = self.robot.present()
                reason = self.judge(ids, tr, present, self.sc.target)
                outcome, t_sim = None, 0.0
                # Beyond the paper: whatever names an object in the bin is executed, valid or not.
                if ids and ids[0] in present:
                    t = time.perf_counter()
                    outcome = self.robot.execute(ids[0], obs)
                    t_sim = time.perf_counter() - t
                self._record(episode, step, c, text, ids, reason, tr, outcome, t_reason, t_sim, old, obs)
                r.steps += 1
                r.valid_steps += int(reason is None)
                r.seconds_reason += t_reason
                r.seconds_sim += t_sim
                if outcome is None:
                    r.fails_in_row += 1
                else:
                    r.grasps += 1
                    r.grasp_successes += int(outcome.success)
                    r.fails_in_row = 0 if outcome.success else r.fails_in_row + 1
                    r.disturbance_mm.append(outcome.disturbance_settled_mm)
                    if outcome.success and ids[0] != self.sc.target and ids[0] not in tr.ancestors:
                        r.extra_removals += 1
                    if outcome.success and ids[0] == self.sc.target:
                        r.success = tr.free
                        r.status = "target lifted" if tr.free else "target pulled out while still obstructed"
                        break
                if r.fails_in_row >= FAILS_IN_A_ROW:
                    r.status = f"{FAILS_IN_A_ROW} failed grasps in a row"
                    break
        if r.status == "running":
            r.status = "step budget exhausted"
        return r
