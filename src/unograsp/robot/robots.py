"""The robot registry (``robot run --robot NAME``): ``sim`` and ``replay`` built in, adapters by entry point.

A robot factory takes a :class:`RobotContext` and returns an object with
``observe()`` and ``execute(object_id, observation, key=())``
(:class:`unograsp.robot.interface.Robot`); one whose bin can be reset in
software also has ``save``, ``restore``, ``remove`` and ``present``. A
third-party package offers its own under the entry point group
``unograsp.robots``::

    [project.entry-points."unograsp.robots"]
    my-arm = "my_package.adapter:make_robot"

docs/ROBOT.md sketches such an adapter for a ROS 2 arm.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from unograsp.errors import UsageError

ENTRY_POINT_GROUP = "unograsp.robots"
BUILTIN = {"sim": "unograsp.robot.robots:sim_robot", "replay": "unograsp.robot.replay:make_robot"}


@dataclass(frozen=True)
class RobotContext:
    """What a robot factory is given for one scenario.

    Attributes:
        scene: the scenario's folder (``sim``: a generated scene; ``replay``: a recorded episode).
        scenario: the suite's scenario row (id, scene, target, prompt, difficulty, k_min, k_max, ...).
        executor: ``lift`` or ``grasp``. arm: ``none`` or ``ur5e``. seed: the run's seed.
        camera: the camera the scenario is observed from.
    """

    scene: Path
    scenario: dict
    executor: str = "lift"
    arm: str = "none"
    seed: int = 0
    camera: str = "top"


def sim_robot(ctx: RobotContext) -> Any:
    """The MuJoCo bin of a generated scene (:class:`unograsp.robot.sim.SimRobot`)."""
    from unograsp.robot.sim import SimRobot

    return SimRobot(ctx.scene, executor=ctx.executor, camera=ctx.camera, seed=ctx.seed, arm=ctx.arm)


def _entry_points() -> dict[str, Any]:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available() -> list[str]:
    """Every robot name: the built-in ones and those of installed adapters."""
    return sorted(set(BUILTIN) | set(_entry_points()))


def factory(name: str) -> Callable[[RobotContext], Any]:
    """The factory of robot ``name`` (built-in first, so an adapter cannot shadow ``sim``).

    Raises:
        UsageError: an unknown name (the message lists the known ones), or an adapter that does not load.
    """
    if name in BUILTIN:
        module, _, attr = BUILTIN[name].partition(":")
        return getattr(importlib.import_module(module), attr)
    eps = _entry_points()
    if name not in eps:
        raise UsageError(f"unknown robot {name!r}; choose one of {', '.join(available())}")
    try:
        return eps[name].load()
    except Exception as exc:  # noqa: BLE001 - a broken adapter is the user's set-up, said in one line
        raise UsageError(f"--robot {name}: its adapter {eps[name].value} does not load "
                         f"({type(exc).__name__}: {exc})") from None


def make(name: str, ctx: RobotContext) -> Any:
    """A robot for one scenario.

    Raises:
        UsageError: unknown robot, or one that does not offer observe and execute.
    """
    robot = factory(name)(ctx)
    missing = [m for m in ("observe", "execute") if not callable(getattr(robot, m, None))]
    if missing:
        raise UsageError(f"--robot {name}: its robot has no {' or '.join(missing)}()")
    return robot
