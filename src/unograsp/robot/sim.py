"""The simulated robot: a stored scene rebuilt in MuJoCo, observed from its top camera, with real physics.

It is both the :class:`~unograsp.robot.interface.Robot` (observe, execute)
and the :class:`~unograsp.robot.interface.Operator` (save, restore, remove):
in simulation the operator's hands are exact. Executors live in
:mod:`unograsp.robot.lift` and :mod:`unograsp.robot.grasp`.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from unograsp.errors import UsageError
from unograsp.robot.interface import Observation, Outcome
from unograsp.scene import Intrinsics, ObjectInstance, View

_RENDERERS: dict[tuple, object] = {}  # one GL context per process and image size


def renderer_for(width: int, height: int, shadows: bool):
    from unograsp.sim.render import Renderer

    key = (width, height, shadows)
    if key not in _RENDERERS:
        for r in _RENDERERS.values():
            r.close()
        _RENDERERS.clear()
        _RENDERERS[key] = Renderer(width, height, shadows=shadows)
    return _RENDERERS[key]


def _seed_word(x) -> int:
    """A key part as a 32-bit seed word (strings by CRC32: stable across processes, unlike hash())."""
    import zlib

    return int(x) & 0xFFFFFFFF if isinstance(x, (int, np.integer)) else zlib.crc32(str(x).encode())


def close_renderers() -> None:
    for r in _RENDERERS.values():
        r.close()
    _RENDERERS.clear()


class SimRobot:
    """A scene folder as a live bin.

    Args:
        scene_dir: a native scene folder (scene.json with assets and poses).
        executor: ``lift`` (mocap weld) or ``grasp`` (the parallel jaw).
        camera: the view observed (``top``).
        seed: seeds the grasp sampler (with each execution's key, :meth:`execute`).
        arm: ``none`` or None (the floating jaw) or ``ur5e`` (the jaw on a UR5e, :mod:`unograsp.robot.arm`).
    """

    def __init__(self, scene_dir: str | Path, executor: str = "lift", camera: str = "top", seed: int = 0,
                 arm: str | None = "none"):
        from unograsp.robot import grasp, lift
        from unograsp.sim.world import World

        self.executor, self.camera, self.seed = executor, camera, seed
        self.films: Path | None = None  # robot run --animate: a GIF per execution under this folder (robot.film)
        # Whether observations carry the shaded RGB frame. The runner turns it off when nothing of the run
        # reads it (no step images, no recording, reasoners that take only depth, instances and names): its
        # shadow pass is most of a view's rendering, and the truth and the reasoners' inputs are unchanged.
        self.render_rgb = True
        if arm == "ur5e":
            from unograsp.robot import arm as ur5e

            jaw_adder = ur5e.add_arm
        else:
            jaw_adder = grasp.add_jaw
        adders = [lift.add_lift_rig] + ([jaw_adder] if executor == "grasp" else [])

        def extras(spec, mujoco):
            for add in adders:
                add(spec, mujoco, ids)

        from unograsp.scene import read_scene_info

        info = read_scene_info(scene_dir)
        ids = sorted(o.id for o in info.objects)  # the world's object order (plans_from_objects sorts by id)
        self.world = World.from_scene_info(info, extras=extras)
        self.words = {o.id: (o.category, o.colour, o.shape) for o in info.objects}
        # No settling here: the first observation is the stored view itself, so the scenario's difficulty holds.
        # Piles still creep a little; the executors measure disturbance against a do-nothing baseline.
        self.hand = ur5e.ArmHand(self.world) if executor == "grasp" and arm == "ur5e" else None
        if self.hand is not None:
            self.hand.park()
            w = self.world
            seen = self.hand.pixels_in_view(renderer_for(w.width, w.height, w.shadows), camera)
            if seen:
                raise UsageError(f"--arm ur5e: the parked arm shows in camera {camera!r} of {scene_dir} "
                                 f"({seen} pixels); robot scenes need the top camera over the bin")
        elif executor == "grasp":
            grasp.park_jaw(self.world)

    # ------------------------------------------------------------ robot
    def observe(self, amodal: bool = True) -> Observation:
        """The camera's frame; ``amodal=False``: without the amodal masks (a grasp's re-planning reads none)."""
        w = self.world
        rv = w.render(renderer_for(w.width, w.height, w.shadows), self.camera, rgb=self.render_rgb, amodal=amodal)
        cam = w.cams[self.camera]
        fx, fy, cx, cy = cam.intrinsics(w.width, w.height)
        intr = Intrinsics(fx, fy, cx, cy, w.width, w.height)
        objects = {}
        for oid, (bbox, mask, dcrop) in rv.amodal.items():
            c, col, s = self.words[oid]
            objects[oid] = ObjectInstance(oid, bbox=bbox, amodal_crop=mask, depth_crop=dcrop, category=c,
                                          colour=col, shape=s)
        view = View(scene_id="robot", view_id=0, instance_map=rv.instance_map, rgb=rv.rgb, depth=rv.depth,
                    intrinsics=intr, camera_pose=cam.pose_opencv(), objects=objects)
        visible = set(np.unique(rv.instance_map).tolist()) - {0}
        return Observation(rgb=rv.rgb, depth=rv.depth, instance_map=rv.instance_map, intrinsics=intr.to_dict(),
                           camera_pose=cam.pose_opencv(), words={i: self.words[i] for i in sorted(visible)},
                           view=view)

    def execute(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        """Lift or grasp; every grasp attempt's sampler is seeded from (robot seed, ``key``, attempt).

        ``key`` (the loop's: scenario, episode kind, step, object id) never holds a counter of this robot's
        own, so a replayed step on resume, or another reasoner's execution before this one, changes nothing.
        """
        from unograsp.robot import grasp, lift

        t = time.perf_counter()
        if object_id not in self.world.present:
            return Outcome(False, object_id, reason="not in the bin", attempts=0, stage="no_candidate")
        film = None
        if self.films is not None and key:
            from unograsp.robot.film import Film

            w = self.world
            film = Film(w, renderer_for(w.width, w.height, w.shadows), arm=self.hand is not None)
            film()  # the bin before the execution
        if self.executor == "lift":
            out = lift.lift(self.world, object_id, frames=film)
        else:
            # Re-planning reads depth and the visible instances only: no amodal masks to render for it.
            out = grasp.grasp(self.world, object_id, observation, self._rng(key, object_id),
                              observe=lambda: self.observe(amodal=False), hand=self.hand, frames=film)
        out.seconds = time.perf_counter() - t
        if film is not None and out.hand_moved:  # a hand that never moved: no film
            from unograsp.robot.film import film_name
            from unograsp.runs import safe_name

            film.save(self.films / safe_name(str(key[0]), "scenario id") / film_name(key))
        return out

    def _rng(self, key: tuple, object_id: int):
        """attempt -> the grasp sampler's generator, seeded from (robot seed, the execution's ``key``, attempt)."""
        words = [_seed_word(self.seed), *(_seed_word(k) for k in (key or ("", object_id)))]
        return lambda attempt: np.random.default_rng(np.random.SeedSequence([*words, attempt]))

    #: Outcomes list each other object's peak displacement: the extraction truth can be computed.
    reports_displacement = True

    @property
    def refuses_pinned(self) -> bool:
        """Whether the loop asks the validating truth before each execution (the lift: a weld would pull
        anything out from under a pile; a jaw is not refused)."""
        return self.executor == "lift"

    @property
    def extract_is_execute(self) -> bool:
        """Whether :meth:`extract` is the execution itself (the lift executor): a probe's outcome is reused.
        Not while filming (``--animate``): a probe is never filmed, so the execution is made again, exactly."""
        return self.executor == "lift" and self.films is None

    def extract(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        """The extraction truth's probe (:mod:`unograsp.robot.truths`) of ``object_id`` as the executor would
        take it out: the ``lift`` executor's own full lift; under ``grasp``, the floating jaw's approach from
        above on the execution's first candidate, its closing and the lift (:func:`unograsp.robot.grasp.extraction`;
        the jaw on an arm: the lift alone). The caller saves and restores the bin around it."""
        from unograsp.robot import grasp, lift

        if self.executor == "lift":
            films, self.films = self.films, None  # a probe is not an execution to film
            try:
                return self.execute(object_id, observation, key)
            finally:
                self.films = films
        t = time.perf_counter()
        if object_id not in self.world.present:
            return Outcome(False, object_id, reason="not in the bin", attempts=0, stage="no_candidate")
        if self.hand is None:
            out = grasp.extraction(self.world, object_id, observation, self._rng(key, object_id)(0))
        else:
            out = lift.lift(self.world, object_id)
        out.seconds = time.perf_counter() - t
        return out

    def physics_obstructions(self, target: int | None = None) -> dict[int, dict[int, dict]]:
        """B -> {A: why} from the simulator (:func:`unograsp.robot.physical.obstructions`); the bin is unchanged."""
        from unograsp.robot.physical import obstructions

        return obstructions(self.world, target)

    # ------------------------------------------------------------ operator
    def save(self):
        return self.world.state()

    def restore(self, state) -> None:
        self.world.restore(state)

    def remove(self, object_id: int) -> None:
        self.world.remove(object_id)
        t = time.perf_counter()
        self.world.settle(max_time=1.5)
        self.last_settle_seconds = time.perf_counter() - t  # the loop's time split: settling apart

    def present(self) -> list[int]:
        return sorted(self.world.present)
