"""The ``lift`` executor: weld the chosen object to a mocap body and raise it 25 cm in 1 s.

It isolates the reasoning from grasp quality: the object always comes up,
and what it does to the others is measured, the largest displacement of any
other object during the lift and after everything settled again. Lifting an
object that holds others up moves them a lot; lifting a free one barely
moves anything.
"""

from __future__ import annotations

import numpy as np

from unograsp.robot.interface import Outcome
from unograsp.robot.rig import MOCAP
from unograsp.robot.rig import WELD_DATA as _WELD_DATA
from unograsp.robot.rig import mocap_ids as _ids

LIFT_HEIGHT_M = 0.25
LIFT_SECONDS = 1.0
HOLD_SECONDS = 0.3
SETTLE_SECONDS = 1.5  # at most; settling ends once the bin is at rest
MIN_SETTLE_SECONDS = 0.3
CHUNK = 5  # physics steps between mocap updates and displacement samples
DISPLACED_MM = 1.0  # the least peak displacement an outcome lists per object (below it: creep)


def add_lift_rig(spec, mujoco, ids: list[int]) -> None:
    """A mocap body far above the bin and one inactive weld per object (switched on to lift it)."""
    body = spec.worldbody.add_body(name=MOCAP, pos=[0, 0, 3.0], mocap=True)
    body.add_site(name=f"{MOCAP}_site", size=[0.005, 0.005, 0.005], group=4)
    for i in ids:
        eq = spec.add_equality(name=f"lift_weld{i}", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                               name1=MOCAP, name2=f"obj{i}", active=False)
        eq.data[:11] = _WELD_DATA


def drop_escaped(world, keep: set[int]) -> list[int]:
    """Park the objects that left the bin (dragged out with the pick); return their ids."""
    out = [i for i in sorted(world.present) if i not in keep and not world.in_bin(i)]
    for i in out:
        world.remove(i)
    return out


def _speeds_at_rest(world, data, ids: list[int]) -> bool:
    """Whether every listed object moves slower than the settle thresholds (linear, angular)."""
    from unograsp.sim.physics import SettleConfig

    if not ids:
        return True
    cfg = SettleConfig()
    v = np.stack([data.qvel[world.objs.vadr[i]:world.objs.vadr[i] + 6] for i in ids])
    return bool(np.linalg.norm(v[:, :3], axis=1).max() < cfg.rest_lin and np.linalg.norm(v[:, 3:], axis=1).max()
                < cfg.rest_ang)


class _Baseline:
    """The do-nothing run of one state: every present object's position after each chunk, stepped on demand.

    Every lift from the same state (the extraction truth probes each object, then the loop may execute one)
    compares against the same do-nothing run, so it is stepped once and kept: the numbers are those a copy
    stepped beside each lift would give (the copy has its own data; objects present at the state keep their
    weight, whatever the lift has taken out since).
    """

    def __init__(self, world):
        self.mujoco, self.model = world.mujoco, world.model
        self.data = world.mujoco.MjData(world.model)
        world.mujoco.mj_copyData(self.data, world.model, world.data)  # the warm start too
        self.ids = sorted(world.present)
        self.bodies = [world.objs.body[i] for i in self.ids]
        self.rows: list[np.ndarray] = []

    def at(self, k: int) -> np.ndarray:
        """Positions (in ``ids`` order) after chunk ``k`` (0-based)."""
        m = self.model
        while len(self.rows) <= k:
            g = m.body_gravcomp[self.bodies].copy()
            m.body_gravcomp[self.bodies] = 0.0  # the model is shared: a lifted object was weightless after
            self.mujoco.mj_step(m, self.data, nstep=CHUNK)
            m.body_gravcomp[self.bodies] = g
            self.rows.append(self.data.xpos[self.bodies].copy())
        return self.rows[k]


def _baseline(world) -> _Baseline:
    """The do-nothing run of the world's current state, kept while the state is the last one asked about."""
    key = (world.state().integration.tobytes(), frozenset(world.present))
    hit = getattr(world, "_lift_baseline", None)
    if hit is None or hit[0] != key:
        hit = (key, _Baseline(world))
        world._lift_baseline = hit
    return hit[1]


