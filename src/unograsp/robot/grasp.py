"""The ``grasp`` executor (placeholder until the jaw lands)."""

from __future__ import annotations


def add_jaw(spec, mujoco, ids):
    raise NotImplementedError("the grasp executor is not built yet")


def park_jaw(world):
    raise NotImplementedError


def grasp(world, oid, observation, rng):
    raise NotImplementedError
