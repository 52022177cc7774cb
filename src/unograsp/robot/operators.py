"""The operator of the step-wise protocol: who knows the truth and who resets the bin.

Two are built in (``robot run --operator``):

* ``sim`` (:class:`SimOperator`): the image truth is the obstruction graph of
  the observed amodal masks under the builder's rules (:mod:`unograsp.robot.observe`,
  edges of at least ``--min-overlap``); the physics truth is the simulator's
  support graph (:mod:`unograsp.robot.physical`) when the robot offers
  ``physics_obstructions``; a step is judged by :func:`validate`
  under the truth the run chose, and the bin is reset by the robot itself (the
  simulator's saved state; a replayed recording's state). It needs a robot
  whose observations carry amodal masks.
* ``human`` (:class:`HumanOperator`): the paper's human in the loop. At each
  observation the person is shown the labelled picture (its path is
  printed, with every mark's name), then types the objects that lie on or
  over the target (nothing when it is free) and which of those can be
  removed now; each prediction those answers do not decide is judged by
  them (valid or not); and they say when they have put the bin back or
  taken an object out by hand. A
  robot that can reset its bin in software (``sim``, ``replay``) does it
  itself and the person is only told. A person gives no physics truth.

The loop talks to both through :class:`Bin`, which routes observing and
executing to the robot and the rest to the operator.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, TextIO

from unograsp.errors import UsageError
from unograsp.robot.observe import MIN_EDGE_RATIO, Truth, current_graph, physics_truth, truth

OPERATORS = ("sim", "human")


class OperatorGone(UsageError):
    """The person's terminal closed before an answer (end of input)."""


def resets_itself(robot) -> bool:
    """Whether the robot can save, restore and take objects out of its bin in software."""
    from unograsp.robot.interface import SoftwareBin

    return isinstance(robot, SoftwareBin)


def mechanical_fault(ids: list[int], present: list[int]) -> str | None:
    """What is wrong with a prediction before any truth (the first checks of :func:`validate`)."""
    if not ids:
        return "no object named (unreadable or empty answer)"
    if 0 in ids:
        return "names the bin or a point on no object"
    missing = [i for i in ids if i not in present]
    if missing:
        return f"names objects not in the bin: {missing}"
    return None


def validate(ids: list[int], tr: Truth, present: list[int], target: int) -> str | None:
    """Why a prediction is not a valid next removal under the truth ``tr`` (None when it is): the protocol's rule."""
    reason = mechanical_fault(ids, present)
    if reason is not None:
        return reason
    if target in ids and not tr.free:
        return "names the target while it is still obstructed"
    wrong = [i for i in ids if i not in tr.tops]
    if wrong:
        return f"not top-level obstructors of the target: {wrong}"
    return None


def knows_physics(robot) -> bool:
    """Whether the robot gives the physics truth: its ``knows_physics`` when it says, else whether it has
    ``physics_obstructions`` (the simulator; a recording of it)."""
    flag = getattr(robot, "knows_physics", None)
    return bool(flag) if flag is not None else callable(getattr(robot, "physics_obstructions", None))


class SimOperator:
    """The truth from the robot's amodal masks; resets by the robot's own save/restore/remove.

    Args:
        robot: a robot whose observations carry a full view with amodal masks and that resets itself.
        min_overlap: the image truth's least amodal overlap that makes an edge (``--min-overlap``).
    """

    name = "sim"
    asks_person = False

    def __init__(self, robot, min_overlap: float = MIN_EDGE_RATIO):
        if not resets_itself(robot):
            raise UsageError(f"--operator sim: the {type(robot).__name__} robot cannot reset its bin "
                             "(no save/restore/remove/present); use --operator human")
        self.robot, self.min_overlap = robot, min_overlap

    @property
    def gives_physics(self) -> bool:
        """Whether :meth:`physics` has a truth to give (the robot knows its physics: the simulator)."""
        return knows_physics(self.robot)

    def look(self, obs, view, target: int) -> tuple[Truth, Any]:
        """The target's truth in the observed state and the graph it comes from."""
        missing = [i for i, o in view.objects.items() if not o.has_amodal]
        if obs.view is None or missing:
            raise UsageError("--operator sim: the observation has no amodal masks "
                             f"(objects {missing[:5]}); the truth needs them: use --operator human")
        graph, cut = current_graph(view, self.min_overlap)
        return truth(graph, target, cut), graph

    def physics(self, target: int) -> Truth | None:
        """The target's truth from the simulator's support graph in the current state (None: no physics)."""
        if not self.gives_physics:
            return None
        return physics_truth(self.robot.physics_obstructions(target), target)

    def judge(self, ids: list[int], tr: Truth, present: list[int], target: int, who: str = "") -> str | None:
        return validate(ids, tr, present, target)

    def save(self) -> Any:
        return self.robot.save()

    def restore(self, state: Any) -> None:
        self.robot.restore(state)

    def remove(self, object_id: int) -> None:
        self.robot.remove(object_id)

    def present(self) -> list[int]:
        return self.robot.present()


