"""Recorded episodes: play one back as a robot (``--robot replay``), or record one from any robot (``--record``).

A recorded episode folder is a native scene folder (docs/SCENE_FORMAT.md:
``scene.json``, the ``DONE`` marker, per view its RGB, depth, instance map
and object masks) in which every view is one *state* of the bin, plus
``executions.jsonl``. docs/ROBOT.md gives the format in full. A state is
named by what happened to the bin since the start, in order (its view's
``meta.state``: ``[]`` at the start, then events ``"remove 3"`` (the
operator took object 3 out by hand) and ``"execute 5"`` (the robot executed
a removal of object 5, whatever came of it)); ``meta.present`` lists the
objects in the bin. Each line of ``executions.jsonl`` is one execution:
``{"state": [...], "object": 5, "outcome": {...}}``. A recording of the
simulator also keeps each state's physics truth (``meta.physics``: target
-> the support graph of :mod:`unograsp.robot.physical`), so ``--truth
physics`` replays too; a recording without it gives no physics truth. Amodal masks are
optional: with them ``--operator sim`` computes the truth as in simulation;
without them (real data) ``--operator human`` supplies it.

The replay robot follows the loop through the recorded states: ``remove``
and ``execute`` move it to the state they name, ``save``/``restore`` jump
back. An execution that was never recorded fails with its reason said; a
state that was never recorded ends the run with a one-line error (the run
left the recording: another mode, or other choices than those recorded).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.errors import UsageError
from unograsp.robot.interface import Observation, Outcome
from unograsp.runs import write_npy_atomic, write_text_atomic

EPISODE_FORMAT = "unograsp-episode/1"
EXECUTIONS = "executions.jsonl"


class ReplayGap(UsageError):
    """The loop asked for a state the recording does not hold."""


def _outcome(d: dict) -> Outcome:
    names = {f.name for f in dataclasses.fields(Outcome)}
    return Outcome(**{k: v for k, v in d.items() if k in names})


def _check_outcome(d: dict) -> dict:
    """A recorded outcome whose fields have their types (a number where a number belongs); ValueError naming one."""
    import math

    for key in ("disturbance_max_mm", "disturbance_settled_mm", "seconds"):
        v = d.get(key, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{key} {v!r} is not a non-negative number")
    for key in ("object_id", "attempts"):
        v = d.get(key, 0)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{key} {v!r} is not a whole number")
    if not isinstance(d.get("success"), bool):
        raise ValueError(f"success {d.get('success')!r} is not true or false")
    for key in ("removed", "dropped"):
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in v):
            raise ValueError(f"{key} {v!r} is not a list of object ids")
    return d


def _outcome_dict(out: Outcome) -> dict:
    return {**out.to_dict(), "seconds": round(float(out.seconds), 4)}


def _exact_depth(folder: Path, view) -> np.ndarray | None:
    """The state's float depth when the recording kept it (``meta.depth_m``), else the view's PNG depth."""
    name = view.meta.get("depth_m")
    if name:
        path = folder / str(name)
        if Path(str(name)).name != str(name):  # paths read from an input stay inside its folder
            raise UsageError(f"--robot replay: {folder}: depth file {name!r} is not a file name in the folder")
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise UsageError(f"{path}: unreadable depth ({exc})") from None
    return view.depth


def load_episode(folder: str | Path) -> tuple[Any, dict[tuple, Any], dict[tuple, dict], dict[tuple, dict]]:
    """(scene, views by state, execution outcomes by (state, object), extraction probes by (state, object)) of a
    recorded episode folder (a probe's line carries ``"probe": true``).

    Raises:
        UsageError: not a recorded episode (no scene.json or DONE, another format, a state twice, a bad line).
    """
    from unograsp.scene import SceneFormatError, depth_problem, is_complete, load_scene

    folder = Path(folder)
    if (folder / "scene.json").is_file() and not is_complete(folder):
        raise UsageError(f"--robot replay: {folder} has no DONE marker (a recording cut short)")
    try:
        scene = load_scene(folder)
    except SceneFormatError as exc:
        raise UsageError(f"--robot replay: {exc}") from None
    if scene.meta.get("episode") != EPISODE_FORMAT:
        raise UsageError(f"--robot replay: {folder} is a scene, not a recorded episode "
                         f"(scene.json meta.episode is not {EPISODE_FORMAT!r})")
    states: dict[tuple, Any] = {}
    for v in scene.views:
        key = tuple(str(e) for e in v.meta.get("state", []))
        if key in states:
            raise UsageError(f"--robot replay: {folder}: state {list(key)} recorded twice")
        v.depth = _exact_depth(folder, v)
        why = depth_problem(v.depth, v.instance_map, np.asarray(v.rgb).shape[:2])
        if why:
            raise UsageError(f"--robot replay: {folder}: state {list(key)}: {why}")
        states[key] = v
    execs: dict[tuple, dict] = {}
    probes: dict[tuple, dict] = {}
    path = folder / EXECUTIONS
    if path.is_file():
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                into = probes if row.get("probe") is True else execs
                into[(tuple(str(e) for e in row["state"]), int(row["object"]))] = _check_outcome(dict(row["outcome"]))
            except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
                raise UsageError(f"--robot replay: {path}, line {n}: not an execution "
                                 f"({type(exc).__name__}: {str(exc)[:80]})") from None
    return scene, states, execs, probes


class ReplayRobot:
    """A recorded episode as a bin: observations and outcomes come from the folder, nothing is simulated.

    Args:
        folder: a recorded episode folder (module docstring).
    """

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.scene, self.states, self.executions, self.probes = load_episode(self.folder)
        # What the recorded robot measured: the extraction truth replays when its probes were recorded.
        self.reports_displacement = bool(self.scene.meta.get("reports_displacement", False))
        self.extract_is_execute = bool(self.scene.meta.get("extract_is_execute", False))
        self.refuses_pinned = bool(self.scene.meta.get("refuses_pinned", False))
        if () not in self.states:
            raise UsageError(f"--robot replay: {self.folder} has no start state (a view with meta.state [])")
        self.history: tuple[str, ...] = ()
        self._present = set(int(i) for i in self.states[()].meta.get("present", self.states[()].objects))

    def _view(self):
        view = self.states.get(self.history)
        if view is None:
            raise ReplayGap(f"--robot replay: {self.folder} holds no state after {list(self.history)}; "
                            "the run left the recording (another mode or other choices than those recorded)")
        return view

    def observe(self) -> Observation:
        v = self._view()
        visible = set(np.unique(v.instance_map).tolist()) - {0}
        words = {i: (o.category, o.colour, o.shape) for i, o in v.objects.items() if i in visible}
        return Observation(rgb=v.rgb, depth=v.depth, instance_map=v.instance_map,
                           intrinsics=v.intrinsics.to_dict() if v.intrinsics is not None else {},
                           camera_pose=v.camera_pose, words=dict(sorted(words.items())), view=v)

    def execute(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        """The recorded outcome of ``object_id`` in this state (``key`` is not needed: nothing is drawn)."""
        rec = self.executions.get((self.history, int(object_id)))
        if rec is None:
            return Outcome(False, int(object_id), attempts=0,
                           reason=f"replay: no recorded execution of object {object_id} in this state")
        out = _outcome(rec)
        self.history = self.history + (f"execute {int(object_id)}",)
        self._present -= {int(i) for i in (*out.removed, *out.dropped)}  # dropped objects left the bin too
        return out

    def check_run(self, options: dict) -> None:
        """Refuse a run that differs from the recorded one in what the recording keeps (``options``: executor,
        arm, mode, truth, min_overlap; a recording made before a key was kept is not checked on it).

        Raises:
            UsageError: one line naming the first difference.
        """
        meta = self.scene.meta
        for k, v in options.items():
            if k in meta and meta[k] != v:
                flag = "--" + k.replace("_", "-")
                raise UsageError(f"--robot replay: {self.folder} was recorded with {flag} {meta[k]}; this run "
                                 f"asks {flag} {v} (replay the run that was recorded)")

    def extract(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        """The recorded extraction probe of ``object_id`` in this state (the execution itself for a lift)."""
        if self.extract_is_execute:
            return self.execute(object_id, observation, key)
        rec = self.probes.get((self.history, int(object_id)))
        if rec is None:
            raise ReplayGap(f"--robot replay: {self.folder} holds no extraction probe of object {object_id} after "
                            f"{list(self.history)}; --truth extraction needs a recording made with it")
        return _outcome(rec)

    @property
    def knows_physics(self) -> bool:
        """Whether the recording kept the simulator's physics truth (a recorded sim run does)."""
        return any("physics" in v.meta for v in self.states.values())

    def physics_obstructions(self, target: int | None = None) -> dict[int, dict[int, dict]]:
        """The recorded physics graph of ``target`` in this state (B -> {A: why}, :mod:`unograsp.robot.physical`)."""
        rec = self._view().meta.get("physics", {}).get(str(target))
        if not isinstance(rec, dict):
            raise ReplayGap(f"--robot replay: {self.folder} holds no physics truth of object {target} after "
                            f"{list(self.history)}; --truth physics needs a recording made with it")
        try:
            return {int(b): {int(a): dict(w) for a, w in ws.items()} for b, ws in rec.items()}
        except (AttributeError, TypeError, ValueError):
            raise UsageError(f"--robot replay: {self.folder}: a damaged physics truth after "
                             f"{list(self.history)}") from None

    def save(self) -> tuple:
        return self.history, frozenset(self._present)

    def restore(self, state: tuple) -> None:
        self.history, present = state
        self._present = set(present)

    def remove(self, object_id: int) -> None:
        self.history = self.history + (f"remove {int(object_id)}",)
        self._present.discard(int(object_id))

    def present(self) -> list[int]:
        """The recorded state's ``meta.present`` (what left the bin by itself included), else what is left."""
        v = self.states.get(self.history)
        if v is not None and "present" in v.meta:
            return sorted(int(i) for i in v.meta["present"])
        return sorted(self._present)


def make_robot(ctx) -> ReplayRobot:
    """The ``replay`` robot of the registry: the scenario's folder is a recorded episode."""
    return ReplayRobot(ctx.scene)


class Recorder:
    """Any robot that resets itself, recorded as it runs into an episode folder (``robot run --record``).

    Every new state's observation is kept (once per state) and every
    execution's outcome; :meth:`write` writes the folder, keeping what an
    earlier (interrupted) recording of the same episode already holds.

    Args:
        robot: the robot to record (observe, execute, save, restore, remove, present).
        folder: the episode folder to write.
        meta: extra facts for scene.json's meta (scenario, executor, ...).
    """

    def __init__(self, robot, folder: str | Path, meta: dict | None = None):
        self.robot, self.folder, self.meta = robot, Path(folder), dict(meta or {})
        self.history: tuple[str, ...] = ()
        self.views: dict[tuple, Any] = {}
        self.depths: dict[tuple, np.ndarray] = {}
        self.executions: dict[tuple, dict] = {}
        self.probes: dict[tuple, dict] = {}
        self.words: dict[int, tuple] = {}
        if (self.folder / "DONE").is_file():  # an earlier episode of this scenario (one cut short starts over)
            scene, states, execs, probes = load_episode(self.folder)
            self.views, self.executions, self.probes = dict(states), dict(execs), dict(probes)
            self.depths = {k: v.depth for k, v in states.items()}
            self.words = {int(r["id"]): (r.get("category"), r.get("colour"), r.get("shape")) for r in scene.objects}

    def observe(self) -> Observation:
        from unograsp.robot.observe import view_of

        obs = self.robot.observe()
        if self.history not in self.views:
            view = view_of(obs)
            self.views[self.history] = view
            self.depths[self.history] = obs.depth
            for i, o in view.objects.items():
                self.words.setdefault(int(i), (o.category, o.colour, o.shape))
            view.meta = {**view.meta, "state": list(self.history), "present": self.robot.present()}
        return obs

    def execute(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        out = self.robot.execute(object_id, observation, key=key)
        self.executions.setdefault((self.history, int(object_id)), _outcome_dict(out))
        self.history = self.history + (f"execute {int(object_id)}",)
        return out

    def extract(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        """The recorded robot's extraction probe; recorded as an execution when it is one (the lift)."""
        if getattr(self.robot, "extract_is_execute", False):
            return self.execute(object_id, observation, key)
        out = self.robot.extract(object_id, observation, key)
        self.probes.setdefault((self.history, int(object_id)), _outcome_dict(out))
        return out

    @property
    def knows_physics(self) -> bool:
        from unograsp.robot.operators import knows_physics

        return knows_physics(self.robot)

    def physics_obstructions(self, target: int | None = None) -> dict[int, dict[int, dict]]:
        """The recorded robot's physics graph, kept with the current state (its view's ``meta.physics``)."""
        graph = self.robot.physics_obstructions(target)
        view = self.views.get(self.history)
        if view is not None:
            phys = {**view.meta.get("physics", {}),
                    str(target): {str(b): {str(a): dict(w) for a, w in ws.items()} for b, ws in graph.items()}}
            view.meta = {**view.meta, "physics": phys}
        return graph

    def save(self) -> tuple:
        return self.robot.save(), self.history

    def restore(self, state: tuple) -> None:
        inner, self.history = state
        self.robot.restore(inner)

    def remove(self, object_id: int) -> None:
        self.robot.remove(object_id)
        self.history = self.history + (f"remove {int(object_id)}",)

    def present(self) -> list[int]:
        return self.robot.present()

    def __getattr__(self, name: str) -> Any:
        # What else the recorded robot offers (its physics truth, its settle time) is the robot's own.
        if name in ("robot", "__setstate__"):
            raise AttributeError(name)
        return getattr(self.robot, name)

    def write(self) -> Path:
        """The episode folder: scene.json (one view per state), the exact depths, executions.jsonl."""
        from unograsp.scene import Scene, View, save_scene

        views = []
        for k, (key, v) in enumerate(sorted(self.views.items(), key=lambda kv: (len(kv[0]), kv[0]))):
            meta = {**v.meta, "state": list(key)}
            depth = self.depths.get(key)
            if depth is not None:
                meta["depth_m"] = f"view_{k}_depth_m.npy"
            views.append((View(scene_id=self.folder.name, view_id=k, instance_map=v.instance_map, rgb=v.rgb,
                               depth=v.depth, intrinsics=v.intrinsics, camera_pose=v.camera_pose,
                               objects=v.objects, meta=meta), depth))
        objects = [{"id": i, "category": c, "colour": col, "shape": s}
                   for i, (c, col, s) in sorted(self.words.items())]
        scene = Scene(scene_id=self.folder.name, views=[v for v, _ in views], objects=objects,
                      meta={**self.meta, "episode": EPISODE_FORMAT,
                            **{k: bool(getattr(self.robot, k, False))
                               for k in ("reports_displacement", "extract_is_execute", "refuses_pinned")}})
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / "DONE").unlink(missing_ok=True)  # save_scene writes it again, last
        for v, depth in views:
            if depth is not None:
                write_npy_atomic(self.folder / v.meta["depth_m"], np.asarray(depth, dtype=np.float32))
        order = lambda kv: (len(kv[0][0]), kv[0])  # noqa: E731
        rows = [{"state": list(s), "object": o, "outcome": out} for (s, o), out in sorted(self.executions.items(),
                                                                                         key=order)]
        rows += [{"state": list(s), "object": o, "outcome": out, "probe": True}
                 for (s, o), out in sorted(self.probes.items(), key=order)]
        write_text_atomic(self.folder / EXECUTIONS, "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
        save_scene(scene, self.folder)  # its DONE marker last: a folder cut short is not taken for an episode
        return self.folder
