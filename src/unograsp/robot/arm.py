"""A UR5e beside the bin, as a kinematic check of top-down grasps (``--arm ur5e``).

The arm is built in MjSpec from the UR5e's published standard DH parameters
(capsule links), with the bin's walls and floor, and solved with ``mink``
(1.3.0, ``daqp``). A grasp is kept only when both its pre-grasp (10 cm up)
and its grasp pose are reachable with the tool pointing down and no arm link
touches the bin. The jaw itself still moves on its floating base: the arm
decides which grasps a UR5e could make, it does not drive them; it is parked
out of the camera's view (its home pose is beside the bin) at every
observation, so the observation never shows it.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from unograsp.errors import require

# UR5e, standard DH (metres, radians).
DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
BASE_POS = (-0.48, 0.0, 0.0)  # beside the bin's -x wall
TOOL_LENGTH = 0.16  # flange to fingertips of a 2F-85 with its coupling
HOME = (np.pi, -1.9, 1.9, -1.57, -1.57, 0.0)  # joint 1 turned to face the bin (+x)
LINK_RADIUS = 0.035


def _quat_x(angle: float) -> list[float]:
    return [float(np.cos(angle / 2)), float(np.sin(angle / 2)), 0.0, 0.0]


def build_arm_spec(bin_spec):
    """MjSpec of the UR5e (6 hinges, capsule links, a ``tool`` site at the fingertips) and the bin."""
    from unograsp.sim.gl import mujoco_module

    mujoco = mujoco_module()
    spec = mujoco.MjSpec()
    spec.compiler.degree = False  # joint ranges below are radians
    wb = spec.worldbody
    box = mujoco.mjtGeom.mjGEOM_BOX
    b = bin_spec
    hz, cz = (b.wall_height + b.floor) / 2, (b.wall_height - b.floor) / 2
    for name, size, pos in (
        ("bin_floor", [b.half_x + b.wall, b.half_y + b.wall, b.floor / 2], [0, 0, -b.floor / 2]),
        ("bin_wall_xp", [b.wall / 2, b.half_y + b.wall, hz], [b.half_x + b.wall / 2, 0, cz]),
        ("bin_wall_xn", [b.wall / 2, b.half_y + b.wall, hz], [-b.half_x - b.wall / 2, 0, cz]),
        ("bin_wall_yp", [b.half_x, b.wall / 2, hz], [0, b.half_y + b.wall / 2, cz]),
        ("bin_wall_yn", [b.half_x, b.wall / 2, hz], [0, -b.half_y - b.wall / 2, cz])):
        wb.add_geom(name=name, type=box, size=size, pos=pos, contype=1, conaffinity=2)
    parent = wb.add_body(name="ur_base", pos=list(BASE_POS))
    for i in range(6):
        body = parent.add_body(name=f"ur_link{i + 1}")
        body.add_joint(name=f"ur_joint{i + 1}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=[-2 * np.pi, 2 * np.pi])
        a, d = DH_A[i], DH_D[i]
        if abs(a) + abs(d) > 1e-9:
            # Links 1-3 are mounting geometry at the base: only the forearm and wrist can hit the bin.
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, a, 0, d], size=[LINK_RADIUS, 0, 0],
                          contype=2 if i >= 2 else 0, conaffinity=1 if i >= 2 else 0, mass=1.0)
        frame = body.add_body(name=f"ur_dh{i + 1}", pos=[a, 0, d], quat=_quat_x(DH_ALPHA[i]))
        parent = frame
    parent.add_site(name="tool", pos=[0, 0, TOOL_LENGTH])
    return spec


@lru_cache(maxsize=2)
def _model(bin_key: tuple):
    from unograsp.sim.layout import BinSpec

    return build_arm_spec(BinSpec(*bin_key)).compile()


def reachable(bin_spec, x: float, y: float, z_tip: float, yaw: float, iters: int = 60) -> tuple[bool, str]:
    """Whether a UR5e reaches the grasp (tool down, closing direction ``yaw``) and its pre-grasp without
    touching the bin; (ok, why not)."""
    from unograsp.sim.gl import mujoco_module

    mujoco = mujoco_module()  # before mink, which imports MuJoCo itself
    mink = require("mink", "robot")
    model = _model((bin_spec.half_x, bin_spec.half_y, bin_spec.wall_height, bin_spec.wall, bin_spec.floor))
    cfg = mink.Configuration(model, np.array(HOME, dtype=float))
    task = mink.FrameTask("tool", "site", position_cost=1.0, orientation_cost=0.5)
    # Tool z along world -z (pointing down), tool x along the closing direction.
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    for z in (z_tip + 0.10, z_tip):
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), np.array([x, y, z]))
        task.set_target(target)
        for _ in range(iters):
            vel = mink.solve_ik(cfg, [task], 0.05, "daqp", damping=1e-3)
            cfg.integrate_inplace(vel, 0.05)
        err = task.compute_error(cfg)
        if np.linalg.norm(err[:3]) > 0.003 or np.linalg.norm(err[3:]) > 0.03:
            return False, f"unreachable at z {z:.3f} (error {np.linalg.norm(err[:3]) * 1000:.0f} mm)"
        data = cfg.data
        mujoco.mj_forward(model, data)
        if data.ncon:
            return False, "an arm link would touch the bin"
    return True, ""
