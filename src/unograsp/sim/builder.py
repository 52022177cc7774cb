"""Turn a scene plan (bin, cameras, objects) into a compiled MuJoCo model.

Objects start parked far from the bin, floating (gravity compensated) and
apart from each other; :mod:`.physics` releases them wave by wave. Each
object is one free body named ``obj{id}``; its visible geoms are in group 0,
collision-only parts in the hidden group 3, the bin in group 2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .assets import Asset
from .colours import PALETTE
from .gl import mujoco_module
from .household import COLLISION_GROUP, household_models, load_spec, object_body
from .layout import BinSpec, CameraSpec
from .randobj import AssetLoadError, exported_mesh

BIN_GROUP = 2
TIMESTEP = 0.004
ZNEAR, ZFAR = 0.05, 4.0  # metres, with <statistic extent="1">
PARK_Z = 2.0  # parked objects float here, outside every camera's frustum
SHADOW_SIZE = 1024  # shadow map texels per side


@dataclass
class ObjectPlan:
    """One object of a scene, decided by the scene's RNG before anything is built.

    Attributes:
        id: instance id 1..N. asset: what it is. colour: its colour word
            (for household objects, the one found in its texture).
        size: MuJoCo geom size for primitives (unused otherwise).
        mass: kilograms, set directly.
        quat: initial orientation (w, x, y, z). wave: release wave index.
        extra: optional settings; ``mesh_file`` gives a mesh-object's file
            directly instead of the cached export of its asset.
    """

    id: int
    asset: Asset
    colour: str
    size: tuple[float, ...] = ()
    mass: float = 0.1
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    wave: int = 0
    extra: dict = field(default_factory=dict)


def park_position(k: int) -> tuple[float, float, float]:
    return (5.0 + 0.4 * (k % 8), 5.0 + 0.4 * (k // 8), PARK_Z)


def _household_index() -> dict[str, object]:
    return {m.asset.key: m for m in household_models()}


def _add_primitive(body, mujoco, plan: ObjectPlan) -> None:
    gtype = getattr(mujoco.mjtGeom, f"mjGEOM_{plan.asset.key.split(':', 1)[1].upper()}")
    rolls = plan.asset.shape in ("cylinder", "capsule", "sphere", "ellipsoid")
    body.add_geom(
        type=gtype, size=list(plan.size) + [0.0] * (3 - len(plan.size)), rgba=[*PALETTE[plan.colour], 1.0],
        mass=plan.mass, group=0,
        # Round things creep for ever without rolling and torsional friction.
        condim=6 if rolls else 3, friction=[0.9, 0.01, 0.002] if rolls else [0.9, 0.005, 0.0001],
    )


def _add_pybullet(spec, body, mujoco, plan: ObjectPlan) -> None:
    name = f"mesh{plan.id}"
    file = plan.extra.get("mesh_file") or exported_mesh(plan.asset)
    spec.add_mesh(name=name, file=file, inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX)
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, rgba=[*PALETTE[plan.colour], 1.0],
                  mass=plan.mass, group=0, condim=4, friction=[0.9, 0.01, 0.001])


def _add_household(body, plan: ObjectPlan, index: dict) -> None:
    model = index.get(plan.asset.key)
    if model is None:
        raise AssetLoadError(f"{plan.asset.key}: not a loadable household model here")
    child = load_spec(plan.asset.path, model.textures)
    for g in child.geoms:
        # Mass and inertia are set on the free body below, not derived from
        # the density of thin meshes (which gives absurdly light objects).
        g.mass = 0.0
        g.density = 0.0
    frame = body.add_frame()
    frame.attach_body(object_body(child), f"o{plan.id}_", "")
    a, b, c = model.half_extent
    body.explicitinertial = True
    body.mass = plan.mass
    body.ipos = list(model.center)
    body.inertia = [plan.mass / 3 * (b * b + c * c), plan.mass / 3 * (a * a + c * c), plan.mass / 3 * (a * a + b * b)]


def _add_bin(spec, mujoco, b: BinSpec) -> None:
    wb = spec.worldbody
    box = mujoco.mjtGeom.mjGEOM_BOX
    floor_rgba, wall_rgba = [0.62, 0.58, 0.52, 1.0], [0.55, 0.52, 0.47, 1.0]
    wb.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1], pos=[0, 0, -b.floor],
                rgba=[0.30, 0.31, 0.33, 1.0], group=BIN_GROUP)
    wb.add_geom(name="bin_floor", type=box, size=[b.half_x + b.wall, b.half_y + b.wall, b.floor / 2],
                pos=[0, 0, -b.floor / 2], rgba=floor_rgba, group=BIN_GROUP)
    hz = (b.wall_height + b.floor) / 2
    cz = (b.wall_height - b.floor) / 2
    for name, size, pos in (
        ("bin_wall_xp", [b.wall / 2, b.half_y + b.wall, hz], [b.half_x + b.wall / 2, 0, cz]),
        ("bin_wall_xn", [b.wall / 2, b.half_y + b.wall, hz], [-b.half_x - b.wall / 2, 0, cz]),
        ("bin_wall_yp", [b.half_x, b.wall / 2, hz], [0, b.half_y + b.wall / 2, cz]),
        ("bin_wall_yn", [b.half_x, b.wall / 2, hz], [0, -b.half_y - b.wall / 2, cz]),
    ):
        wb.add_geom(name=name, type=box, size=size, pos=pos, rgba=wall_rgba, group=BIN_GROUP)


def build_model(plans: list[ObjectPlan], bin_spec: BinSpec, cams: list[CameraSpec], width: int, height: int,
                shadows: bool = True):
    """Compile the scene model. Raises AssetLoadError (or ValueError from MuJoCo) for a bad asset."""
    return build_spec(plans, bin_spec, cams, width, height, shadows).compile()


def build_spec(plans: list[ObjectPlan], bin_spec: BinSpec, cams: list[CameraSpec], width: int, height: int,
               shadows: bool = True):
    """The scene's ``MjSpec`` before compiling, so that a caller (the robot) can add bodies to it."""
    mujoco = mujoco_module()
    spec = mujoco.MjSpec()
    spec.modelname = "bin"
    spec.copy_during_attach = True
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.stat.extent = 1.0
    spec.stat.center = [0.0, 0.0, 0.0]
    vis = spec.visual
    vis.map.znear, vis.map.zfar = ZNEAR, ZFAR
    vis.global_.offwidth, vis.global_.offheight = width, height
    vis.quality.offsamples = 0  # multisampling would blend the ID colours at edges
    vis.quality.shadowsize = SHADOW_SIZE
    vis.headlight.ambient = [0.35, 0.35, 0.35]
    vis.headlight.diffuse = [0.35, 0.35, 0.35]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    _add_bin(spec, mujoco, bin_spec)
    spec.worldbody.add_light(name="sun", pos=[0.3, -0.3, 1.6], dir=[-0.2, 0.2, -1.0], castshadow=shadows,
                             diffuse=[0.55, 0.55, 0.55], specular=[0.1, 0.1, 0.1])
    for cam in cams:
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, cam.rotation_mujoco().ravel())
        spec.worldbody.add_camera(name=cam.name, pos=list(cam.pos), quat=quat.tolist(), fovy=cam.fovy)
    index = _household_index() if any(p.asset.source == "household" for p in plans) else {}
    for k, plan in enumerate(plans):
        body = spec.worldbody.add_body(name=f"obj{plan.id}", pos=list(park_position(k)), quat=list(plan.quat),
                                       gravcomp=1.0)
        body.add_freejoint(name=f"obj{plan.id}_free")
        if plan.asset.source == "primitives":
            _add_primitive(body, mujoco, plan)
        elif plan.asset.source == "pybullet":
            _add_pybullet(spec, body, mujoco, plan)
        else:
            _add_household(body, plan, index)
    return spec


def object_geoms(model, plans: list[ObjectPlan]) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """Per object id, its visible geom indices; and a geom -> instance id table (0 for the bin)."""
    mujoco = mujoco_module()
    body_to_id = {}
    for p in plans:
        body_to_id[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj{p.id}")] = p.id
    root = model.body_rootid[model.geom_bodyid]
    geom_inst = np.array([body_to_id.get(int(r), 0) for r in root], dtype=np.int32)
    visible = model.geom_group != COLLISION_GROUP
    per_obj = {p.id: np.flatnonzero((geom_inst == p.id) & visible) for p in plans}
    return per_obj, geom_inst
