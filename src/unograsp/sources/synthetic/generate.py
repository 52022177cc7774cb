"""One scene from a seed: plan, build, drop and settle, render every view, fill the data model."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from unograsp.unobench.marks import label_points
from unograsp.scene import Intrinsics, ObjectInstance, Scene, View

from unograsp.sim import builder
from unograsp.sim.assets import Asset
from unograsp.sim.cache import atomic_write_bytes, cache_dir
from unograsp.sim.layout import VIEW_NAMES
from unograsp.sim.physics import SceneFailure, contacts_and_supports, drop_and_settle
from .plan import GenConfig, plan_scene, scene_rng
from unograsp.sim.randobj import AssetLoadError
from unograsp.sim.render import Renderer

GENERATOR_VERSION = "unograsp-synthetic/1"
RETRYABLE = (SceneFailure, AssetLoadError, ValueError)  # MuJoCo reports a mesh it cannot compile as ValueError


class SceneGenerationError(RuntimeError):
    """Every attempt of a scene failed; ``failures`` says why, attempt by attempt."""

    def __init__(self, message: str, failures: list[str]):
        super().__init__(message)
        self.failures = failures


@dataclass
class SceneResult:
    """What one scene's generation did (the run summary adds these up)."""

    index: int
    scene: Scene | None
    attempts: int
    failures: list[str] = field(default_factory=list)
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage, last attempt


def scene_id(index: int) -> str:
    return f"scene_{index:06d}"


def _broken_mesh_file() -> str:
    """A mesh file MuJoCo cannot read (for the ``mesh`` fault)."""
    path = cache_dir() / "faults" / "broken_mesh.stl"
    if not path.is_file():
        atomic_write_bytes(path, b"solid broken\nthis is not a mesh\nendsolid broken\n")
    return str(path)


def _inject(fault: str | None, index: int, attempt: int, plans: list, bin_spec) -> object | None:
    """Apply an injected fault to a planned scene; return an after-settle hook for an escape."""
    if fault == "crash":
        os._exit(70)  # what a segfault in a GL driver looks like to the executor
    if fault == "error":
        raise RuntimeError(f"injected error in scene {index}, attempt {attempt}")
    if fault == "mesh":
        asset = Asset("fault:broken_mesh", "pybullet", "object", "irregular")
        plans[0] = replace(plans[0], asset=asset, extra={"mesh_file": _broken_mesh_file()})
    if fault == "escape":
        victim = plans[0].id

        def push_out(model, data, qadr: dict[int, int]) -> None:
            q = qadr[victim]
            data.qpos[q:q + 3] = (bin_spec.half_x + 0.3, 0.0, 0.05)
        return push_out
    return None


def _round(v, nd: int = 6) -> list[float]:
    return [round(float(x), nd) for x in v]


