"""Obstruction ratios, contact points, degrees, cycles and edge rows (spec §1)."""

import numpy as np
import pytest

from unograsp.obstruction import (Edge, ObstructionGraph, compute_graph, degree_word, pairwise_ratios)
from unograsp.scene import ObjectInstance, View
from unograsp.testing.drawn import Shape, random_scene, view_from_shapes


@pytest.mark.parametrize("ratio, word", [
    (0.0, "slightly"),
    (0.0999, "slightly"),
    (0.10, "partially"),    # lower bounds belong to the next word
    (0.3999, "partially"),
    (0.40, "mostly"),
    (0.6999, "mostly"),
    (0.70, "heavily"),
    (1.0, "heavily"),
])
def test_degree_word(ratio, word):
    assert degree_word(ratio) == word
    assert Edge(1, 2, ratio, (0, 0)).degree == word


def three_layer_view(with_object_depth):
    """B (id 1) under A (id 2) under C (id 3), C in front of both over part of their overlap.

    B: x 0..9, y 0..9 (100 px), 0.9 m.  A: x 5..14, y 0..9 (100 px), 0.8 m.
    C: x 5..9, y 0..3 (20 px), 0.7 m: it lies inside the A/B overlap (x 5..9, 50 px).
    """
    return view_from_shapes((20, 30), [
        Shape(1, (0, 0, 10, 10), depth=0.9),
        Shape(2, (5, 0, 15, 10), depth=0.8),
        Shape(3, (5, 0, 10, 4), depth=0.7),
    ], with_object_depth=with_object_depth)


@pytest.mark.parametrize("with_object_depth, expected", [
    # with depth A hides the whole overlap (50 px of B) although C covers 20 of them;
    # centroid (7, 4.5) ties between (7, 4) and (7, 5): row-major first
    (True, {(1, 2): (0.5, (7, 4)), (1, 3): (0.2, (7, 1)), (2, 3): (0.2, (7, 1))}),
    # without depth only A's visible pixels count: x 5..9, y 4..9 = 30 px, centroid (7, 6.5)
    (False, {(1, 2): (0.3, (7, 6)), (1, 3): (0.2, (7, 1)), (2, 3): (0.2, (7, 1))}),
])
def test_hand_drawn_ratios_with_third_object_in_front(with_object_depth, expected):
    view = three_layer_view(with_object_depth)
    got = pairwise_ratios(view)  # None: decided by the depth crops' presence
    assert got.keys() == expected.keys()
    for key, (ratio, point) in expected.items():
        assert got[key][0] == pytest.approx(ratio)
        assert got[key][1] == point
    # forcing the visible-mask rule on a view with depth gives the without-depth numbers
    if with_object_depth:
        assert pairwise_ratios(view, use_object_depth=False)[(1, 2)][0] == pytest.approx(0.3)


def test_contact_point_inside_nonconvex_hidden_region():
    # A is an L lying over B: the hidden region's centroid (about (5.5, 12.5)) is not hidden
    a = np.zeros((30, 30), bool)
    a[:20, :4] = True
    a[16:20, :20] = True
    b = np.zeros((30, 30), bool)
    b[:20, :20] = True
    inst = np.where(a, 2, np.where(b, 1, 0)).astype(np.int32)
    v = View("s", 0, inst, objects={1: ObjectInstance.from_full(1, b, np.where(b, 0.9, np.inf)),
                                    2: ObjectInstance.from_full(2, a, np.where(a, 0.8, np.inf))})
    ys, xs = np.nonzero(a)
    assert not a[int(round(ys.mean())), int(round(xs.mean()))]
    for use_depth in (True, False):
        ratio, (x, y) = pairwise_ratios(v, use_object_depth=use_depth)[(1, 2)]
        assert ratio == pytest.approx(a.sum() / 400)
        assert a[y, x]
        # it is the hidden pixel nearest the centroid
        d = (xs - xs.mean()) ** 2 + (ys - ys.mean()) ** 2
        assert (x - xs.mean()) ** 2 + (y - ys.mean()) ** 2 == pytest.approx(d.min())


def test_tilted_objects_make_a_two_cycle():
    # A is tilted: nearer than B on the left half of their overlap, farther on the right
    view = view_from_shapes((20, 40), [
        Shape(1, (0, 0, 30, 10), depth=0.85),
        Shape(2, (10, 0, 40, 10), depth=(0.85, 0.01, 0.0)),  # 0.85 at x = 25
    ])
    g = compute_graph(view)
    assert set(g.edges) == {(1, 2), (2, 1)}
    assert g.has_cycle and sorted(g.find_cycle()) == [1, 2]


@pytest.mark.parametrize("edges, cycle", [
    # a chain has no cycle
    ({(1, 2): 0.5, (2, 3): 0.5}, None),
    # a 2-cycle
    ({(1, 2): 0.5, (2, 1): 0.5}, [1, 2]),
    # a 3-cycle behind an acyclic entry edge
    ({(4, 1): 0.5, (1, 2): 0.5, (2, 3): 0.5, (3, 1): 0.5}, [1, 2, 3]),
    # a diamond is acyclic
    ({(1, 2): 0.5, (1, 3): 0.5, (2, 4): 0.5, (3, 4): 0.5}, None),
    # a self-loop
    ({(2, 2): 0.5}, [2]),
])
def test_find_cycle(edges, cycle):
    g = ObstructionGraph([1, 2, 3, 4], {k: Edge(k[0], k[1], r, (0, 0)) for k, r in edges.items()})
    assert g.find_cycle() == cycle
    assert g.has_cycle == (cycle is not None)


