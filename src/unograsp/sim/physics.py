"""Drop the objects into the bin in waves and let them settle.

Each wave is released from just above the current pile (drops from high up
tunnel through floors and walls), spread so its objects do not start
interpenetrating. A wave runs until every released object is at rest
(linear and angular speed under separate thresholds) or a time bound; then
the next wave comes. A scene fails, to be retried with another sub-seed, when
the state goes non-finite or explodes, or when an object ends outside the bin.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .builder import ObjectPlan
from .gl import mujoco_module
from .layout import BinSpec


class SceneFailure(RuntimeError):
    """A scene that cannot be kept (escape, explosion, NaN); retried with a fresh sub-seed."""


@dataclass(frozen=True)
class SettleConfig:
    """Rest thresholds and time bounds (seconds of simulated time)."""

    wave_rest_lin: float = 0.05  # m/s; a wave need not be perfectly still, the next one disturbs it anyway
    wave_rest_ang: float = 1.0   # rad/s
    rest_lin: float = 0.01
    rest_ang: float = 0.25
    wave_min_time: float = 0.2
    wave_max_time: float = 1.2
    final_max_time: float = 2.5
    chunk_steps: int = 10
    explode_speed: float = 25.0


@dataclass
class SettleResult:
    sim_time: float
    waves: int
    max_lin: float
    max_ang: float
    at_rest: bool


class _Objects:
    """Index bookkeeping for the free bodies of a model."""

    def __init__(self, model, plans: list[ObjectPlan], geoms: dict[int, np.ndarray]):
        mujoco = mujoco_module()
        self.ids = [p.id for p in plans]
        self.body = {p.id: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj{p.id}") for p in plans}
        jnt = {p.id: model.body_jntadr[self.body[p.id]] for p in plans}
        self.qadr = {i: model.jnt_qposadr[j] for i, j in jnt.items()}
        self.vadr = {i: model.jnt_dofadr[j] for i, j in jnt.items()}
        # Every geom of the object (collision parts too) bounds it for placement.
        self.all_geoms = {p.id: np.flatnonzero(model.body_rootid[model.geom_bodyid] == self.body[p.id]) for p in plans}
        self.visible = geoms


def world_aabb(model, data, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned world box (lo, hi) of a set of geoms from their local boxes."""
    if len(geoms) == 0:
        return np.zeros(3), np.zeros(3)
    c, h = model.geom_aabb[geoms, :3], model.geom_aabb[geoms, 3:]
    R = data.geom_xmat[geoms].reshape(-1, 3, 3)
    wc = data.geom_xpos[geoms] + np.einsum("gij,gj->gi", R, c)
    wh = np.einsum("gij,gj->gi", np.abs(R), h)
    return (wc - wh).min(0), (wc + wh).max(0)


def _speeds(data, objs: _Objects, ids: list[int]) -> tuple[float, float]:
    if not ids:
        return 0.0, 0.0
    v = np.stack([data.qvel[objs.vadr[i]:objs.vadr[i] + 6] for i in ids])
    return float(np.linalg.norm(v[:, :3], axis=1).max()), float(np.linalg.norm(v[:, 3:], axis=1).max())


def _place_wave(model, data, objs: _Objects, wave: list[ObjectPlan], bin_spec: BinSpec, pile_top: float,
                rng: np.random.Generator) -> None:
    mujoco = mujoco_module()
    placed: list[tuple[np.ndarray, np.ndarray]] = []  # world boxes of this wave so far
    for p in wave:
        q = objs.qadr[p.id]
        data.qpos[q:q + 3] = 0.0
        data.qpos[q + 3:q + 7] = p.quat
        mujoco.mj_kinematics(model, data)
        lo, hi = world_aabb(model, data, objs.all_geoms[p.id])
        margin = 0.004
        xr = (-bin_spec.half_x - lo[0] + margin, bin_spec.half_x - hi[0] - margin)
        yr = (-bin_spec.half_y - lo[1] + margin, bin_spec.half_y - hi[1] - margin)
        z = pile_top + 0.01 - lo[2]
        best = None
        for _ in range(12):
            x = rng.uniform(*xr) if xr[0] < xr[1] else 0.5 * (xr[0] + xr[1])
            y = rng.uniform(*yr) if yr[0] < yr[1] else 0.5 * (yr[0] + yr[1])
            blo, bhi = lo + (x, y, z), hi + (x, y, z)
            if not any(np.all(blo[:2] < h[:2]) and np.all(bhi[:2] > l[:2]) for l, h in placed):
                best = (x, y, z)
                break
        if best is None:  # no free spot at this height: start above the wave's highest object
            top = max(h[2] for _, h in placed)
            best = (x, y, top + 0.01 - lo[2])
        data.qpos[q:q + 3] = best
        data.qvel[objs.vadr[p.id]:objs.vadr[p.id] + 6] = 0.0
        placed.append((lo + best, hi + best))
        model.body_gravcomp[objs.body[p.id]] = 0.0


