"""The lift rig's shared pieces: the mocap body that a welded object follows, and object positions.

Both the ``lift`` executor (:mod:`unograsp.robot.lift`) and the physics
truth's lift probes (:mod:`unograsp.robot.physical`) move objects with it;
they live here so that neither module imports the other's internals.
"""

from __future__ import annotations

import numpy as np

MOCAP = "lift_mocap"
WELD_DATA = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1]  # anchor, relative pose (identity), torque scale


def mocap_ids(world) -> tuple[int, int]:
    """(body id, mocap id) of the rig's mocap body."""
    mujoco = world.mujoco
    b = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, MOCAP)
    return b, int(world.model.body_mocapid[b])


def positions_array(world, ids: list[int]) -> np.ndarray:
    """World positions (N x 3) of the objects ``ids``."""
    b = [world.objs.body[i] for i in ids]
    return world.data.xpos[b].copy() if b else np.zeros((0, 3))