def _lockstep(world, oid: int, others: list[int], height: float, seconds: float,
              frames=None, hand=None, before: tuple | None = None) -> tuple[np.ndarray, float, float]:
    """The lift against the do-nothing run of the bin (:class:`_Baseline`); (each other's peak gap in mm,
    rise, the largest gap at the end).

    The settling phase ends when the lifted bin is at rest (after ``MIN_SETTLE_SECONDS``), or after
    ``SETTLE_SECONDS``: the gap is always measured at equal time. ``hand``: a jaw already closed on ``oid``
    (the grasp executor's extraction, :func:`unograsp.robot.grasp.extraction`): it rises with the object and
    is parked when the object is taken out. ``before``: (the do-nothing run of the state before anything
    moved, chunks stepped since, each other's peak gap so far) when something moved before the lift (the
    jaw's approach and closing): the lift goes on against the same run, not one of the moved state.
    """
    mujoco, m, d = world.mujoco, world.model, world.data
    _, mid = _ids(world)
    eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"lift_weld{oid}")
    body = world.objs.body[oid]
    base, k0, peak = before if before is not None else (_baseline(world), 0, np.zeros(len(others)))
    cols = [base.ids.index(i) for i in others]
    z0 = float(d.xpos[body][2])
    d.mocap_pos[mid] = d.xpos[body]
    d.mocap_quat[mid] = d.xquat[body]
    m.eq_data[eq, :11] = _WELD_DATA
    d.eq_active[eq] = 1
    start = d.mocap_pos[mid].copy()
    hand_start = None if hand is None else d.mocap_pos[hand.mid].copy()
    dt = m.opt.timestep
    n_lift = max(1, int(round(seconds / dt)))
    n_hold = int(round(HOLD_SECONDS / dt))
    n_settle = int(round(SETTLE_SECONDS / dt))
    n_min = n_lift + n_hold + int(round(MIN_SETTLE_SECONDS / dt))
    bodies = [world.objs.body[i] for i in others]
    last, risen, removed = 0.0, 0.0, False
    for k in range(0, n_lift + n_hold + n_settle, CHUNK):
        if k < n_lift:
            up = (0.0, 0.0, height * min(1.0, (k + CHUNK) / n_lift))
            d.mocap_pos[mid] = start + up
            if hand is not None:
                d.mocap_pos[hand.mid] = hand_start + up
        if n_lift + n_hold <= k and not removed:  # done holding: take it out of the bin
            risen = float(d.xpos[body][2]) - z0
            d.eq_active[eq] = 0
            d.mocap_pos[mid] = (0.0, 0.0, 3.0)
            if hand is not None:
                hand.park()
            world.remove(oid)
            removed = True
        mujoco.mj_step(m, d, nstep=CHUNK)
        if frames is not None:
            frames()  # reads the state between chunks (robot.film), never steps
        if bodies:
            gap = np.linalg.norm(d.xpos[bodies] - base.at(k0 + k // CHUNK)[cols], axis=1) * 1000.0
            np.maximum(peak, gap, out=peak)
            last = float(gap.max())
        if k + CHUNK >= n_min and _speeds_at_rest(world, d, [i for i in others if i in world.present]):
            break
    return peak, risen, last


def lift(world, oid: int, height: float = LIFT_HEIGHT_M, seconds: float = LIFT_SECONDS, frames=None,
         hand=None, before: tuple | None = None) -> Outcome:
    """Weld-lift ``oid`` its whole path up and take it out of the bin; every other object's displacement is
    measured against doing nothing (``Outcome.displaced_mm``, peak per object).

    The lift itself refuses nothing: whether an object may come out (or is
    "pinned") is the validating truth's answer, asked by the loop before it
    executes (:func:`unograsp.robot.truths.refusal`); under the extraction
    truth that answer *is* this lift, run from a scratch copy of the state.

    Piles of primitives still creep after settling, so a plain before/after
    difference would blame the lift for motion that happens anyway: a copy
    of the bin runs beside the lift without the weld, and each object's
    displacement is its distance from where it would be; settling stops once
    the bin is at rest (0.3 to 1.5 s). ``frames``: called after every chunk (``robot run --animate``).
    ``hand`` and ``before``: a jaw closed on the object that rises with it, and what moved before
    (:func:`_lockstep`; the grasp executor's extraction).
    """
    others = [i for i in sorted(world.present) if i != oid]
    peak, risen, last = _lockstep(world, oid, others, height, seconds, frames, hand, before)
    dragged = drop_escaped(world, keep=set())
    ok = risen >= 0.10
    moved = {i: round(float(mm), 2) for i, mm in zip(others, peak) if mm > DISPLACED_MM}
    return Outcome(ok, oid, removed=[oid] + dragged, dropped=dragged,
                   disturbance_max_mm=float(peak.max()) if len(peak) else 0.0, disturbance_settled_mm=last,
                   reason=None if ok else f"rose only {risen * 1000:.0f} mm", stage=None if ok else "slipped",
                   displaced_mm=moved)
