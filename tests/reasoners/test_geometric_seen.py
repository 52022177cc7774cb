"""The geometric reasoner under a real camera's occlusion shadow: the band says who is in front."""

from __future__ import annotations

import numpy as np
import pytest

from unograsp.reasoners.boundary_depth import REACH
from unograsp.reasoners.geometric import GeometricParams, analyze
from unograsp.reasoners.geometric_seen import RowDepth, shadow_depths
from unograsp.testing.drawn import Shape, random_scene, view_from_shapes

# (labels along a row, depth along it (0 = missing), end column, own id, other id, other end's depth,
#  shadow side, expected depth)
ROWS = [
    # a band on object 1 left of object 2, closed by 1's own depth: that depth
    ([1, 1, 1, 1, 2, 2], [0.9, 0, 0, 0, 0.8, 0.8], 3, 1, 2, 0.8, "left", 0.9),
    # the same band, but the camera's shadows fall on the right: not a shadow of 2
    ([1, 1, 1, 1, 2, 2], [0.9, 0, 0, 0, 0.8, 0.8], 3, 1, 2, 0.8, "right", 0.0),
    # shadows not read at all
    ([1, 1, 1, 1, 2, 2], [0.9, 0, 0, 0, 0.8, 0.8], 3, 1, 2, 0.8, "none", 0.0),
    # the band runs off 1 onto a floor behind 2: the floor's depth stands for 1's
    ([0, 1, 1, 1, 2, 2], [0.95, 0, 0, 0, 0.8, 0.8], 3, 1, 2, 0.8, "left", 0.95),
    # ... but a surface in front of 2 there is no shadow's end: nothing
    ([0, 1, 1, 1, 2, 2], [0.75, 0, 0, 0, 0.8, 0.8], 3, 1, 2, 0.8, "left", 0.0),
    # ... nor one less than the gap behind it
    ([0, 1, 1, 1, 2, 2], [0.802, 0, 0, 0, 0.8, 0.8], 3, 1, 2, 0.8, "left", 0.0),
    # the first depth towards the caster is a third object's: not 2's shadow
    ([1, 1, 1, 3, 2, 2], [0.9, 0, 0, 0.7, 0.8, 0.8], 2, 1, 2, 0.8, "left", 0.0),
    # missing depth across the whole row on that side (a dark object, no end to the band): nothing
    ([1, 1, 1, 1, 2, 2], [0, 0, 0, 0, 0.8, 0.8], 3, 1, 2, 0.8, "left", 0.0),
]


@pytest.mark.parametrize("labels,depth,x,own,other,other_depth,side,expected", ROWS)
def test_shadow_depths_along_a_row(labels, depth, x, own, other, other_depth, side, expected):
    lab, d = np.array([labels], dtype=np.int32), np.array([depth], dtype=np.float32)
    got = shadow_depths(RowDepth(d), d.ravel(), lab.ravel(), np.array([0]), np.array([x]), np.array([own]),
                        np.array([other]), np.array([other_depth], dtype=np.float32), side, 0.004)
    assert got[0] == pytest.approx(expected)


# A wide lower box (1) with a tall box (2) on its right end: the tall box's shadow on box 1, `width`
# pixels left of it, is wider than the walk to valid pixels (boundary_depth.REACH) may go.
LOWER, UPPER = (5, 5, 70, 30), (45, 10, 80, 35)


def _shadowed(width: int, lower_depth: float = 0.9, upper_depth: float = 0.7):
    view = view_from_shapes((40, 90), [Shape(1, LOWER, depth=lower_depth), Shape(2, UPPER, depth=upper_depth)])
    d = view.depth.astype(np.float32).copy()
    near = view.instance_map == 2
    band = np.zeros(d.shape, bool)
    for k in range(1, width + 1):  # the shadow lies in the rows of the box casting it, on its left
        band[:, :-k] |= near[:, k:]
    d[band & (view.instance_map == 1)] = 0
    return view, d


@pytest.mark.parametrize("width", [REACH + 2, 2 * REACH, 30])
def test_a_shadow_wider_than_the_walk_still_gives_the_edge(width):
    view, d = _shadowed(width)
    ideal = _votes(view.depth, view.instance_map, "left")
    assert _votes(d, view.instance_map, "none")[0] < ideal[0]  # the walk alone loses the band's crossings
    assert _votes(d, view.instance_map, "left") == ideal  # read beyond the shadow, each says 2 is in front
    assert (1, 2) in analyze(d, view.instance_map).relations


def _votes(depth, inst, side):
    """(crossings of objects 1 and 2 with depth on both ends, those saying 2 is nearer by the vote gap)."""
    from unograsp.reasoners.boundary_depth import clean_depth
    from unograsp.reasoners.geometric import _crossings

    la, lb, diff, *_ = _crossings(np.ascontiguousarray(inst, dtype=np.int32), clean_depth(depth), 2, 1, side, 0.004)
    pair = ((la == 1) & (lb == 2)) | ((la == 2) & (lb == 1))
    two_nearer = np.where(la == 2, diff, -diff)[pair] >= 0.004  # diff > 0: the first end is nearer
    return int(pair.sum()), int(two_nearer.sum())


def test_an_object_without_depth_is_not_read_in_front_of_its_neighbour():
    # object 2 lies on object 1 but gives no depth at all (white, saturated): the band of missing
    # depth is 2 itself, which reaches past the search on its left, so nothing says 1 is in front
    view = view_from_shapes((40, 150), [Shape(1, (60, 5, 140, 30), depth=0.9), Shape(2, (5, 10, 70, 35), depth=0.8)])
    d = np.where(view.instance_map == 2, 0, view.depth).astype(np.float32)
    assert (2, 1) not in analyze(d, view.instance_map).relations


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shadows_change_nothing_on_depth_without_holes(seed):
    # rendered depth has no missing pixel: reading shadows or not gives the same analysis
    view = random_scene(seed, n_objects=(3, 10), shape_hw=(120, 160)).views[0]
    left = analyze(view.depth, view.instance_map)
    none = analyze(view.depth, view.instance_map, GeometricParams(shadow_side="none"))
    assert {k: (r.ratio, r.share) for k, r in left.relations.items()} == \
        {k: (r.ratio, r.share) for k, r in none.relations.items()}


def test_a_boundary_with_ties_keeps_its_length():
    # a segmenter gave a strip of object 2's pixels (at 2's depth) the id of object 1: those crossings
    # tie, so the decided votes undercount the boundary; the masks do not
    view, _ = _shadowed(0)
    inst = view.instance_map.copy()
    inst[10:30, UPPER[0]:UPPER[0] + 2] = 1
    votes = analyze(view.depth, inst, GeometricParams(boundary_from_masks=False)).relations[(1, 2)]
    masks = analyze(view.depth, inst).relations[(1, 2)]
    assert masks.strength > votes.strength


def test_an_unknown_shadow_side_is_refused():
    view, d = _shadowed(12)
    with pytest.raises(ValueError, match="shadow_side"):
        analyze(d, view.instance_map, GeometricParams(shadow_side="up"))


def test_the_reasoner_refuses_an_unknown_shadow_side_at_start():
    from unograsp.reasoners.geometric import GeometricReasoner

    with pytest.raises(ValueError, match="shadow_side"):
        GeometricReasoner(shadow_side="up")
    assert GeometricReasoner(shadow_side="none").params.shadow_side == "none"
