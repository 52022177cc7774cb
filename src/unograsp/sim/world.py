"""A live MuJoCo world rebuilt from a stored scene folder (the assets and poses of scene.json).

The generator writes each object's asset key, colour, size, mass and final
pose; :meth:`World.from_scene_dir` builds the same model with
:func:`~unograsp.sim.builder.build_spec` (objects in the same order, so the
same geoms), puts every object at its stored pose and renders the stored
cameras again. Removing an object parks it far outside every camera, floating
(gravity compensated), so ids stay stable for the whole episode.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from unograsp.scene import SceneInfo, SceneObject, read_scene_info

from .assets import Asset, primitive_assets, pybullet_assets
from .builder import ObjectPlan, build_spec, object_geoms, park_position
from .gl import mujoco_module
from .layout import BinSpec, CameraSpec
from .physics import SceneFailure, SettleConfig, _Objects, _run, contacts_and_supports
from .render import Renderer, RenderedView


@lru_cache(maxsize=4)
def asset_index(sources: tuple[str, ...]) -> dict[str, Asset]:
    """Asset key -> asset, for the given sources (household models are prepared once, cached)."""
    out: dict[str, Asset] = {}
    if "primitives" in sources:
        out.update({a.key: a for a in primitive_assets()})
    if "pybullet" in sources:
        out.update({a.key: a for a in pybullet_assets()})
    if "household" in sources:
        from .household import household_models

        out.update({m.asset.key: m.asset for m in household_models()})
    return out


def plans_from_objects(objects: Iterable[SceneObject]) -> list[ObjectPlan]:
    """Object plans from scene.json's objects (ordered by id, as the generator built them).

    Raises:
        UsageError: an asset that is not installed here (an asset is a name in the index, never a path).
    """
    from unograsp.errors import UsageError

    objects = sorted(objects, key=lambda o: o.id)
    index = asset_index(tuple(sorted({o.source for o in objects})))
    plans = []
    for o in objects:
        if o.asset not in index:
            raise UsageError(f"scene object {o.id}: asset {str(o.asset)[:80]!r} is not installed here (install the "
                             "package that holds it, or use scenes made on this machine)")
        plans.append(ObjectPlan(id=o.id, asset=index[o.asset], colour=o.colour, size=tuple(o.size or ()),
                                mass=o.mass, quat=o.quaternion))
    return plans


def camera_from_view(view: dict) -> CameraSpec:
    """The camera of a stored view (scene.json's view row): position, look direction, field of view."""
    pose = np.asarray(view["camera_pose"], dtype=np.float64)
    pos = pose[:3, 3]
    target = pos + pose[:3, 2]  # OpenCV z looks forward
    fovy = float(np.degrees(2 * np.arctan(0.5 * view["intrinsics"]["height"] / view["intrinsics"]["fy"])))
    return CameraSpec(view["meta"].get("camera", f"view{view['view_id']}"), tuple(pos), tuple(target), fovy)


@dataclass
class WorldState:
    """Everything a reset restores: MuJoCo's full integration state and who is parked.

    ``integration`` is ``mj_getState(..., mjSTATE_INTEGRATION)``: positions,
    velocities, actuator state, controls, mocap poses, weld switches, time and
    the solver's warm start (``qacc_warmstart``). Without the warm start a
    restored bin is not the bin it was: the first solver iterations differ,
    and a grasp from a "restored" state can end otherwise than from the live one.
    """

    integration: np.ndarray
    present: frozenset[int]


class World:
    """The bin, its objects and cameras as a live model; optional extra bodies (a gripper) from ``extras``.

    Args:
        plans: the objects. bin_spec, cams: the fixed geometry. width, height: image size.
        extras: called as ``extras(spec, mujoco)`` before compiling, to add bodies.
    """

    def __init__(self, plans: list[ObjectPlan], bin_spec: BinSpec, cams: list[CameraSpec], width: int,
                 height: int, shadows: bool = True, extras: Callable | None = None):
        mujoco = self.mujoco = mujoco_module()
        self.plans, self.bin_spec, self.cams = plans, bin_spec, {c.name: c for c in cams}
        self.width, self.height, self.shadows = width, height, shadows
        spec = build_spec(plans, bin_spec, cams, width, height, shadows)
        if extras is not None:
            extras(spec, mujoco)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.geoms, self.geom_inst = object_geoms(self.model, plans)
        self.objs = _Objects(self.model, plans, self.geoms)
        self.ids = [p.id for p in plans]
        self.present = set(self.ids)
        self._park = {p.id: park_position(k) for k, p in enumerate(plans)}
        for i in self.ids:
            self.model.body_gravcomp[self.objs.body[i]] = 0.0

    # ------------------------------------------------------------ building
    @classmethod
    def from_scene_dir(cls, directory: str | Path, extras: Callable | None = None,
                       shadows: bool | None = None) -> "World":
        """The world of a stored scene, every object at its stored pose.

        Raises:
            SceneFormatError: the folder's scene.json is missing or malformed (:func:`~unograsp.scene.read_scene_info`).
        """
        return cls.from_scene_info(read_scene_info(directory), extras=extras, shadows=shadows)

    @classmethod
    def from_scene_info(cls, info: SceneInfo, extras: Callable | None = None,
                        shadows: bool | None = None) -> "World":
        """The world of a scene already read (:func:`~unograsp.scene.read_scene_info`), every object at its pose."""
        cfg = info.config or {}
        b = info.meta.get("bin", {})
        half = b.get("inner_half_size", [BinSpec.half_x, BinSpec.half_y])
        bin_spec = BinSpec(half_x=half[0], half_y=half[1], wall_height=b.get("wall_height", BinSpec.wall_height))
        cams = [camera_from_view(v) for v in info.views]
        width, height = int(info.views[0]["intrinsics"]["width"]), int(info.views[0]["intrinsics"]["height"])
        world = cls(plans_from_objects(info.objects), bin_spec, cams, width, height,
                    shadows=cfg.get("shadows", True) if shadows is None else shadows, extras=extras)
        world.set_poses({o.id: (o.position, o.quaternion) for o in info.objects})
        return world

    # ------------------------------------------------------------ state
    def set_poses(self, poses: dict[int, tuple]) -> None:
        """Put objects at (position, quaternion) with zero velocity."""
        for oid, (pos, quat) in poses.items():
            q, v = self.objs.qadr[oid], self.objs.vadr[oid]
            self.data.qpos[q:q + 3] = pos
            self.data.qpos[q + 3:q + 7] = quat
            self.data.qvel[v:v + 6] = 0.0
        self.mujoco.mj_forward(self.model, self.data)

    def remove(self, oid: int) -> None:
        """Take an object out of the bin: parked far away, floating, out of every view."""
        q, v = self.objs.qadr[oid], self.objs.vadr[oid]
        self.data.qpos[q:q + 3] = self._park[oid]
        self.data.qvel[v:v + 6] = 0.0
        self.model.body_gravcomp[self.objs.body[oid]] = 1.0
        self.present.discard(oid)
        self.mujoco.mj_forward(self.model, self.data)

    def state(self) -> WorldState:
        mj = self.mujoco
        spec = mj.mjtState.mjSTATE_INTEGRATION
        buf = np.empty(mj.mj_stateSize(self.model, spec))
        mj.mj_getState(self.model, self.data, buf, spec)
        return WorldState(buf, frozenset(self.present))

    def restore(self, s: WorldState) -> None:
        """Back to a saved state exactly (the paper's operator putting everything back), warm start included."""
        mj, d = self.mujoco, self.data
        mj.mj_setState(self.model, d, s.integration, mj.mjtState.mjSTATE_INTEGRATION)
        self.present = set(s.present)
        for i in self.ids:
            self.model.body_gravcomp[self.objs.body[i]] = 0.0 if i in self.present else 1.0
        mj.mj_forward(self.model, d)

    def settle(self, max_time: float = 2.0, cfg: SettleConfig = SettleConfig()) -> tuple[float, bool]:
        """Run physics until the objects in the bin rest (or ``max_time``); (sim seconds, at rest).

        Raises:
            SceneFailure: the state exploded or went non-finite.
        """
        return _run(self.model, self.data, self.objs, sorted(self.present), cfg, 0.1, max_time,
                    cfg.rest_lin, cfg.rest_ang)

    def contacts_and_supports(self):
        return contacts_and_supports(self.model, self.data, self.geom_inst)

    def in_bin(self, oid: int) -> bool:
        """Whether an object's body centre is inside the bin's walls and above its floor."""
        x, y, z = self.data.xpos[self.objs.body[oid]]
        b = self.bin_spec
        return abs(x) <= b.half_x + 0.01 and abs(y) <= b.half_y + 0.01 and -0.01 <= z <= b.wall_height + 0.25

    # ------------------------------------------------------------ rendering
    def render(self, renderer: Renderer, camera: str = "top", rgb: bool = True, amodal: bool = True) -> RenderedView:
        """RGB, depth, visible instance map and amodal masks of the objects in the bin (``rgb``, ``amodal``:
        whether to render those; :meth:`Renderer.render`)."""
        mujoco = self.mujoco
        if getattr(renderer, "_model", None) is not self.model:
            renderer.set_model(self.model)
        cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise SceneFailure(f"no camera {camera!r} in this world")
        geoms = {i: g for i, g in self.geoms.items() if i in self.present}
        return renderer.render(self.data, cam_id, self.cams[camera], self.geom_inst, geoms, rgb=rgb, amodal=amodal)
