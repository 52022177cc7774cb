"""``--arm ur5e``: the grasp executor's jaw on a UR5e, built from its published DH parameters.

The arm is six capsule links on hinge joints (UR5e limits, position servos,
gravity compensated) mounted beside the bin, with the floating executor's
jaw (:func:`unograsp.robot.grasp.add_jaw_hand`) on its flange. Inverse
kinematics is ``mink`` on a separate arm-only model with the same chain.
Before a grasp runs, IK must reach the approach (10 cm above), pre-grasp
(5 cm above), grasp and lift (20 cm above) poses, and the joint-space path
from the parked arm over a ready pose to the top of that vertical line and
down it must not touch the bin
(MuJoCo contacts between arm geoms and bin geoms, on a scratch copy of the
state); otherwise the candidate fails as "unreachable" or "arm collides with
the bin" and the next one is tried. The transit from the parked pose to the
approach pose is checked but not simulated (the arm is put there, as the
floating jaw is); everything from the approach on is physics. Before every
observation the arm is parked upright on its side of the bin, outside the
top camera's view.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from unograsp.errors import UsageError, install_hint
from unograsp.robot.grasp import FINGER_L, STROKE_M, _Jaw, _attempt, add_jaw_hand

# UR5e (Universal Robots' published DH table): link lengths a, offsets d (metres), twists alpha.
DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
LIMITS = ((-2 * np.pi, 2 * np.pi),) * 2 + ((-np.pi, np.pi),) + ((-2 * np.pi, 2 * np.pi),) * 3  # elbow: ±180°
TORQUE_NM = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
LINK_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
LINK_RADIUS = (0.06, 0.055, 0.045, 0.04, 0.04, 0.035)
JOINTS = tuple(f"ur5e_joint{i}" for i in range(1, 7))
BASE_POS = (0.0, -0.42, 0.0)  # beside the bin's long side, outside the top camera's view
# Flange to the palm's underside: a coupling that makes flange-to-fingertip 15 cm, about the 2F-85's length,
# so that the wrist stays well above what the fingers reach for (the coupling itself can still meet a wall).
TOOL_OFFSET = 0.10
PALM_T = 0.016  # the jaw's palm thickness (grasp.add_jaw_hand)
KP, ARMATURE = 3000.0, 0.2
# Upright, turned away from the bin: every link is outside the top camera's frustum.
PARK_Q = (np.pi / 2, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0)
# Tool pointing down 30 cm above the bin centre: the IK seed (and its posture) keeps the elbow up.
READY_Q = (-1.894, -1.773, 1.977, -1.774, -1.571, -0.323)  # the tool at (0, 0, 0.30), yaw 0
POS_TOL_M, ROT_TOL_RAD = 1e-3, 1e-2
APPROACH_M, PREGRASP_M, LIFT_M = 0.10, 0.05, 0.20
BIN_GEOMS = ("ground", "bin_floor", "bin_wall_xp", "bin_wall_xn", "bin_wall_yp", "bin_wall_yn")


def require_mink():
    """The ``mink`` module, or one clear error naming the extra that installs it."""
    from unograsp.sim.gl import mujoco_module

    mujoco_module()  # mink imports mujoco: the GL backend must be chosen before that first import
    try:
        import mink
        import qpsolvers

        if "daqp" not in qpsolvers.available_solvers:
            raise ImportError("qpsolvers has no daqp")
    except ImportError as e:
        raise UsageError(f"--arm ur5e needs mink and qpsolvers[daqp] ({e}); install the robot extra: "
                         + install_hint("robot")) from None
    return mink


def _quat_x(angle: float) -> list[float]:
    return [float(np.cos(angle / 2)), float(np.sin(angle / 2)), 0.0, 0.0]


def dh_forward(q) -> np.ndarray:
    """The flange's 4x4 pose in the arm base frame from the DH table (standard convention)."""
    T = np.eye(4)
    for th, a, d, al in zip(q, DH_A, DH_D, DH_ALPHA):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d],
                          [0, 0, 0, 1]])
    return T


