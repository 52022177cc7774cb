"""Missing depth is missing, never a distance: both CPU reasoners on drawn scenes with a real camera's holes."""

from __future__ import annotations

import numpy as np
import pytest

from unograsp.reasoners import make
from unograsp.reasoners.base import Request
from unograsp.reasoners.boundary_depth import clean_depth, side_depths
from unograsp.reasoners.geometric import analyze
from unograsp.reasoners.learned.features import FEATURES, pair_features
from unograsp.testing.drawn import Shape, stack_two, view_from_shapes
from unograsp.traces import parse_som, question, som_system_prompt


def _edge_invalid(depth: np.ndarray, seed: int = 0, share: float = 0.5) -> np.ndarray:
    """About ``share`` of the pixels within 1 px of a depth step over 1 cm set to 0 (what RGB-D cameras lose)."""
    d = depth.astype(np.float32).copy()
    step = np.zeros(d.shape, bool)
    step[:, 1:] |= np.abs(np.diff(d, axis=1)) > 0.01
    step[:, :-1] |= np.abs(np.diff(d, axis=1)) > 0.01
    step[1:, :] |= np.abs(np.diff(d, axis=0)) > 0.01
    step[:-1, :] |= np.abs(np.diff(d, axis=0)) > 0.01
    near = step.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near |= np.roll(np.roll(step, dy, 0), dx, 1)
    d[near & (np.random.default_rng(seed).random(d.shape) < share)] = 0
    return d


def _shadow(depth: np.ndarray, inst: np.ndarray, near_id: int, width: int, value: float = 0.0) -> np.ndarray:
    """A stereo occlusion shadow: ``width`` pixels left of object ``near_id`` (on the objects behind it) lost."""
    d = depth.astype(np.float32).copy()
    near = inst == near_id
    band = np.zeros_like(near)
    for k in range(1, width + 1):
        band[:, :-k] |= near[:, k:]
    d[band & ~near & (inst > 0)] = value
    return d


def _request(view, depth, target: int) -> Request:
    return Request(image_id=1, image_path="", question=question(f"object {target}", 0), target_text=f"object {target}",
                   setting="som", system_prompt=som_system_prompt("ratio_point"), depth=depth,
                   instance_map=view.instance_map, query_object=target)


def _answer(name: str, view, depth, target: int) -> list[int]:
    out = make(name).reason([_request(view, depth, target)])[0]
    return sorted(parse_som(out, target).answer)


CHAIN = view_from_shapes((65, 65), [Shape(1, (5, 5, 30, 30), depth=0.9), Shape(2, (20, 20, 45, 45), depth=0.85),
                                    Shape(3, (35, 35, 60, 60), depth=0.8)])
BESIDE = view_from_shapes((40, 70), [Shape(1, (5, 5, 34, 35), depth=0.85), Shape(2, (34, 5, 65, 35), depth=0.85)])

# (view, target, how its depth is damaged)
DAMAGED = [
    # the camera: half the pixels within 1 px of every step lost
    (stack_two(), 1, lambda v: _edge_invalid(v.depth)),
    # the same, another draw of the holes
    (stack_two(), 1, lambda v: _edge_invalid(v.depth, seed=7)),
    # every pixel within 1 px of a step lost: nothing left on the boundary itself
    (stack_two(), 1, lambda v: _edge_invalid(v.depth, share=1.0)),
    # a 6 px stereo shadow left of the upper box, on the box under it
    (stack_two(), 1, lambda v: _shadow(v.depth, v.instance_map, 2, 6)),
    # the same shadow marked NaN, as some drivers do
    (stack_two(), 1, lambda v: _shadow(v.depth, v.instance_map, 2, 6, np.nan)),
    # ... or inf
    (stack_two(), 1, lambda v: _shadow(v.depth, v.instance_map, 2, 6, np.inf)),
    # a chain of three with holes on every step: the bottom one still needs the top one removed first
    (CHAIN, 1, lambda v: _edge_invalid(v.depth, seed=3)),
    # the chain's middle object under a 9 px shadow of the top one
    (CHAIN, 2, lambda v: _shadow(v.depth, v.instance_map, 3, 9)),
    # two boxes side by side at one height, holes along their shared edge: still nothing on either
    (BESIDE, 1, lambda v: _shadow(v.depth, v.instance_map, 2, 3)),
]


