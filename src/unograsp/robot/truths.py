"""The truths a robot step can be validated by, by name (``robot run --truth``).

* ``image`` (the paper's): the obstruction graph of the observed amodal masks
  (:mod:`unograsp.robot.observe`); needs an operator that knows them.
* ``physics``: the simulator's support graph and short lift probes
  (:mod:`unograsp.robot.physical`); needs a robot that knows its physics.
* ``extraction`` (spec §7.2): what the executor itself must clear. From a
  scratch copy of the state (the robot protocol's ``save``, an execution,
  ``restore``) each object is extracted as the executor would, its whole
  lift path up, under the very execution key the loop would use: an object
  is free when nothing else moves more than :data:`MOVE_MM` (peak, against
  a do-nothing run of the bin); the objects that do move are its direct
  obstructors. Needs a robot that resets its bin in software and reports
  each other object's displacement (``Outcome.displaced_mm``).

Every truth answers one question for any object of the state, ``of(oid)``
(a :class:`~unograsp.robot.observe.Truth`: tops, ancestors, levels), and
the loop asks it for the target, and, before a lift, for the object to be
lifted: :func:`refusal` is the executor's "pinned" test, so the truth that
validates and the lift never disagree. Only what a question needs is
computed (the object, then upward), and each answer is kept for the state.

Mutual obstruction (extraction): a set of objects each of which moves
another of the set when extracted (a strongly connected set of the graph)
has no clean removal. The rule: its least-disturbing member (the smallest
peak displacement of anything else; ties by id) is valid to remove, its
edges into the set are dropped, and the truth is marked ``cyclic``; the
lift then executes it and its disturbance is recorded in the outcome. The
rule repeats until no such set is left, and depends only on the state (a
strongly connected set is found whole from any of its members).

A third truth is one more :class:`TruthKind` and one entry in :data:`TRUTHS`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

from unograsp.errors import UsageError
from unograsp.robot.observe import Truth, physics_graph, truth

MOVE_MM = 10.0  # the displacement that makes an extracted object's neighbour one of its obstructors


@dataclass
class Context:
    """What a truth may read of one observed state.

    Attributes:
        operator: the run's operator (``look``, ``physics``). obs, view: the observation and its view.
        target: the scenario's target. probe: ``probe(oid)`` extracts ``oid`` from a scratch copy of the
            state as the executor would (the loop's, keyed as its execution would be) and gives the
            :class:`~unograsp.robot.interface.Outcome`; the bin is left as it was.
    """

    operator: Any
    obs: Any
    view: Any
    target: int
    probe: Callable[[int], Any] | None = None


class State:
    """One truth of one state: ``of(oid)`` for any object, kept once computed; ``seconds`` (wall) and
    ``cpu_seconds`` (this process's CPU) spent so far."""

    name = ""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.seconds = 0.0
        self.cpu_seconds = 0.0
        self._of: dict[int, Truth | None] = {}

    def of(self, oid: int) -> Truth | None:
        """The object's truth in this state (None when this truth cannot say, e.g. a person's for others)."""
        if oid not in self._of:
            t, c = time.perf_counter(), time.process_time()
            self._of[oid] = self._compute(int(oid))
            self.seconds += time.perf_counter() - t
            self.cpu_seconds += time.process_time() - c
        return self._of[oid]

    def adjacency(self, target: int) -> dict[int, list[int]] | None:
        """B -> its direct obstructors (acyclic) over the target's closure, for the oracle; None: unknown."""
        return None

    def _compute(self, oid: int) -> Truth | None:
        raise NotImplementedError


class ImageState(State):
    name = "image"

    def __init__(self, ctx: Context):
        super().__init__(ctx)
        t, c = time.perf_counter(), time.process_time()
        tr, self.graph = ctx.operator.look(ctx.obs, ctx.view, ctx.target)
        self._cut = int(tr.cyclic)
        self._of[ctx.target] = tr
        self.seconds += time.perf_counter() - t
        self.cpu_seconds += time.process_time() - c

    def _compute(self, oid: int) -> Truth | None:
        if self.graph is None or oid not in self.graph.nodes:
            return None  # a person answers for the target alone
        return truth(self.graph, oid, self._cut)

    def adjacency(self, target: int) -> dict[int, list[int]] | None:
        return None if self.graph is None else self.graph.obstructed_by_map()


class PhysicsState(State):
    name = "physics"

    def __init__(self, ctx: Context):
        super().__init__(ctx)
        self._adj: dict[int, dict[int, list[int]]] = {}

    def _compute(self, oid: int) -> Truth | None:
        from unograsp.query import ViewQueries

        adj, cut = physics_graph(self.ctx.operator.robot.physics_obstructions(oid))
        self._adj[oid] = adj
        q = ViewQueries(adj).query(oid)
        return Truth(tuple(q.tops), tuple(q.ancestors), q.k_min, q.k_max, q.difficulty, cyclic=cut > 0)

    def adjacency(self, target: int) -> dict[int, list[int]] | None:
        self.of(target)
        return self._adj.get(target)


class ExtractionState(State):
    name = "extraction"

    def __init__(self, ctx: Context):
        super().__init__(ctx)
        self._moves: dict[int, dict[int, float]] = {}  # oid -> {other: peak mm} over MOVE_MM
        self._peak: dict[int, float] = {}  # oid -> the largest displacement its extraction caused
        self._cut: set[tuple[int, int]] = set()  # (b, a) edges dropped by the mutual-obstruction rule
        self.mutual: list[int] = []  # objects made valid by the rule, in the order it chose them

    def obstructors(self, oid: int) -> dict[int, float]:
        """{A: mm} for the objects that extracting ``oid`` moves more than :data:`MOVE_MM` (one probe, kept)."""
        if oid not in self._moves:
            out = self.ctx.probe(oid)
            moved = {int(a): float(mm) for a, mm in out.displaced_mm.items() if int(a) != oid}
            self._moves[oid] = {a: mm for a, mm in sorted(moved.items()) if mm > MOVE_MM}
            self._peak[oid] = max(moved.values(), default=0.0)
        return self._moves[oid]

    def _closure(self, oid: int) -> dict[int, list[int]]:
        """The graph upward from ``oid`` (probing each object once), with the rule's cuts applied."""
        adj: dict[int, list[int]] = {}
        todo = [oid]
        while todo:
            b = todo.pop()
            if b in adj:
                continue
            adj[b] = [a for a in self.obstructors(b) if (b, a) not in self._cut]
            todo.extend(a for a in adj[b] if a not in adj)
        return adj

    def _settle_cycles(self, oid: int) -> dict[int, list[int]]:
        """The closure of ``oid`` after the mutual-obstruction rule (module docstring) made it acyclic."""
        while True:
            adj = self._closure(oid)
            group = _strong_group(adj)
            if not group:
                return adj
            m = min(group, key=lambda i: (self._peak[i], i))
            self._cut |= {(m, a) for a in adj[m] if a in group}
            self.mutual.append(m)

    def _compute(self, oid: int) -> Truth | None:
        from unograsp.query import ViewQueries

        before = len(self.mutual)
        adj = self._settle_cycles(oid)
        q = ViewQueries(adj).query(oid)
        cyclic = len(self.mutual) > before or any(b in self.mutual for b in adj)
        return Truth(tuple(q.tops), tuple(q.ancestors), q.k_min, q.k_max, q.difficulty, cyclic=cyclic)

    def adjacency(self, target: int) -> dict[int, list[int]] | None:
        self.of(target)
        return self._closure(target)


def _strong_group(adj: dict[int, list[int]]) -> list[int]:
    """The members of one strongly connected set of more than one object (or a self-loop), or [] (sorted)."""
    reach: dict[int, set[int]] = {}
    for n in adj:
        seen, todo = set(), list(adj[n])
        while todo:
            x = todo.pop()
            if x not in seen:
                seen.add(x)
                todo.extend(adj.get(x, ()))
        reach[n] = seen
    for n in sorted(adj):
        if n in reach[n]:
            return sorted(m for m in reach[n] if n in reach.get(m, ()))
    return []


@dataclass(frozen=True)
class TruthKind:
    """One named truth: what it needs, and its :class:`State` for an observed state."""

    name: str
    needs: str  # said when the robot or operator lacks it
    state: type
    available: Callable[[Any, Any], bool]  # (robot, operator) -> whether it can be computed


def _gives_physics(robot, operator) -> bool:
    return bool(getattr(operator, "gives_physics", False))


def _extracts(robot, operator) -> bool:
    from unograsp.robot.operators import resets_itself

    return resets_itself(robot) and bool(getattr(robot, "reports_displacement", False)) and not operator.asks_person


TRUTHS: dict[str, TruthKind] = {
    "image": TruthKind("image", "an operator (the amodal masks of a simulator, or a person)", ImageState,
                       lambda robot, operator: True),
    "physics": TruthKind("physics", "the simulator's support graph (--robot sim --operator sim)", PhysicsState,
                         _gives_physics),
    "extraction": TruthKind("extraction", "a robot that resets its bin in software and measures what each "
                            "extraction moves (--robot sim --operator sim)", ExtractionState, _extracts),
}


def kind(name: str) -> TruthKind:
    """The truth named ``name``.

    Raises:
        UsageError: an unknown name.
    """
    if name not in TRUTHS:
        raise UsageError(f"--truth {name}: choose one of {', '.join(TRUTHS)}")
    return TRUTHS[name]


def states(ctx: Context, robot, operator) -> dict[str, State]:
    """Every truth that the robot and operator can give, for one observed state (computed when asked)."""
    return {name: k.state(ctx) for name, k in TRUTHS.items() if k.available(robot, operator)}


def refusal(state: State, oid: int) -> str | None:
    """The lift executor's "pinned" test under the validating truth ``state``: why ``oid`` may not come out
    now (None: it may). The same answer as ``state.of(oid).free``, so the two cannot disagree."""
    tr = state.of(oid)
    if tr is None or tr.free:
        return None
    return f"pinned: {', '.join(map(str, sorted(tr.tops)))} must come out first ({state.name} truth)"


def oracle_graph(state: State, target: int, image_graph, nodes: list[int]):
    """The truth's graph over the target's closure as an :class:`~unograsp.obstruction.ObstructionGraph` for
    the oracle (edge ratios and points from the image graph where it has the edge, else none)."""
    from unograsp.obstruction import Edge, ObstructionGraph

    if state.name == "image":
        return image_graph
    adj = state.adjacency(target)
    if adj is None:
        return None
    known = image_graph.edges if image_graph is not None else {}
    edges = {}
    for b, obstructors in adj.items():
        for a in obstructors:
            e = known.get((b, a))
            edges[(b, a)] = Edge(b, a, e.ratio if e is not None else None, e.point if e is not None else (0, 0))
    return ObstructionGraph(sorted(set(nodes) | set(adj)), edges, {})
