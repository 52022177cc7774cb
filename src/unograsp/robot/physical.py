"""The physically grounded truth: who rests on whom, and who moves when an object is lifted alone.

The image truth (amodal overlap, the builder's graph) says what *hides*
what; a robot needs to know what *holds down* what. From the simulator:

- **rests on**: A rests on B when B's contacts push A up with at least
  ``REST_FRACTION`` of A's weight (MuJoCo's contact normal forces,
  ``mj_contactForce``);
- **moves with**: lifting B alone (welded, ``PROBE_RISE_M`` in
  ``PROBE_SECONDS``) moves A more than ``MOVE_MM`` beyond where a do-nothing
  run of the same time leaves it (interlocked or wedged objects, and what
  rests on B through a third object).

A obstructs B when either holds. Every probe runs from a saved state and
restores it, warm start included, so the truth leaves the bin as it was.
"""

from __future__ import annotations

import numpy as np

from unograsp.robot.rig import WELD_DATA as _WELD_DATA
from unograsp.robot.rig import mocap_ids as _ids
from unograsp.robot.rig import positions_array

REST_FRACTION = 0.2  # of the upper object's weight, carried by the lower one
MOVE_MM = 10.0  # displacement beyond the do-nothing run that counts as "moves with it"
PROBE_RISE_M = 0.04
PROBE_SECONDS = 0.2
CHUNK = 5


def rests_on(world) -> dict[tuple[int, int], float]:
    """(upper, lower) -> the fraction of upper's weight that lower carries, for pairs over ``REST_FRACTION``."""
    mj, m, d = world.mujoco, world.model, world.data
    mj.mj_forward(m, d)
    gi = world.geom_inst
    lift: dict[tuple[int, int], float] = {}
    f6 = np.zeros(6)
    for k in range(d.ncon):
        c = d.contact[k]
        a, b = int(gi[c.geom1]), int(gi[c.geom2])
        if not a or not b or a == b or a not in world.present or b not in world.present:
            continue
        mj.mj_contactForce(m, d, k, f6)
        frame = np.asarray(c.frame).reshape(3, 3)
        fz = float(frame[:, 2] @ f6[:3])  # world z of the force geom1 exerts on geom2
        # fz > 0: geom1's object pushes geom2's up (geom2 rests on geom1); fz < 0: the other way round.
        upper, lower = (b, a) if fz > 0 else (a, b)
        lift[(upper, lower)] = lift.get((upper, lower), 0.0) + abs(fz)
    g = float(np.linalg.norm(m.opt.gravity))
    out = {}
    for (u, lo), f in lift.items():
        frac = f / (float(m.body_subtreemass[world.objs.body[u]]) * g)
        if frac >= REST_FRACTION:
            out[(u, lo)] = round(frac, 4)
    return out


def _rollout(world, oid: int | None, others: list[int]) -> list[np.ndarray]:
    """Others' positions after each chunk while ``oid`` rises (None: nothing moves, the baseline)."""
    mj, m, d = world.mujoco, world.model, world.data
    _, mid = _ids(world)
    n = max(CHUNK, int(round(PROBE_SECONDS / m.opt.timestep)))
    eq = None
    if oid is not None:
        eq = mj.mj_name2id(m, mj.mjtObj.mjOBJ_EQUALITY, f"lift_weld{oid}")
        body = world.objs.body[oid]
        d.mocap_pos[mid] = d.xpos[body]
        d.mocap_quat[mid] = d.xquat[body]
        m.eq_data[eq, :11] = _WELD_DATA
        d.eq_active[eq] = 1
    base = d.mocap_pos[mid].copy()
    traj = []
    for k in range(0, n, CHUNK):
        if oid is not None:
            d.mocap_pos[mid] = base + (0.0, 0.0, PROBE_RISE_M * min(1.0, (k + CHUNK) / n))
        mj.mj_step(m, d, nstep=CHUNK)
        traj.append(positions_array(world, others))
    return traj


class Prober:
    """Lift probes from one state: a shared do-nothing baseline, each probe restored afterwards."""

    def __init__(self, world):
        self.world = world
        self.saved = world.state()
        self.others_all = sorted(world.present)
        self._base = None
        self._moves: dict[int, dict[int, float]] = {}

    def moves_with(self, oid: int) -> dict[int, float]:
        """{A: mm} for the objects that lifting ``oid`` alone moves more than ``MOVE_MM``."""
        if oid in self._moves:
            return self._moves[oid]
        w = self.world
        if self._base is None:
            self._base = _rollout(w, None, self.others_all)
            w.restore(self.saved)
        traj = _rollout(w, oid, self.others_all)
        w.restore(self.saved)
        gap = np.max([np.linalg.norm(a - b, axis=1) for a, b in zip(traj, self._base)], axis=0) * 1000.0
        out = {i: round(float(g), 2) for i, g in zip(self.others_all, gap) if i != oid and g > MOVE_MM}
        self._moves[oid] = out
        return out


def at_state(world) -> tuple[dict, Prober]:
    """The contact supports and a prober of the world's current state, reused while the state is unchanged.

    The truth of a step and the lift executor's pinned test ask the same
    questions of the same state: the second asks nothing new.
    """
    key = (world.state().integration.tobytes(), frozenset(world.present))
    hit = getattr(world, "_physical_cache", None)
    if hit is not None and hit[0] == key:
        return hit[1], hit[2]
    rest, prober = rests_on(world), Prober(world)
    world._physical_cache = (key, rest, prober)
    return rest, prober


def obstructions(world, target: int | None = None) -> dict[int, dict[int, dict]]:
    """B -> {A: why} for every A that obstructs B physically (``why``: {"rests": frac} and/or {"moves_mm": mm}).

    With ``target`` only the target and its physical ancestors are probed
    (a lift probe per object on the way up); without it every object in the bin.
    """
    rest, prober = at_state(world)
    graph: dict[int, dict[int, dict]] = {}

    def fill(b: int) -> None:
        why: dict[int, dict] = {}
        for (u, lo), frac in rest.items():
            if lo == b:
                why.setdefault(u, {})["rests"] = frac
        for a, mm in prober.moves_with(b).items():
            why.setdefault(a, {})["moves_mm"] = mm
        graph[b] = why

    if target is None:
        for b in sorted(world.present):
            fill(b)
    else:
        todo = [target]
        while todo:
            b = todo.pop()
            if b in graph:
                continue
            fill(b)
            todo.extend(a for a in graph[b] if a not in graph)
    return graph


def weight(why: dict) -> float:
    """How strong an edge is (to break a cycle at its weakest): weight carried, or displacement over the threshold."""
    return max(why.get("rests", 0.0), why.get("moves_mm", 0.0) / (10 * MOVE_MM))
