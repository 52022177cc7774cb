"""`unograsp plan` on a real camera's depth: refuse only what has no valid depth, warn when most of it is missing."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from unograsp import cli
from unograsp.errors import UsageError
from unograsp.plan import check_depth, depth_coverage, depth_warning, temper_for_depth
from unograsp.testing.drawn import Shape, view_from_shapes


def _pile():
    """A red can with a blue box lying on its right part, and a free green can beside them."""
    return view_from_shapes((60, 100), [
        Shape(1, (5, 10, 40, 50), kind="ellipse", depth=0.9, colour="red", category="can"),
        Shape(2, (60, 10, 95, 50), kind="ellipse", depth=0.9, colour="green", category="can"),
        Shape(3, (25, 5, 50, 30), depth=0.85, colour="blue", category="box"),
    ])


def _holes(view, target_share: float, ring_share: float, seed: int = 0) -> np.ndarray:
    """The view's depth with about the given shares of the target (1) and of everything else kept valid."""
    rng = np.random.default_rng(seed)
    d = view.depth.astype(np.float32).copy()
    u = rng.random(d.shape)
    on = view.instance_map == 1
    d[on & (u >= target_share)] = 0
    d[~on & (u >= ring_share)] = 0
    return d


# (target share kept, neighbour share kept, refused?, warned?)
COVERAGE = [
    # all valid: a plan, no warning
    (1.0, 1.0, False, False),
    # a real camera's edge holes (a tenth lost): a plan, no warning
    (0.9, 0.9, False, False),
    # most of the target lost: a plan, with a warning
    (0.2, 1.0, False, True),
    # most of the neighbours lost: a plan, with a warning
    (1.0, 0.2, False, True),
    # nothing valid on the target: refused
    (0.0, 1.0, True, None),
    # nothing valid around it: refused
    (1.0, 0.0, True, None),
]


@pytest.mark.parametrize("target_share,ring_share,refused,warned", COVERAGE)
def test_check_depth_refuses_only_no_depth_and_warns_when_mostly_invalid(target_share, ring_share, refused, warned):
    view = _pile()
    d = _holes(view, target_share, ring_share)
    if refused:
        with pytest.raises(UsageError, match="has valid depth"):
            check_depth(d, view.instance_map, 1)
        return
    check_depth(d, view.instance_map, 1)
    warning = depth_warning(depth_coverage(d, view.instance_map, 1), 1)
    assert (warning is not None) == warned
    if warned:
        assert "mostly invalid" in warning


# (plan fields, warning, would_rather_ask after)
TEMPER = [
    # a confident plan on thin depth would rather ask
    ({"confidence": 0.97, "would_rather_ask": False}, "the depth around target 1 is mostly invalid", True),
    # without a warning nothing changes
    ({"confidence": 0.97, "would_rather_ask": False}, None, False),
    # a reasoner without confidences gets the warning only
    ({}, "the depth around target 1 is mostly invalid", None),
]


@pytest.mark.parametrize("plan,warning,ask", TEMPER)
def test_thin_depth_never_gives_a_confident_plan(plan, warning, ask):
    out = temper_for_depth(dict(plan), warning)
    assert out.get("would_rather_ask") == ask
    assert out.get("depth_warning") == warning


def test_the_command_warns_on_stderr_and_still_plans(tmp_path, capsys):
    view = _pile()
    cv2.imwrite(str(tmp_path / "rgb.png"), view.rgb[:, :, ::-1])
    np.save(tmp_path / "depth.npy", _holes(view, 0.3, 1.0))
    np.save(tmp_path / "masks.npy", view.instance_map)
    code = cli.main(["plan", "--rgb", str(tmp_path / "rgb.png"), "--depth", str(tmp_path / "depth.npy"),
                     "--masks", str(tmp_path / "masks.npy"), "--target", "1", "--reasoner", "learned"])
    out = capsys.readouterr()
    assert code == 0
    plan = json.loads(out.out)
    assert "mostly invalid" in plan["depth_warning"] and plan["would_rather_ask"] is True
    assert "unograsp plan: warning: the depth around target 1 is mostly invalid" in out.err