class HumanOperator:
    """A person at the terminal supplies the truth, judges each prediction and resets the bin.

    Args:
        robot: the robot (its software resets are used when it has them).
        stdin, stdout: where answers are read and questions written (default the terminal; tests pass pipes).
        pictures: where the labelled picture of each state is written before its questions (default a
            temporary folder); its path is printed.
    """

    name = "human"
    asks_person = True
    gives_physics = False  # the person's answer is the truth; a run validates by it

    def __init__(self, robot, stdin: TextIO | None = None, stdout: TextIO | None = None,
                 pictures: Path | None = None):
        self.robot = robot
        self.pictures = None if pictures is None else Path(pictures)  # the labelled picture of each state
        self._n = 0
        self.stdin, self.stdout = stdin or sys.stdin, stdout or sys.stderr
        self.software = resets_itself(robot)
        self._seen: list[int] = []

    # ------------------------------------------------------------ the terminal
    def _say(self, text: str) -> None:
        self.stdout.write(text + "\n")
        self.stdout.flush()

    def _ask(self, question: str) -> str:
        self.stdout.write(question + " ")
        self.stdout.flush()
        line = self.stdin.readline()
        if not line:
            raise OperatorGone("--operator human: the input ended before an answer; the steps logged so far "
                               "are kept: rerun the same command to go on")
        return line.strip()

    def _ids(self, question: str, allowed: set[int]) -> list[int]:
        while True:
            text = self._ask(question)
            try:
                ids = sorted({int(t) for t in text.replace(",", " ").split()})
            except ValueError:
                self._say(f"  (object ids as numbers, e.g. {min(allowed, default=1)}; empty: none)")
                continue
            unknown = [i for i in ids if i not in allowed]
            if unknown:
                self._say(f"  (not among {sorted(allowed)}: {unknown})")
                continue
            return ids

    def _yes(self, question: str) -> bool:
        while True:
            text = self._ask(question + " [y/n]").lower()
            if text in ("y", "yes"):
                return True
            if text in ("n", "no"):
                return False
            self._say("  (answer y or n)")

    # ------------------------------------------------------------ the operator
    def _picture(self, view, target: int) -> Path:
        """The state as the person should see it before answering: the SoM marks and each object's name."""
        from unograsp.builder import naming
        from unograsp.builder.som import draw_marks
        from unograsp.runs import write_bytes_atomic
        from unograsp.scene import encode_png
        from unograsp.unobench.marks import label_points

        if self.pictures is None:
            import tempfile

            self._tmp = tempfile.TemporaryDirectory(prefix="unograsp-operator-")
            self.pictures = Path(self._tmp.name)
        self._n += 1
        path = self.pictures / f"state_{self._n:03d}.png"
        points = label_points(view.instance_map, view.object_ids)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, encode_png(draw_marks(view.rgb, points)))
        words = {i: (o.category, o.colour, o.shape) for i, o in view.objects.items()}
        names = naming.assign_names(words, points)
        self._say(f"The bin now: {path} (target {target}); "
                  + ", ".join(f"{i} {names[i]}" for i in sorted(names)))
        return path

    def look(self, obs, view, target: int) -> tuple[Truth, Any]:
        """Shows the labelled picture, then asks which objects lie on or over the target and which of them can
        be removed now; the person's answers are the step's truth (no graph)."""
        self._seen = sorted(int(i) for i in view.objects)
        present = set(self.present()) - {target}
        self._picture(view, target)
        # The target's words from the operator's own view (object ids): a relabelling segmenter keys the
        # observation's words by its segments, which the person does not see.
        o = view.objects.get(target)
        words = " ".join(w for w in ((o.category, o.colour, o.shape) if o is not None else obs.words.get(target, ()))
                         if w)
        what = f"object {target}" + (f", the {words}" if words else "")
        on = self._ids(f"Which objects lie on or over the target ({what})? (ids; empty line: none, the target "
                       "is free)", present)  # re-asked until every id is one
        if not on:
            return Truth((target,), (), 0, 0, "unknown"), None  # free: the target is the one top
        while True:
            tops = self._ids(f"Which of {on} can be removed now (nothing lies on them)? (ids)", set(on))
            if tops:
                break
            self._say(f"  (at least one of {on}: something on the target can always be taken first)")
        # Every object the person named stands for what the target depends on; the level stays the suite's.
        return Truth(tuple(tops), tuple(on), 1, len(on), "unknown"), None

    def physics(self, target: int) -> None:
        """No physics truth: the person's is the one truth."""
        return None

    def judge(self, ids: list[int], tr: Truth, present: list[int], target: int, who: str = "") -> str | None:
        """The mechanical faults are found without asking, and so is anything the person's answers of this
        state already decide (the target named, or the target free: the step's questions are over); the
        person judges the rest."""
        reason = mechanical_fault(ids, present)
        if reason is not None:
            return reason  # nothing named, the bin, or objects not in the bin: no judgement needed
        if tr is not None and (tr.free or target in ids):
            return validate(ids, tr, present, target)  # decided by what the person said of the target
        # Blind: the person is not told which reasoner answered (``who`` is there for other operators).
        if self._yes(f"The prediction names object(s) {ids} for target {target}: a valid next removal?"):
            return None
        return "judged invalid by the operator"

    def save(self) -> Any:
        return self.robot.save() if self.software else None

    def restore(self, state: Any) -> None:
        if self.software:
            self.robot.restore(state)
            self._say("(the robot put its bin back itself)")
        else:
            self._ask("Put the bin back as it was before this try, then press Enter.")

    def remove(self, object_id: int) -> None:
        if self.software:
            self.robot.remove(object_id)
            self._say(f"(the robot took object {object_id} out itself)")
        else:
            self._ask(f"Take object {object_id} out of the bin by hand, then press Enter.")
            self._seen = [i for i in self._seen if i != object_id]

    def present(self) -> list[int]:
        """The robot's count when it keeps one, else the objects of the last observation."""
        if callable(getattr(self.robot, "present", None)):
            return list(self.robot.present())
        return list(self._seen)