@pytest.mark.parametrize("reasoner", ["geometric", "learned"])
@pytest.mark.parametrize("view,target,damage", DAMAGED)
def test_boundary_invalid_depth_gives_the_ideal_answer(reasoner, view, target, damage):
    ideal = _answer(reasoner, view, view.depth, target)
    damaged = damage(view)
    assert (~np.isfinite(damaged) | (damaged <= 0)).any()  # the damage is there
    assert _answer(reasoner, view, damaged, target) == ideal


# (how object 1's pixels along the shared edge are damaged, value written there)
ZEROED = [
    # zeros: read as a distance they would be "nearer than anything"
    ("zero", 0.0),
    # NaN
    ("nan", np.nan),
    # negative values from a bad driver
    ("negative", -1.0),
]


@pytest.mark.parametrize("reasoner", ["geometric", "learned"])
@pytest.mark.parametrize("kind,value", ZEROED)
def test_a_missing_pixel_never_makes_an_object_in_front(reasoner, kind, value):
    view = BESIDE
    d = view.depth.astype(np.float32).copy()
    d[:, 30:34][view.instance_map[:, 30:34] == 1] = value  # object 1's last 4 columns before object 2
    for target in (1, 2):
        assert _answer(reasoner, view, d, target) == [target], (kind, target)
    assert analyze(d, view.instance_map).relations == {}


def test_lost_depth_counts_as_a_shadow_only_beside_a_step():
    # a 6 px band lost on the lower box beside the upper one: a stereo shadow, counted on B's side
    view = stack_two()
    f = pair_features(_shadow(view.depth, view.instance_map, 2, 6), view.instance_map)
    assert _row(f, 1, 2)["b_shadow_share"] > 0.5
    # the same band between two boxes of one height: the valid depth either side agrees, no shadow
    f = pair_features(_shadow(BESIDE.depth, BESIDE.instance_map, 2, 3), BESIDE.instance_map)
    assert _row(f, 1, 2)["b_shadow_share"] < 0.1


def test_an_object_without_any_valid_depth_has_no_depth_gap():
    view = stack_two()
    d = np.where(view.instance_map == 2, 0, view.depth).astype(np.float32)  # the upper box gives no depth at all
    f = pair_features(d, view.instance_map)
    cols = [FEATURES.index(c) for c in ("median_depth_gap", "top_gap", "hull_gap", "near_4mm", "far_4mm")]
    assert len(f.pairs) == 2  # still candidates: the masks touch
    assert np.all(f.x[:, cols] == 0)
    assert analyze(d, view.instance_map).relations == {}


# (labels along a row, depth along it, start index, direction, reach, expected depth)
WALKS = [
    # valid where it starts: that value
    ([1, 1, 1, 1], [0.9, 0.8, 0.7, 0.6], 1, 1, 4, 0.8),
    # invalid start: the next valid pixel of the same object
    ([1, 1, 1, 1], [0.9, 0.0, 0.0, 0.6], 1, 1, 4, 0.6),
    # the walk stops where the object ends: another object's depth is never taken
    ([1, 1, 2, 2], [0.9, 0.0, 0.5, 0.5], 1, 1, 4, 0.0),
    # and at the reach
    ([1, 1, 1, 1, 1], [0.0, 0.0, 0.0, 0.0, 0.7], 0, 1, 3, 0.0),
    # walking left
    ([1, 1, 1, 1], [0.6, 0.0, 0.0, 0.9], 2, -1, 4, 0.6),
    # at the image edge
    ([1, 1, 1], [0.0, 0.0, 0.0], 2, 1, 4, 0.0),
]


@pytest.mark.parametrize("labels,depths,start,step,reach,expected", WALKS)
def test_side_depths_walks_inside_its_object(labels, depths, start, step, reach, expected):
    lab = np.array([labels], np.int32)
    d = clean_depth(np.array([depths], np.float32))
    got = side_depths(d.ravel(), lab.ravel(), np.array([start]), np.array([0]), np.array([start]), 0, step,
                      lab.shape, reach=reach)
    assert got[0] == pytest.approx(expected)


def test_side_depths_average_damps_noise():
    # three valid pixels 0.80, 0.82, 0.84: averaging 3 gives their mean, 1 the nearest
    lab = np.ones((1, 5), np.int32)
    d = np.array([[0.0, 0.80, 0.82, 0.84, 0.5]], np.float32)
    one = side_depths(d.ravel(), lab.ravel(), np.array([0]), np.array([0]), np.array([0]), 0, 1, lab.shape)
    three = side_depths(d.ravel(), lab.ravel(), np.array([0]), np.array([0]), np.array([0]), 0, 1, lab.shape, average=3)
    assert one[0] == pytest.approx(0.80) and three[0] == pytest.approx(0.82)


