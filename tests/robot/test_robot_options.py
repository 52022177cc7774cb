"""robot.options: one typed value for a run's options, each default and check in one place."""

from __future__ import annotations

import dataclasses

import pytest

from unograsp.errors import UsageError
from unograsp.robot.options import RunOptions


@pytest.mark.parametrize("fields, message", [
    ({"min_overlap": 0.0}, "--min-overlap 0.0: must be above 0 and below 1"),  # no overlap is no edge rule
    ({"min_overlap": 1.0}, "--min-overlap 1.0: must be above 0 and below 1"),  # a whole object cannot be the cut
    ({"min_overlap": float("nan")}, "--min-overlap nan: must be above 0"),  # NaN compares false everywhere
    ({"defer_below": -0.1}, "--defer-below -0.1: must be between 0 and 1"),  # a confidence is never negative
    ({"defer_below": float("nan")}, "--defer-below nan: must be between 0 and 1"),  # NaN would never defer
    ({"seeds": 0}, "--seeds 0: must be at least 1"),  # no seed, no run
    ({"workers": 0}, "--workers 0: must be at least 1"),  # nobody to run it
    ({"mode": "open"}, "--mode open: choose one of paper, closed"),  # a library caller's typo
    ({"executor": "push"}, "--executor push: choose one of lift, grasp"),
    ({"truth": "vision"}, "--truth vision: choose one of image, physics, extraction"),
    ({"arm": "ur5e"}, "--arm ur5e needs --executor grasp"),  # the lift has no arm
])
def test_every_bad_option_is_one_line_naming_its_flag(fields, message):
    with pytest.raises(UsageError) as e:
        RunOptions(**fields)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


def test_a_changed_copy_is_checked_again():
    # dataclasses.replace re-runs the checks: the loop's keyword overrides cannot skip them.
    with pytest.raises(UsageError, match="--defer-below 2"):
        dataclasses.replace(RunOptions(), defer_below=2)


@pytest.mark.parametrize("operator, truth, expect", [
    ("sim", None, "extraction"),  # the executor's own truth where the simulator can compute it
    ("human", None, "image"),  # a person gives the paper's truth only
    ("sim", "physics", "physics"),  # asked for: kept
])
def test_the_truth_left_open_is_the_operators(operator, truth, expect):
    assert RunOptions(operator=operator, truth=truth).truth == expect


def test_the_identity_holds_the_keys_runs_were_made_with():
    # The keys and values a default run's identity held before the options were one value: an existing
    # run folder must resume and a recording replay unchanged.
    assert RunOptions().identity_parts() == {
        "mode": "paper", "executor": "lift", "arm": "none", "robot": "sim", "operator": "sim", "setting": "som",
        "seed": 0, "images": True, "truth": "extraction", "min_overlap": 0.01, "seeds": 1, "defer_below": 0.0}
    other = RunOptions(perception="stereo+ragged", record="/tmp/rec", workers=4, quiet=True, animate=True)
    parts = other.identity_parts()
    assert parts["perception"] == "stereo+ragged" and parts["record"] == "/tmp/rec"
    assert not {"workers", "quiet", "animate", "backend"} & set(parts)  # a result does not depend on them


def test_one_seed_of_a_run_keeps_everything_else():
    opts = RunOptions(seed=3, seeds=2, defer_below=0.5)
    one = opts.with_seed(4)
    assert one.seed == 4 and dataclasses.replace(one, seed=3) == opts
    assert one.recorded() == {"executor": "lift", "arm": "none", "mode": "paper", "truth": "extraction",
                              "min_overlap": 0.01}