def _add_chain(parent, mujoco, collide: bool, degree: bool):
    """Base, six links and the tool body (the palm's underside, z along the approach); returns the tool body.

    Body ``ur5e_link{i}`` sits at DH frame i-1 and turns about its z; its child
    is offset by (a_i, 0, d_i) and twisted by alpha_i about x, so the chain is
    the DH product joint by joint. Each link is one capsule along that offset.
    ``degree``: the spec's compiler reads joint ranges in degrees (MjSpec's default).
    """
    unit = 180.0 / np.pi if degree else 1.0
    cap = mujoco.mjtGeom.mjGEOM_CAPSULE
    # Arm geoms touch objects and the bin (contype 2 meets their conaffinity 1) but never each other.
    kind = dict(contype=2, conaffinity=1) if collide else dict(contype=0, conaffinity=0)
    base = parent.add_body(name="ur5e_base", pos=list(BASE_POS))
    base.add_geom(name="ur5e_base_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.075, 0.045], pos=[0, 0, 0.045],
                  rgba=[0.5, 0.55, 0.6, 1], group=1, contype=0, conaffinity=0)
    body = base
    for i in range(6):
        body = body.add_body(name=f"ur5e_link{i + 1}", gravcomp=1.0,
                             **({} if i == 0 else {"pos": [DH_A[i - 1], 0, DH_D[i - 1]],
                                                   "quat": _quat_x(DH_ALPHA[i - 1])}))
        body.add_joint(name=JOINTS[i], type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=[v * unit for v in LIMITS[i]],
                       armature=ARMATURE, damping=[5.0, 0, 0])
        body.add_geom(name=f"ur5e_link{i + 1}_geom", type=cap, size=[LINK_RADIUS[i], 0, 0],
                      fromto=[0, 0, 0, DH_A[i], 0, DH_D[i]], mass=LINK_MASS[i], rgba=[0.55, 0.6, 0.65, 1],
                      group=1, **kind)
    flange = body.add_body(name="ur5e_flange", pos=[DH_A[5], 0, DH_D[5]], quat=_quat_x(DH_ALPHA[5]))
    # The jaw's fingers hang along its -z; the flange's z points out of the wrist: turn half a turn about x.
    tool = flange.add_body(name="ur5e_tool", pos=[0, 0, TOOL_OFFSET], quat=[0, 1, 0, 0], gravcomp=1.0)
    tool.add_geom(name="ur5e_coupling", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[0.035, (TOOL_OFFSET - PALM_T) / 2], pos=[0, 0, (TOOL_OFFSET + PALM_T) / 2], mass=0.3,
                  rgba=[0.2, 0.2, 0.22, 1], group=1, **kind)
    tool.add_site(name="ur5e_tool_site", size=[0.005, 0.005, 0.005], group=4)
    return tool


def add_arm(spec, mujoco, ids) -> None:
    """The UR5e with the jaw on its flange and a position servo per joint (a ``World`` extra)."""
    tool = _add_chain(spec.worldbody, mujoco, collide=True, degree=bool(spec.compiler.degree))
    add_jaw_hand(spec, mujoco, tool)
    for i, name in enumerate(JOINTS):
        act = spec.add_actuator(name=f"{name}_servo", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=KP, dampratio=1.0)
        act.ctrlrange = list(LIMITS[i])
        act.forcerange = [-TORQUE_NM[i], TORQUE_NM[i]]
        act.forcelimited = 1


class ArmIK:
    """Inverse kinematics of the tool site with mink on an arm-only model (the same chain, no jaw)."""

    def __init__(self):
        from unograsp.sim.gl import mujoco_module

        mink = self.mink = require_mink()
        mujoco = mujoco_module()
        spec = mujoco.MjSpec()
        _add_chain(spec.worldbody, mujoco, collide=False, degree=bool(spec.compiler.degree))
        self.model = spec.compile()
        self.config = mink.Configuration(self.model)
        self.task = mink.FrameTask("ur5e_tool_site", "site", position_cost=1.0, orientation_cost=0.5,
                                   lm_damping=1e-3)
        self.posture = mink.PostureTask(self.model, cost=1e-3)
        self.posture.set_target(np.asarray(READY_Q))
        self.limits = [mink.ConfigurationLimit(self.model)]

    def solve(self, pos, yaw: float, seed, iterations: int = 60) -> tuple[np.ndarray, float, float]:
        """Joint angles putting the tool at ``pos`` pointing down, turned ``yaw`` about z; (q, position error m,
        orientation error rad). The joint limits hold throughout (mink's configuration limit)."""
        mink = self.mink
        quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        self.task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3(quat), np.asarray(pos, float)))
        self.config.update(np.asarray(seed, dtype=float))
        for _ in range(iterations):
            err = self.task.compute_error(self.config)
            if np.linalg.norm(err[:3]) < 0.1 * POS_TOL_M and np.linalg.norm(err[3:]) < 0.1 * ROT_TOL_RAD:
                break
            v = mink.solve_ik(self.config, [self.task, self.posture], 1.0, "daqp", damping=1e-4, limits=self.limits)
            self.config.integrate_inplace(v, 1.0)
        err = self.task.compute_error(self.config)
        return self.config.q.copy(), float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))


class Unplannable(Exception):
    """This candidate cannot be executed by the arm; the message is the Outcome's reason."""


_IK: dict = {}