def _check_state(data, objs: _Objects, ids: list[int], cfg: SettleConfig) -> tuple[float, float]:
    """Raise SceneFailure on a NaN state or an explosion; else return the speeds (linear, angular)."""
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        raise SceneFailure("non-finite state (NaN)")
    lin, ang = _speeds(data, objs, ids)
    if lin > cfg.explode_speed or ang > 20 * cfg.explode_speed:
        raise SceneFailure(f"explosion (speed {lin:.1f} m/s)")
    return lin, ang


def _run(model, data, objs, ids, cfg, min_t, max_t, lin_thr, ang_thr) -> tuple[float, bool]:
    mujoco = mujoco_module()
    t = 0.0
    dt = model.opt.timestep * cfg.chunk_steps
    while t < max_t - 1e-9:
        mujoco.mj_step(model, data, nstep=cfg.chunk_steps)
        t += dt
        lin, ang = _check_state(data, objs, ids, cfg)
        if t >= min_t:
            if lin < lin_thr and ang < ang_thr:
                return t, True
    return t, False


def check_inside(model, data, objs: _Objects, bin_spec: BinSpec) -> None:
    """Raise SceneFailure when an object's visible box centre is outside the bin (an escape)."""
    for i in objs.ids:
        lo, hi = world_aabb(model, data, objs.visible[i])
        c = (lo + hi) / 2
        # The centre test is exact enough: rotated local boxes overstate the extent.
        if abs(c[0]) > bin_spec.half_x or abs(c[1]) > bin_spec.half_y or c[2] < 0.0:
            raise SceneFailure(f"object {i} escaped the bin (centre {np.round(c, 3).tolist()})")


def drop_and_settle(model, data, plans: list[ObjectPlan], geoms: dict[int, np.ndarray], bin_spec: BinSpec,
                    rng: np.random.Generator, cfg: SettleConfig = SettleConfig(),
                    after_settle: Callable[[object, object, dict[int, int]], None] | None = None) -> SettleResult:
    """Release the objects wave by wave and settle them; raise SceneFailure on a bad outcome.

    Args:
        after_settle: called as ``after_settle(model, data, qpos_address_by_id)``
            once everything has settled, before the final checks (fault
            injection uses it to force an escape).
    """
    mujoco = mujoco_module()
    objs = _Objects(model, plans, geoms)
    mujoco.mj_forward(model, data)
    waves = sorted({p.wave for p in plans})
    released: list[int] = []
    total = 0.0
    for w in waves:
        wave = [p for p in plans if p.wave == w]
        pile_top = max([world_aabb(model, data, objs.all_geoms[i])[1][2] for i in released] + [0.0])
        _place_wave(model, data, objs, wave, bin_spec, pile_top, rng)
        mujoco.mj_forward(model, data)
        released += [p.id for p in wave]
        t, _ = _run(model, data, objs, released, cfg, cfg.wave_min_time, cfg.wave_max_time,
                    cfg.wave_rest_lin, cfg.wave_rest_ang)
        total += t
    t, at_rest = _run(model, data, objs, released, cfg, 0.0, cfg.final_max_time, cfg.rest_lin, cfg.rest_ang)
    total += t
    if after_settle is not None:
        after_settle(model, data, dict(objs.qadr))
    mujoco.mj_forward(model, data)
    check_inside(model, data, objs, bin_spec)
    lin, ang = _speeds(data, objs, released)
    return SettleResult(round(total, 4), len(waves), lin, ang, at_rest)


def contacts_and_supports(model, data, geom_inst: np.ndarray, max_dist: float = 1e-3,
                          vertical: float = 0.5) -> tuple[list[tuple[int, int]], list[tuple[int, int]], set[int]]:
    """Object contacts, support relations and the objects resting on the bin, from mjData contacts.

    A contact whose normal is within ~60 degrees of vertical is a support: the
    object on the upper side rests on the other (MuJoCo's contact normal points
    from geom1 to geom2), provided the contact point lies below the upper
    object's centre of mass (a side touch high on a tall object is not support).

    Returns:
        contacts as sorted (a, b) with a < b; supports as sorted (upper, lower);
        the ids of objects resting on the bin floor.
    """
    n = data.ncon
    contacts, supports, on_bin = set(), set(), set()
    if n == 0:
        return [], [], on_bin
    geom = np.asarray(data.contact.geom[:n])
    normal_z = np.asarray(data.contact.frame[:n, 2])
    dist = np.asarray(data.contact.dist[:n])
    pos_z = np.asarray(data.contact.pos[:n, 2])
    com_z = data.xipos[model.body_rootid[model.geom_bodyid]][:, 2]
    for k in range(n):
        if dist[k] > max_dist:
            continue
        g1, g2 = int(geom[k, 0]), int(geom[k, 1])
        a, b = int(geom_inst[g1]), int(geom_inst[g2])
        if a == b:
            continue
        if a and b:
            contacts.add((min(a, b), max(a, b)))
        if abs(normal_z[k]) < vertical:
            continue
        upper, lower, gu = (b, a, g2) if normal_z[k] > 0 else (a, b, g1)
        if upper == 0 or pos_z[k] >= com_z[gu]:
            continue
        if lower == 0:
            on_bin.add(upper)
        else:
            supports.add((upper, lower))
    return sorted(contacts), sorted(supports), on_bin