def _walk_one(d, lab, y, x, dy, dx, reach):
    """The rule spelt out pixel by pixel: the end itself if valid, else the first valid pixel of its object."""
    h, w = lab.shape
    if d[y, x] > 0:
        return d[y, x]
    for k in range(1, reach + 1):
        yy, xx = y + k * dy, x + k * dx
        if not (0 <= yy < h and 0 <= xx < w) or lab[yy, xx] != lab[y, x]:
            return 0.0
        if d[yy, xx] > 0:
            return d[yy, xx]
    return 0.0


# (direction dy, dx; reach): every direction the reasoners walk, near and far reach, reach 0
DIRECTIONS = [(0, 1, 10), (0, -1, 10), (1, 0, 10), (-1, 0, 10), (1, 1, 10), (-1, -1, 3), (1, -1, 10), (-1, 1, 1),
              (0, 1, 0)]


@pytest.mark.parametrize("dy,dx,reach", DIRECTIONS)
def test_side_depths_matches_the_pixel_by_pixel_walk(dy, dx, reach):
    # Blocky labels (walks leave objects), 60 % holes (walks go far), ends on every edge of the image.
    rng = np.random.default_rng([dy + 1, dx + 1, reach])
    lab = np.kron(rng.integers(1, 4, (6, 8)), np.ones((5, 5), np.int64)).astype(np.uint8)
    d = np.where(rng.random(lab.shape) < 0.6, 0.0, rng.uniform(0.5, 1.0, lab.shape)).astype(np.float32)
    ys, xs = np.nonzero(np.ones(lab.shape, bool))
    got = side_depths(d.ravel(), lab.ravel(), ys * lab.shape[1] + xs, ys, xs, dy, dx, lab.shape, reach=reach)
    want = np.array([_walk_one(d, lab, y, x, dy, dx, reach) for y, x in zip(ys, xs)], np.float32)
    assert got.dtype == np.float32 and got.tobytes() == want.tobytes()
    assert 0 < (got > 0).mean() < 1  # some ends found depth by walking, some found none


# (raw value, cleaned)
CLEAN = [(0.8, 0.8), (0.0, 0.0), (np.nan, 0.0), (np.inf, 0.0), (-np.inf, 0.0), (-0.5, 0.0)]


@pytest.mark.parametrize("raw,cleaned", CLEAN)
def test_clean_depth_makes_every_invalid_value_zero(raw, cleaned):
    assert clean_depth(np.array([[raw]], np.float64))[0, 0] == pytest.approx(cleaned)


def _row(f, b: int, a: int) -> dict[str, float]:
    k = [tuple(p) for p in f.pairs.tolist()].index((b, a))
    return dict(zip(FEATURES, f.x[k].tolist()))


def test_where_depth_is_lost_is_read_per_side():
    view = stack_two()  # box 2 lies over box 1
    ideal = _row(pair_features(view.depth, view.instance_map), 1, 2)
    assert ideal["valid_share"] == 1 and ideal["a_shadow_share"] == ideal["b_shadow_share"] == 0
    assert ideal["view_invalid_share"] == 0
    shadowed = pair_features(_shadow(view.depth, view.instance_map, 2, 6), view.instance_map)
    under, over = _row(shadowed, 1, 2), _row(shadowed, 2, 1)
    # The shadow lies on the lower box beside the upper one: lost on B's side of "1 under 2", A's side of the reverse.
    assert under["b_shadow_share"] > 0.2 and under["a_shadow_share"] == 0
    assert over["a_shadow_share"] == under["b_shadow_share"] and over["b_shadow_share"] == 0
    assert 0 < under["valid_share"] < 1 and 0 < under["view_invalid_share"] < 1


def test_ragged_masks_read_as_ragged():
    from unograsp.sim.segmenter import ragged

    view = stack_two()
    clean = _row(pair_features(view.depth, view.instance_map), 1, 2)["view_raggedness"]
    frayed = ragged(view.instance_map.astype(np.int32), np.random.default_rng(0))
    assert _row(pair_features(view.depth, frayed), 1, 2)["view_raggedness"] > 1.3 * clean > 0