def make_operator(name: str, robot, stdin: TextIO | None = None, stdout: TextIO | None = None,
                  min_overlap: float = MIN_EDGE_RATIO, pictures: Path | None = None):
    """The operator named on the command line (``min_overlap``: the sim operator's image truth; ``pictures``:
    where a person's labelled pictures go).

    Raises:
        UsageError: an unknown name, or a robot the operator cannot work with.
    """
    if name == "sim":
        return SimOperator(robot, min_overlap)
    if name == "human":
        return HumanOperator(robot, stdin, stdout, pictures=pictures)
    raise UsageError(f"unknown operator {name!r}; choose one of {', '.join(OPERATORS)}")


class Bin:
    """What the loop drives: observe and execute go to the robot, the rest to the operator.

    Any other attribute is the robot's, so code that needs the robot itself still reaches it.
    """

    def __init__(self, robot, operator):
        self.robot, self.operator = robot, operator
        self._takes_key = _takes_key(robot.execute)

    def observe(self):
        return self.robot.observe()

    def execute(self, object_id: int, observation, key: tuple = ()):
        """The robot's execution; ``key`` reaches it when its ``execute`` takes one (an adapter written
        before the key existed still runs: nothing of its own is seeded from the key then)."""
        if self._takes_key:
            return self.robot.execute(object_id, observation, key=key)
        return self.robot.execute(object_id, observation)

    def save(self) -> Any:
        return self.operator.save()

    def restore(self, state: Any) -> None:
        self.operator.restore(state)

    def remove(self, object_id: int) -> None:
        self.operator.remove(object_id)

    def present(self) -> list[int]:
        return self.operator.present()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.robot, name)


def _takes_key(execute) -> bool:
    """Whether ``execute`` accepts a ``key`` keyword (or any keyword)."""
    import inspect

    try:
        params = inspect.signature(execute).parameters.values()
    except (TypeError, ValueError):  # a builtin without a signature: assume today's protocol
        return True
    return any(p.name == "key" or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)