class SceneGenerator:
    """Makes scenes for one configuration; keeps a renderer for the process's lifetime."""

    def __init__(self, cfg: GenConfig):
        self.cfg = cfg
        self._renderer: Renderer | None = None
        self.timings: dict[str, float] = {}

    def _lap(self, stage: str, t: float) -> float:
        now = time.perf_counter()
        self.timings[stage] = self.timings.get(stage, 0.0) + now - t
        return now

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def renderer(self) -> Renderer:
        if self._renderer is None:
            self._renderer = Renderer(self.cfg.width, self.cfg.height, shadows=self.cfg.shadows)
        return self._renderer

    def generate(self, index: int) -> SceneResult:
        """Scene ``index``, retrying failed attempts with fresh sub-seeds.

        Raises:
            SceneGenerationError: all ``max_attempts`` attempts failed.
        """
        t0 = time.perf_counter()
        failures = []
        for attempt in range(self.cfg.max_attempts):
            self.timings = {}
            try:
                scene = self.attempt(index, attempt)
            except RETRYABLE as exc:
                failures.append(f"attempt {attempt}: {type(exc).__name__}: {exc}")
                continue
            return SceneResult(index, scene, attempt + 1, failures, time.perf_counter() - t0, dict(self.timings))
        raise SceneGenerationError(
            f"{scene_id(index)}: all {self.cfg.max_attempts} attempts failed; last: {failures[-1]}", failures)

    def attempt(self, index: int, attempt: int) -> Scene:
        cfg = self.cfg
        mujoco = builder.mujoco_module()
        t = time.perf_counter()
        rng = scene_rng(cfg.seed, index, attempt)
        plans, cams, bin_spec = plan_scene(cfg, rng)
        after_settle = _inject(cfg.fault(index, attempt), index, attempt, plans, bin_spec) if cfg.faults else None
        model = builder.build_model(plans, bin_spec, cams, cfg.width, cfg.height, shadows=cfg.shadows)
        data = mujoco.MjData(model)
        geoms, geom_inst = builder.object_geoms(model, plans)
        t = self._lap("build", t)
        settle = drop_and_settle(model, data, plans, geoms, bin_spec, rng, after_settle=after_settle)
        contacts, supports, on_bin = contacts_and_supports(model, data, geom_inst)
        t = self._lap("physics", t)
        renderer = self.renderer
        renderer.set_model(model)
        t = self._lap("render_context", t)
        sid = scene_id(index)
        views = []
        for cam in cams:
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam.name)
            rv = renderer.render(data, cam_id, cam, geom_inst, geoms)
            t = self._lap("render", t)
            if not np.all(np.isfinite(rv.depth)):
                raise SceneFailure("non-finite depth")
            fx, fy, cx, cy = cam.intrinsics(cfg.width, cfg.height)
            objects = {}
            # The SoM mark rule of the builder, so a scene's stored points are the marks models see.
            points = label_points(rv.instance_map, [p.id for p in plans if p.id in rv.amodal])
            for p in plans:
                if p.id not in rv.amodal:
                    continue
                bbox, mask, dcrop = rv.amodal[p.id]
                objects[p.id] = ObjectInstance(
                    p.id, bbox=bbox, amodal_crop=mask, depth_crop=dcrop, category=p.asset.category,
                    colour=p.colour, shape=p.asset.shape, label_point=points.get(p.id))
            t = self._lap("assemble", t)
            views.append(View(
                scene_id=sid, view_id=VIEW_NAMES.index(cam.name), instance_map=rv.instance_map, rgb=rv.rgb,
                depth=rv.depth, intrinsics=Intrinsics(fx, fy, cx, cy, cfg.width, cfg.height),
                camera_pose=cam.pose_opencv(), objects=objects,
                meta={"camera": cam.name, "fovy_deg": round(cam.fovy, 6), "amodal_fixed_pixels": rv.fixed_pixels,
                      "out_of_frame": sorted(p.id for p in plans if p.id not in objects)}))
        obj_rows = []
        for p in plans:
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj{p.id}")
            obj_rows.append({
                "id": p.id, "asset": p.asset.key, "source": p.asset.source, "category": p.asset.category,
                "colour": p.colour, "shape": p.asset.shape, "mass": round(p.mass, 6),
                "size": _round(p.size) if p.size else None,
                "position": _round(data.xpos[b]), "quaternion": _round(data.xquat[b]),
                "rests_on_bin": p.id in on_bin,
            })
        meta = {"generator": GENERATOR_VERSION, "seed": cfg.seed, "index": index, "attempt": attempt,
                "config": cfg.to_dict(), "sim_time_s": settle.sim_time, "waves": settle.waves,
                "at_rest": settle.at_rest, "final_speed": {"linear": round(settle.max_lin, 6),
                                                           "angular": round(settle.max_ang, 6)},
                "bin": {"inner_half_size": [bin_spec.half_x, bin_spec.half_y], "wall_height": bin_spec.wall_height}}
        if cfg.sensor != "ideal" or cfg.segmenter != "ideal":
            from unograsp.sim.perception import Perception, with_observation

            perception = Perception(cfg.sensor, cfg.segmenter)
            t = time.perf_counter()
            views = [with_observation(v, perception) for v in views]
            t = self._lap("perception", t)
        return Scene(scene_id=sid, views=views, objects=obj_rows, contacts=contacts, supports=supports, meta=meta)