def test_graph_accessors_threshold_and_rows():
    view = three_layer_view(True)
    g = compute_graph(view, min_edge_ratio=0.25)  # keeps only A over B (0.5)
    assert list(g.edges) == [(1, 2)]
    full = compute_graph(view)
    assert full.obstructors(1) == [2, 3] and full.obstructors(3) == []
    assert full.obstructed_by_map() == {1: [2, 3], 2: [3], 3: []}
    assert full.filtered(0.25).edges == g.edges
    # visible fractions: B 50/100, A 80/100, C whole
    assert full.visible_fraction == {1: 0.5, 2: 0.8, 3: 1.0}
    rows = full.to_rows("s", 3)
    assert rows[0] == {"scene_id": "s", "view_id": 3, "obj1": 2, "obj2": 1, "mask_ratio": 0.5,
                       "point": {"x": 7, "y": 4}}
    back = ObstructionGraph.from_edge_rows(rows)
    assert back.nodes == [1, 2, 3] and back.edges == full.edges
    assert ObstructionGraph.from_edge_rows(rows, nodes=[1, 2, 3, 9]).obstructed_by_map()[9] == []


@pytest.mark.parametrize("hidden_px, kept", [
    # 1 of 100 pixels: exactly min_edge_ratio, kept
    (1, True),
    # none hidden: no pair at all
    (0, False),
])
def test_min_edge_ratio_is_inclusive(hidden_px, kept):
    shapes = [Shape(1, (0, 0, 10, 10), depth=0.9)]
    if hidden_px:
        shapes.append(Shape(2, (9, 9, 12, 12), depth=0.8))
    g = compute_graph(view_from_shapes((15, 15), shapes), min_edge_ratio=0.01)
    assert ((1, 2) in g.edges) == kept


def test_missing_and_empty_masks():
    inst = np.zeros((10, 10), np.int32)
    inst[0:5, 0:5] = 1
    inst[2:4, 2:4] = 3  # object 3 has no amodal mask but is visible over object 1
    full = np.zeros((10, 10), bool)
    full[0:5, 0:5] = True
    objects = {
        1: ObjectInstance.from_full(1, full),
        2: ObjectInstance(2, bbox=(6, 6, 8, 8), amodal_crop=np.zeros((2, 2), bool)),  # empty mask
        3: ObjectInstance(3),
    }
    view = View("s", 0, inst, objects=objects)
    g = compute_graph(view)  # no depth crops: visible-mask rule
    assert list(g.edges) == [(1, 3)] and g.edges[(1, 3)].ratio == pytest.approx(4 / 25)
    assert g.visible_fraction == {1: 21 / 25, 2: 0.0, 3: 1.0}
    # with depth forced, objects with a mask but no depth crop are an error
    with pytest.raises(ValueError, match="no depth crop"):
        pairwise_ratios(view, use_object_depth=True)
    # an empty view
    assert compute_graph(View("s", 0, np.zeros((4, 4), np.int32))).edges == {}


def brute_force(view, use_depth):
    """Per-pixel reference: full-image masks, every ordered pair, no shortcuts."""
    hw = view.shape
    masks = {i: o.amodal_mask(hw) for i, o in view.objects.items()}
    depths = {i: o.object_depth(hw) for i, o in view.objects.items()}
    out = {}
    for b in view.objects:
        for a in view.objects:
            if a == b or not masks[b].any():
                continue
            if use_depth:
                hidden = masks[a] & masks[b] & (depths[a] < depths[b])
            else:
                hidden = masks[b] & (view.instance_map == a)
            if hidden.any():
                ys, xs = np.nonzero(hidden)
                out[(b, a)] = (hidden.sum() / masks[b].sum(), hidden, (xs.mean(), ys.mean()))
    return out


def tilted_random_view(seed):
    """Random overlapping tilted shapes, so depth orders cross inside overlaps."""
    rng = np.random.default_rng(seed)
    shapes = []
    for i in range(1, 9):
        x0, y0 = rng.integers(0, 60), rng.integers(0, 45)
        w, h = rng.integers(4, 40), rng.integers(4, 30)
        shapes.append(Shape(i, (int(x0), int(y0), int(x0 + w), int(y0 + h)), kind=("rect", "ellipse")[i % 2],
                            depth=(float(rng.uniform(0.5, 0.9)), float(rng.normal(0, 0.005)),
                                   float(rng.normal(0, 0.005)))))
    return view_from_shapes((60, 80), shapes)


@pytest.mark.parametrize("make_view", [
    # random piles (constant depths, stacked)
    *[(lambda s=s: random_scene(s, shape_hw=(90, 120)).views[0]) for s in range(6)],
    # tilted random shapes (crossing depths, cycles possible)
    *[(lambda s=s: tilted_random_view(s)) for s in range(6)],
])
def test_matches_brute_force(make_view):
    view = make_view()
    for use_depth in (True, False):
        got = pairwise_ratios(view, use_object_depth=use_depth)
        ref = brute_force(view, use_depth)
        assert got.keys() == ref.keys()
        for key, (ratio, hidden, (cx, cy)) in ref.items():
            r, (x, y) = got[key]
            assert r == pytest.approx(ratio, abs=1e-12)
            assert hidden[y, x]
            d = (np.nonzero(hidden)[1] - cx) ** 2 + (np.nonzero(hidden)[0] - cy) ** 2
            assert (x - cx) ** 2 + (y - cy) ** 2 == pytest.approx(d.min(), abs=1e-9)
