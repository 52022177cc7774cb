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

MOCAP = "lift_mocap"
LIFT_HEIGHT_M = 0.25
LIFT_SECONDS = 1.0
HOLD_SECONDS = 0.3
SETTLE_SECONDS = 1.5
CHUNK = 5  # physics steps between mocap updates and displacement samples
_WELD_DATA = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1]  # anchor, relative pose (identity), torque scale


def add_lift_rig(spec, mujoco, ids: list[int]) -> None:
    """A mocap body far above the bin and one inactive weld per object (switched on to lift it)."""
    body = spec.worldbody.add_body(name=MOCAP, pos=[0, 0, 3.0], mocap=True)
    body.add_site(name=f"{MOCAP}_site", size=[0.005, 0.005, 0.005], group=4)
    for i in ids:
        eq = spec.add_equality(name=f"lift_weld{i}", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                               name1=MOCAP, name2=f"obj{i}", active=False)
        eq.data[:11] = _WELD_DATA


def _ids(world) -> tuple[int, int]:
    mujoco = world.mujoco
    b = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, MOCAP)
    return b, int(world.model.body_mocapid[b])


def positions_array(world, ids: list[int]) -> np.ndarray:
    b = [world.objs.body[i] for i in ids]
    return world.data.xpos[b].copy() if b else np.zeros((0, 3))


def drop_escaped(world, keep: set[int]) -> list[int]:
    """Park the objects that left the bin (dragged out with the pick); return their ids."""
    out = [i for i in sorted(world.present) if i not in keep and not world.in_bin(i)]
    for i in out:
        world.remove(i)
    return out


def _rollout(world, oid: int, others: list[int], act: bool, height: float, seconds: float) -> tuple[list, float]:
    """The lift schedule with the weld on (``act``) or off (the do-nothing baseline).

    Returns the other objects' positions after each chunk and how far ``oid`` rose.
    """
    mujoco, m, d = world.mujoco, world.model, world.data
    _, mid = _ids(world)
    eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"lift_weld{oid}")
    body = world.objs.body[oid]
    z0 = float(d.xpos[body][2])
    if act:
        d.mocap_pos[mid] = d.xpos[body]
        d.mocap_quat[mid] = d.xquat[body]
        m.eq_data[eq, :11] = _WELD_DATA
        d.eq_active[eq] = 1
    base = d.mocap_pos[mid].copy()
    dt = m.opt.timestep
    n_lift = max(1, int(round(seconds / dt)))
    n_hold = int(round(HOLD_SECONDS / dt))
    n_settle = int(round(SETTLE_SECONDS / dt))
    traj, risen = [], 0.0
    for k in range(0, n_lift + n_hold + n_settle, CHUNK):
        if act and k < n_lift:
            d.mocap_pos[mid] = base + (0.0, 0.0, height * min(1.0, (k + CHUNK) / n_lift))
        if act and n_lift + n_hold <= k < n_lift + n_hold + CHUNK:  # done holding: take it out of the bin
            risen = float(d.xpos[body][2]) - z0
            d.eq_active[eq] = 0
            d.mocap_pos[mid] = (0.0, 0.0, 3.0)
            world.remove(oid)
        mujoco.mj_step(m, d, nstep=CHUNK)
        traj.append(positions_array(world, others))
    return traj, risen


def lift(world, oid: int, height: float = LIFT_HEIGHT_M, seconds: float = LIFT_SECONDS) -> Outcome:
    """Weld-lift ``oid`` and take it out of the bin; the others' displacement is measured against doing nothing.

    A pinned object does not come up: when others rest on it, or lifting it
    alone a few cm moves another beyond :data:`unograsp.robot.physical.MOVE_MM`
    (:mod:`unograsp.robot.physical`), the lift fails ("pinned") and the bin
    stays as it was (a weld would otherwise pull anything out from under a pile).

    Piles of primitives still creep after settling, so a plain before/after
    difference would blame the lift for motion that happens anyway: the same
    schedule is first run without the weld, and each object's displacement is
    its distance from where it would have been.
    """
    from unograsp.robot.physical import Prober, rests_on

    on_it = sorted({u for (u, lo) in rests_on(world) if lo == oid})
    moved = {} if on_it else Prober(world).moves_with(oid)
    if on_it or moved:
        what = (f"{', '.join(map(str, on_it))} rest on it" if on_it
                else f"lifting it moves {', '.join(f'{a} ({mm:.0f} mm)' for a, mm in sorted(moved.items()))}")
        return Outcome(False, oid, reason=f"pinned: {what}", stage="pinned")
    others = [i for i in sorted(world.present) if i != oid]
    saved = world.state()
    baseline, _ = _rollout(world, oid, others, False, height, seconds)
    world.restore(saved)
    traj, risen = _rollout(world, oid, others, True, height, seconds)
    gaps = [np.linalg.norm(a - b, axis=1).max() * 1000.0 if len(others) else 0.0 for a, b in zip(traj, baseline)]
    dragged = drop_escaped(world, keep=set())
    ok = risen >= 0.10
    return Outcome(ok, oid, removed=[oid] + dragged, dropped=dragged, disturbance_max_mm=float(max(gaps, default=0.0)),
                   disturbance_settled_mm=float(gaps[-1]) if gaps else 0.0,
                   reason=None if ok else f"rose only {risen * 1000:.0f} mm", stage=None if ok else "slipped")
