"""What a scene holds, decided from its seed alone: objects, sizes, colours, masses, waves.

Scene ``k`` of a run with seed ``S`` draws everything from
``SeedSequence([S, k, attempt])``, so any subset, order, worker count or
executor produces the same scene; a failed attempt is retried with the next
attempt number (a fresh, still deterministic, sub-seed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unograsp.sim.assets import Asset, primitive_assets, pybullet_assets
from unograsp.sim.builder import ObjectPlan
from unograsp.sim.colours import COLOUR_WORDS
from unograsp.sim.household import household_models
from unograsp.sim.layout import VIEW_NAMES, BinSpec, CameraSpec, cameras

# How often each source is drawn when several are chosen (renormalised).
SOURCE_WEIGHTS = {"household": 0.5, "primitives": 0.3, "pybullet": 0.2}
MASS_RANGE = {"primitives": (0.05, 0.4), "household": (0.08, 0.5), "pybullet": (0.03, 0.2)}


@dataclass(frozen=True)
class GenConfig:
    """Everything that decides the content of a run's scenes.

    Attributes:
        seed: the run seed. objects: inclusive (min, max) objects per scene.
        views: camera names from :data:`VIEW_NAMES`. width, height: image size.
        sources: asset sources to draw from. shadows: shaded RGB with shadows.
        wave_size: objects released together. max_attempts: tries per scene.
        faults: fault injection for testing the failure handling, as
            ``(index, attempt, kind)`` with kind from :data:`FAULT_KINDS`;
            attempt -1 means every attempt. Empty in real runs.
        robot_ready: scenes for the robot (see ``--robot-ready``).
        sensor, segmenter: the perception models whose observation each view also stores
            (:mod:`unograsp.sim.perception`); labels stay from the ideal masks.
    """

    seed: int = 0
    objects: tuple[int, int] = (5, 25)
    views: tuple[str, ...] = VIEW_NAMES
    width: int = 640
    height: int = 480
    sources: tuple[str, ...] = ("primitives",)
    shadows: bool = True
    wave_size: int = 5
    max_attempts: int = 5
    faults: tuple[tuple[int, int, str], ...] = ()
    robot_ready: bool = False
    sensor: str = "ideal"
    segmenter: str = "ideal"

    def to_dict(self) -> dict:
        d = {"seed": self.seed, "objects": list(self.objects), "views": list(self.views), "width": self.width,
             "height": self.height, "sources": list(self.sources), "shadows": self.shadows,
             "wave_size": self.wave_size, "max_attempts": self.max_attempts}
        if self.faults:  # absent in real runs, so their scene.json stays as it was
            d["faults"] = [list(f) for f in self.faults]
        if self.robot_ready:  # absent otherwise, so ordinary scene.json bytes stay as they were
            d["robot_ready"] = True
        for key in ("sensor", "segmenter"):  # absent when ideal, as above
            if getattr(self, key) != "ideal":
                d[key] = getattr(self, key)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "GenConfig":
        return cls(int(d["seed"]), tuple(d["objects"]), tuple(d["views"]), int(d["width"]), int(d["height"]),
                   tuple(d["sources"]), bool(d["shadows"]), int(d["wave_size"]), int(d["max_attempts"]),
                   tuple((int(i), int(a), str(k)) for i, a, k in d.get("faults", ())),
                   bool(d.get("robot_ready", False)), str(d.get("sensor", "ideal")),
                   str(d.get("segmenter", "ideal")))

    def fault(self, index: int, attempt: int) -> str | None:
        """The fault injected into this attempt of this scene, if any."""
        return next((k for i, a, k in self.faults if i == index and a in (attempt, -1)), None)


# What an injected fault does (see :meth:`SceneGenerator.attempt`):
# escape: an object is pushed out of the bin after settling (the escape check fails);
# mesh: the first object's mesh is a file MuJoCo cannot load;
# error: an unexpected exception (a bug), which is not retried;
# crash: the worker process dies abruptly.
FAULT_KINDS = ("escape", "mesh", "error", "crash")


def scene_rng(seed: int, index: int, attempt: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, index, attempt]))


# --robot-ready: what an 85 mm parallel gripper can take, seen from a top camera about 0.8 m up.
ROBOT_TOP_HEIGHT_M = 0.80
GRASP_HALF_WIDTH_M = 0.04
ROBOT_HOUSEHOLD_MODELS = 20  # 80 mm across somewhere horizontal, whatever face the object lands on
# Masses are drawn at 0.5 kg or less (MASS_RANGE), within the 1 kg a robot scene allows.


def _graspable_household(model) -> bool:
    """At most one half-extent above 40 mm: every resting pose then shows a horizontal width <= 80 mm."""
    return sum(h > GRASP_HALF_WIDTH_M for h in model.half_extent) <= 1


def _catalogue(source: str, robot_ready: bool = False) -> list[tuple[Asset, str | None]]:
    """(asset, fixed colour or None) pairs of one source (graspable ones only when robot_ready)."""
    if source == "primitives":
        return [(a, None) for a in primitive_assets()]
    if source == "household":
        if robot_ready:  # the paper's 25 objects: the 5 primitive shapes and 20 graspable household models
            keep = sorted((m for m in household_models() if _graspable_household(m)), key=lambda m: m.asset.key)
            return [(m.asset, m.colour) for m in keep[:ROBOT_HOUSEHOLD_MODELS]]
        return [(m.asset, m.colour) for m in household_models()]
    if robot_ready:  # pybullet's random meshes have no size until exported: left out of robot scenes
        return []
    return [(a, None) for a in pybullet_assets()]


def _graspable_size(size: tuple[float, ...], shape: str) -> tuple[float, ...]:
    """Primitive sizes cut down so that at most one half-dimension exceeds 40 mm (radii always fit)."""
    if shape in ("box", "ellipsoid"):
        order = sorted(range(3), key=lambda k: size[k])
        out = list(size)
        for k in order[:2]:
            out[k] = min(out[k], GRASP_HALF_WIDTH_M * 0.95)
        return tuple(out)
    return (min(size[0], GRASP_HALF_WIDTH_M * 0.95), *size[1:])


def _primitive_size(shape: str, rng: np.random.Generator) -> tuple[float, ...]:
    if shape == "box":
        return tuple(float(x) for x in rng.uniform(0.015, 0.05, 3))
    if shape == "cylinder":
        return float(rng.uniform(0.015, 0.04)), float(rng.uniform(0.02, 0.06))
    if shape == "capsule":
        return float(rng.uniform(0.012, 0.03)), float(rng.uniform(0.015, 0.05))
    if shape == "ellipsoid":
        return tuple(float(x) for x in rng.uniform(0.015, 0.045, 3))
    return (float(rng.uniform(0.015, 0.04)),)


def plan_scene(cfg: GenConfig, rng: np.random.Generator) -> tuple[list[ObjectPlan], list[CameraSpec], BinSpec]:
    """Draw a scene's objects and cameras; the same rng state always gives the same plan."""
    bin_spec = BinSpec()
    cams = cameras(list(cfg.views), rng, bin_spec, cfg.width / cfg.height,
                   top_height=ROBOT_TOP_HEIGHT_M if cfg.robot_ready else None)
    n = int(rng.integers(cfg.objects[0], cfg.objects[1] + 1))
    drawn = [(s, c) for s in cfg.sources if (c := _catalogue(s, cfg.robot_ready))]
    sources = [s for s, _ in drawn]  # a source named twice keeps its double weight
    catalogues = dict(drawn)
    if not sources:
        raise ValueError(f"no loadable assets in {','.join(cfg.sources)}")
    weights = np.array([SOURCE_WEIGHTS[s] for s in sources])
    weights /= weights.sum()
    plans = []
    # Drop order is shuffled so that ids say nothing about who lies on top.
    order = rng.permutation(n)
    for k in range(n):
        src = sources[int(rng.choice(len(sources), p=weights))]
        asset, colour = catalogues[src][int(rng.integers(len(catalogues[src])))]
        if colour is None:
            colour = COLOUR_WORDS[int(rng.integers(len(COLOUR_WORDS)))]
        size = _primitive_size(asset.shape, rng) if src == "primitives" else ()
        if cfg.robot_ready and size:
            size = _graspable_size(size, asset.shape)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        plans.append(ObjectPlan(id=k + 1, asset=asset, colour=colour, size=size,
                                mass=float(rng.uniform(*MASS_RANGE[src])), quat=tuple(float(q) for q in quat),
                                wave=int(order[k]) // cfg.wave_size))
    return plans, cams, bin_spec