def arm_ik() -> ArmIK:
    if "ik" not in _IK:  # one per process: building it compiles a model
        _IK["ik"] = ArmIK()
    return _IK["ik"]


class ArmHand(_Jaw):
    """The jaw on the UR5e's flange: :func:`unograsp.robot.grasp.grasp` drives it like the floating jaw.

    ``place`` plans the whole grasp (IK for approach, pre-grasp, grasp and
    lift; the bin-collision check of the path) and raises :class:`Unplannable`
    when it cannot; ``move`` follows the planned vertical line with the joint
    servos.
    """

    def __init__(self, world):
        m, mj = world.model, world.mujoco
        self._find_fingers(world)
        self.ik = arm_ik()
        jid = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, n) for n in JOINTS]
        self.arm_q = np.array([m.jnt_qposadr[j] for j in jid])
        self.arm_v = np.array([m.jnt_dofadr[j] for j in jid])
        self.arm_act = np.array([mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, f"{n}_servo") for n in JOINTS])
        base = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "ur5e_base")
        arm_bodies = {b for b in range(m.nbody) if self._descends(m, b, base)}
        self.drawn_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in arm_bodies]
        self.arm_geoms = {g for g in self.drawn_geoms if m.geom_contype[g]}  # those that can touch the bin
        self.bin_geoms = {mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, n) for n in BIN_GEOMS} - {-1}
        self.site = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, "ur5e_tool_site")
        self.line = None  # (tool z values, joint angles) of the planned vertical line

    @staticmethod
    def _descends(m, b: int, root: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = m.body_parentid[b]
        return False

    # ------------------------------------------------------------ planning
    def plan(self, x: float, y: float, z_start: float, yaw: float,
             travel: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The joint path of a vertical line from ``z_start - APPROACH_M`` (the grasp) to the lift height.

        ``travel``: each finger's closing travel from fully open, as it will be on the way down (the pre-shape).

        Both jaw orientations (yaw and yaw + 180°) are tried; the one nearer the
        ready pose wins.

        Raises:
            Unplannable: "unreachable" (IK error above 1 mm / 0.01 rad, or the
                joint limits) or "arm collides with the bin".
        """
        z_grasp = z_start - APPROACH_M
        zs = np.round(np.arange(z_grasp, z_grasp + LIFT_M + 1e-9, 0.01), 6)
        must = {round(z_grasp, 6), round(z_grasp + PREGRASP_M, 6), round(z_start, 6), round(z_grasp + LIFT_M, 6)}
        zs = np.array(sorted(set(zs.tolist()) | must))
        best, why = None, "unreachable"
        for turn in (yaw, yaw + np.pi if yaw < 0 else yaw - np.pi):
            qs, seed, ok = [], np.asarray(READY_Q), True
            for z in zs[::-1]:  # from above: each solution seeds the next, one continuous branch
                q, pe, re = self.ik.solve((x, y, z), turn, seed)
                if pe > POS_TOL_M or re > ROT_TOL_RAD or not self._within_limits(q):
                    ok = False
                    break
                qs.append(q)
                seed = q
            if not ok:
                continue
            path = np.array(qs[::-1])
            # Over the ready pose to the top of the line (the lift height, the fingertips above the walls), then
            # straight down it: an arm coming in sideways low would sweep the fingers through a wall.
            if self._collides(np.vstack([self._transit(path[-1]), path[::-1]]), travel):
                why = "arm collides with the bin"
                continue
            cost = float(np.abs(path[-1] - np.asarray(READY_Q)).sum())
            if best is None or cost < best[0]:
                best = (cost, path)
        if best is None:
            raise Unplannable(why)
        return zs, best[1]

    @staticmethod
    def _within_limits(q) -> bool:
        return all(lo - 1e-6 <= v <= hi + 1e-6 for v, (lo, hi) in zip(q, LIMITS))

    @staticmethod
    def _transit(q_to, n: int = 12) -> np.ndarray:
        """From the parked pose over the ready pose (high above the bin) to ``q_to``, linear in joint space."""
        a = np.linspace(0.0, 1.0, n)[:, None]
        park, ready = np.asarray(PARK_Q), np.asarray(READY_Q)
        return np.vstack([(1 - a) * park + a * ready, (1 - a) * ready + a * np.asarray(q_to)])

    def _collides(self, path: np.ndarray, travel: float) -> bool:
        """Whether any arm or finger geom touches a bin geom at any configuration of ``path`` (objects as now)."""
        mj, m = self.world.mujoco, self.world.model
        scratch = mj.MjData(m)
        mj.mj_copyData(scratch, m, self.world.data)
        scratch.qpos[self.q] = travel
        for q in path:
            scratch.qpos[self.arm_q] = q
            mj.mj_fwdPosition(m, scratch)
            for k in range(scratch.ncon):
                g1, g2 = int(scratch.contact.geom[k, 0]), int(scratch.contact.geom[k, 1])
                if (g1 in self.arm_geoms and g2 in self.bin_geoms) or (g2 in self.arm_geoms and g1 in self.bin_geoms):
                    return True
        return False

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool site's world position and 3x3 orientation now."""
        d = self.world.data
        return d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy()

    # ------------------------------------------------------------ what grasp() calls
    def _set_arm(self, q, travel: float) -> None:
        d = self.world.data
        d.qpos[self.arm_q], d.qvel[self.arm_v], d.ctrl[self.arm_act] = q, 0.0, q
        for qa, va in zip(self.q, self.v):
            d.qpos[qa], d.qvel[va] = travel, 0.0
        d.ctrl[self.act] = travel
        self.world.mujoco.mj_forward(self.world.model, d)

    def place(self, pos, yaw: float, opening: float) -> None:
        """Plan the grasp below ``pos`` and put the arm at its start (the approach pose), jaw open to ``opening``."""
        travel = max(0.0, (STROKE_M - opening) / 2)
        zs, path = self.plan(float(pos[0]), float(pos[1]), float(pos[2]), yaw, travel)
        self.line = (zs, path)
        self.z_cmd = float(pos[2])
        self._set_arm(self._q_at(self.z_cmd), travel)

    def _q_at(self, z: float) -> np.ndarray:
        zs, path = self.line
        return np.array([np.interp(z, zs, path[:, j]) for j in range(6)])

    def move(self, delta_z: float, seconds: float, ctrl: float | None = None, on_chunk=None) -> None:
        w, d = self.world, self.world.data
        n = max(1, int(round(seconds / w.model.opt.timestep)))
        z0, c0 = self.z_cmd, float(d.ctrl[self.act])
        for k in range(0, n, 5):
            a = min(1.0, (k + 5) / n)
            if self.line is not None:  # no plan (nothing reachable): the arm holds still
                d.ctrl[self.arm_act] = self._q_at(z0 + delta_z * a)
            if ctrl is not None:
                d.ctrl[self.act] = c0 + (ctrl - c0) * a
            w.mujoco.mj_step(w.model, d, nstep=5)
            if on_chunk is not None:
                on_chunk()
        self.z_cmd = z0 + delta_z

    def attempt(self, oid: int, cands, on_chunk) -> tuple[bool, str | None]:
        """The best candidate the arm can reach without touching the bin; its reason when none can."""
        reason = None
        for c in cands:
            try:
                return _attempt(self.world, self, oid, c, on_chunk)
            except Unplannable as e:
                reason = reason or str(e)
        return False, reason

    def pixels_in_view(self, renderer, camera: str) -> int:
        """How many pixels of ``camera``'s image show the arm or its jaw as it is now (a render, not a guess)."""
        w, mj = self.world, self.world.mujoco
        if getattr(renderer, "_model", None) is not w.model:
            renderer.set_model(w.model)
        mark = np.zeros(w.model.ngeom, dtype=np.int32)
        mark[self.drawn_geoms] = 1
        mj.mj_forward(w.model, w.data)
        rv = renderer.render(w.data, mj.mj_name2id(w.model, mj.mjtObj.mjOBJ_CAMERA, camera), w.cams[camera], mark, {})
        return int((rv.instance_map == 1).sum())

    def park(self) -> None:
        """Upright beside the bin, out of the camera's view, jaw open."""
        self.line = None
        self._set_arm(np.asarray(PARK_Q), 0.0)


@lru_cache(maxsize=2)
def _bare_hand(bin_key: tuple) -> ArmHand:
    from unograsp.sim.layout import BinSpec
    from unograsp.sim.world import World

    w = World([], BinSpec(*bin_key), [], 16, 16, shadows=False, extras=lambda spec, mj: add_arm(spec, mj, []))
    hand = ArmHand(w)
    hand.park()
    return hand


def reachable(bin_spec, x: float, y: float, z_tip: float, yaw: float, opening: float = STROKE_M) -> tuple[bool, str]:
    """Whether the UR5e can make a top-down grasp (fingertips at ``z_tip``, closing along ``yaw``, the jaw open
    to ``opening``) in an empty bin: the same plan and checks as :meth:`ArmHand.plan`; (ok, the reason when not)."""
    b = bin_spec
    hand = _bare_hand((b.half_x, b.half_y, b.wall_height, b.wall, b.floor))
    try:
        hand.plan(x, y, z_tip + FINGER_L + APPROACH_M, yaw, max(0.0, (STROKE_M - opening) / 2))
    except Unplannable as e:
        return False, str(e)
    return True, ""
