"""What one ``robot run`` is asked to do, as one typed value (:class:`RunOptions`).

Every option has its default and its check here and nowhere else: the
command builds the value once from its flags (an out-of-range value is one
:class:`~unograsp.errors.UsageError` naming the flag), :mod:`.experiment`
derives the run's identity and resume key from it, :mod:`.runner` hands it
to every worker, and a recording keeps the part a replay must match
(:meth:`RunOptions.recorded`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from unograsp.errors import UsageError
from unograsp.robot.observe import MIN_EDGE_RATIO

MODES = ("paper", "closed")
EXECUTORS = ("lift", "grasp")
ARMS = ("none", "ur5e")
SETTINGS = ("som", "nlp")
BACKENDS = ("local", "ray")
# What a recording keeps of its run, and a replay must match (robot.replay.ReplayRobot.check_run).
RECORDED = ("executor", "arm", "mode", "truth", "min_overlap")


def check_min_overlap(x: float) -> float:
    """``--min-overlap``: a share of the object, above 0 and below 1 (NaN fails too).

    Raises:
        UsageError: outside (0, 1).
    """
    if not 0.0 < x < 1.0:
        raise UsageError(f"--min-overlap {x}: must be above 0 and below 1 (a share of the object)")
    return float(x)


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


@dataclass(frozen=True)
class RunOptions:
    """One run's options (the flags of ``robot run``), checked when made.

    Attributes:
        specs: the reasoners (:class:`~unograsp.reasoners.spec.ReasonerSpec`), in ``--reasoner`` order.
        mode: ``paper`` (the bin put back after every try) or ``closed`` (no reset).
        executor: ``lift`` (welded, raised its whole path) or ``grasp`` (the parallel jaw).
        arm: ``none`` (the floating jaw) or ``ur5e`` (grasp only).
        truth: what validates a step (a name of :data:`unograsp.robot.truths.TRUTHS`); None picks the
            executor's own (``extraction``) with the simulated operator, the paper's (``image``) with a person.
        min_overlap: the image truth's least amodal overlap that makes an edge.
        setting: ``som`` (ids) or ``nlp`` (names). seed: the first seed; seeds: how many, from ``seed`` on.
        defer_below: an answer whose confidence is below it is deferred to the operator (0: never).
        robot, operator: by name (``robots.make``, ``operators.make_operator``).
        perception: the observation's sensor and segmenter (``Perception.name``; ``ideal``: none).
        images, animate: per-step images; GIFs. record: the folder the episodes are recorded in (absolute), or None.
        workers, backend: where scenarios run (not part of the identity). quiet: no progress bar.
    """

    specs: tuple = ()
    mode: str = "paper"
    executor: str = "lift"
    arm: str = "none"
    truth: str | None = None
    min_overlap: float = MIN_EDGE_RATIO
    setting: str = "som"
    seed: int = 0
    seeds: int = 1
    defer_below: float = 0.0
    robot: str = "sim"
    operator: str = "sim"
    perception: str = "ideal"
    images: bool = True
    animate: bool = False
    record: str | None = None
    workers: int = 1
    backend: str = "local"
    quiet: bool = False

    def __post_init__(self) -> None:
        from unograsp.robot.truths import TRUTHS

        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen: the checked value itself
        set_("specs", tuple(self.specs))
        for name, allowed in (("mode", MODES), ("executor", EXECUTORS), ("arm", ARMS), ("setting", SETTINGS),
                              ("backend", BACKENDS)):
            if getattr(self, name) not in allowed:
                raise UsageError(f"{_flag(name)} {getattr(self, name)}: choose one of {', '.join(allowed)}")
        if self.truth is None:  # the executor's own truth where it can be computed, else the paper's
            set_("truth", "extraction" if self.operator == "sim" else "image")
        if self.truth not in TRUTHS:
            raise UsageError(f"--truth {self.truth}: choose one of {', '.join(TRUTHS)}")
        set_("min_overlap", check_min_overlap(self.min_overlap))
        if not 0.0 <= self.defer_below <= 1.0:  # NaN fails too
            raise UsageError(f"--defer-below {self.defer_below}: must be between 0 and 1")
        set_("defer_below", float(self.defer_below))
        for name in ("seeds", "workers"):
            if getattr(self, name) < 1:
                raise UsageError(f"{_flag(name)} {getattr(self, name)}: must be at least 1")
        if self.arm != "none" and self.executor != "grasp":
            raise UsageError(f"--arm {self.arm} needs --executor grasp")

    @property
    def reasoners(self) -> list[str]:
        """The reasoners' names, in ``--reasoner`` order."""
        return [s.name for s in self.specs]

    def with_seed(self, seed: int) -> "RunOptions":
        """The same run for one seed (``--seeds K`` plays each on its own)."""
        return dataclasses.replace(self, seed=int(seed))

    def recorded(self) -> dict[str, Any]:
        """What a recording keeps of this run and a replay of it must match (:data:`RECORDED`)."""
        return {k: getattr(self, k) for k in RECORDED}

    def identity_parts(self) -> dict[str, Any]:
        """The options the results depend on, as the run's identity holds them (``--limit``, ``--workers``,
        ``--backend``, ``--quiet`` and ``--animate`` are left out: a scenario's result does not depend on
        them); an ``ideal`` perception is left out, as runs made before it was an option hold none."""
        parts = {k: getattr(self, k) for k in ("mode", "executor", "arm", "robot", "operator", "setting", "seed",
                                                 "images", "truth", "min_overlap", "seeds", "defer_below")}
        if self.perception != "ideal":
            parts["perception"] = self.perception
        if self.record:  # a recording holds every episode: it cannot start on a resume of a run that kept none
            parts["record"] = self.record
        return parts

    def meta(self) -> dict[str, Any]:
        """What results.json records of the options beside the figures."""
        out = {k: getattr(self, k) for k in ("robot", "operator", "arm", "truth", "min_overlap", "setting",
                                             "defer_below")}
        if self.perception != "ideal":
            out["perception"] = self.perception
        return out

    def worker_key(self) -> str:
        """What a worker's built reasoners depend on (they are built once per worker and key)."""
        return repr((self.setting, [(s.name, sorted((k, repr(v)) for k, v in s.given.items()), s.icl)
                                    for s in self.specs]))
