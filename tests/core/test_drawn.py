"""Drawn test scenes: z-buffering, crops, label points, random piles."""

import numpy as np
import pytest

from unograsp.obstruction import compute_graph
from unograsp.query import target_query
from unograsp.scene import load_scene, save_scene
from unograsp.testing.drawn import (BACKGROUND_RGB, COLOURS, Shape, random_scene, stack_two, staircase,
                                    view_from_shapes)


def test_rectangles_z_buffer_and_crops():
    view = view_from_shapes((20, 30), [
        Shape(1, (0, 0, 10, 10), depth=0.9),
        Shape(2, (5, 0, 15, 10), depth=0.8, colour="blue"),
    ])
    inst = view.instance_map
    assert inst.dtype == np.int32 and inst.shape == (20, 30)
    assert (inst[:10, :5] == 1).all() and (inst[:10, 5:15] == 2).all()
    assert inst[10:].max() == 0 and inst[:, 15:].max() == 0
    # scene depth: nearest surface, floor (1.0 m default) elsewhere
    assert view.depth[0, 7] == pytest.approx(0.8) and view.depth[0, 2] == pytest.approx(0.9)
    assert view.depth[15, 25] == pytest.approx(1.0)
    o1 = view.objects[1]
    assert o1.bbox == (0, 0, 10, 10) and o1.amodal_crop.all() and o1.amodal_area == 100
    assert o1.depth_crop.dtype == np.float32 and np.allclose(o1.depth_crop, 0.9)
    assert (o1.category, o1.colour, o1.shape) == ("box", "red", "rectangular")
    assert view.rgb.dtype == np.uint8 and np.abs(view.rgb[15, 25].astype(int) - BACKGROUND_RGB).max() < 20
    # the blue shape's pixels are bluish, the red one's reddish
    assert view.rgb[5, 10, 2] > view.rgb[5, 10, 0] and view.rgb[5, 2, 0] > view.rgb[5, 2, 2]


@pytest.mark.parametrize("kind, box, expected_area", [
    # a 20x20 circle: pi * 10^2 = 314 within rasterisation error
    ("ellipse", (0, 0, 20, 20), 314),
    # a 40x10 ellipse: pi * 20 * 5 = 314
    ("ellipse", (0, 0, 40, 10), 314),
    # a rectangle covers its box exactly
    ("rect", (3, 4, 13, 9), 50),
])
def test_shape_areas(kind, box, expected_area):
    view = view_from_shapes((30, 50), [Shape(1, box, kind=kind, depth=0.5)])
    obj = view.objects[1]
    assert abs(obj.amodal_area - expected_area) <= 0.03 * expected_area
    assert np.count_nonzero(view.instance_map == 1) == obj.amodal_area
    crop = obj.amodal_crop
    assert (crop == crop[:, ::-1]).all() and (crop == crop[::-1, :]).all()  # pixel centres keep symmetry
    assert np.isinf(obj.depth_crop[~crop]).all() and np.isfinite(obj.depth_crop[crop]).all()


def test_plane_depth_and_tie_order():
    # a plane: 0.5 m at the box centre (10, 5), +0.01 m per pixel to the right
    view = view_from_shapes((10, 20), [Shape(1, (0, 0, 20, 10), depth=(0.5, 0.01, 0.0)),
                                       Shape(2, (0, 0, 20, 10), depth=(0.5, 0.01, 0.0))])
    d = view.objects[1].depth_crop
    assert d[0, 0] == pytest.approx(0.5 + 0.01 * (0.5 - 10), abs=1e-6)
    assert d[9, 19] == pytest.approx(0.5 + 0.01 * (19.5 - 10), abs=1e-6)
    # equal depth everywhere: the shape listed first owns every pixel
    assert (view.instance_map == 1).all()


def test_label_point_deep_inside_visible_mask():
    view = stack_two()
    for oid, obj in view.objects.items():
        x, y = obj.label_point
        assert view.instance_map[y, x] == oid
    # object 1 is visible over x 5..24, y 5..29: the deepest pixels sit on x 14/15, mid-height
    assert view.objects[1].label_point[0] in (14, 15) and 15 <= view.objects[1].label_point[1] <= 19


def test_options_and_edge_cases():
    shapes = [{"id": 1, "box": (0, 0, 10, 10), "depth": 0.9},
              {"id": 2, "box": (0, 0, 10, 10), "depth": 0.8},     # hides 1 completely
              {"id": 3, "box": (50, 50, 60, 60), "depth": 0.8}]   # off the image
    view = view_from_shapes((20, 20), shapes, with_object_depth=False, with_rgb=False, scene_id="s", view_id=3)
    assert view.rgb is None and (view.scene_id, view.view_id) == ("s", 3)
    assert all(o.depth_crop is None for o in view.objects.values())
    assert view.objects[1].label_point is None  # fully hidden
    assert not view.objects[3].has_amodal and view.objects[3].label_point is None


@pytest.mark.parametrize("shapes, message", [
    # duplicate ids
    ([Shape(1, (0, 0, 2, 2)), Shape(1, (2, 2, 4, 4))], "unique"),
    # background id 0 is reserved
    ([Shape(0, (0, 0, 2, 2))], "positive"),
])
def test_bad_ids(shapes, message):
    with pytest.raises(ValueError, match=message):
        view_from_shapes((5, 5), shapes)


@pytest.mark.parametrize("kwargs, message", [
    # unknown kind
    ({"kind": "star"}, "kind"),
    # unknown colour word without an rgb
    ({"colour": "mauve"}, "colour"),
])
def test_bad_shapes(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Shape(1, (0, 0, 2, 2), **kwargs)


def test_custom_rgb_keeps_word():
    s = Shape(1, (0, 0, 2, 2), colour="teal", rgb=(0, 128, 128))
    assert s.rgb == (0, 128, 128) and s.colour == "teal" and COLOURS["red"] == Shape(2, (0, 0, 1, 1)).rgb


def test_stack_two_and_staircase():
    g = compute_graph(stack_two())
    assert list(g.edges) == [(1, 2)] and g.edges[(1, 2)].ratio == pytest.approx(200 / 750)
    q = target_query(compute_graph(staircase(4)), 1)
    assert q.paths == ((4, 3, 2, 1),) and q.k_min == 3 and q.difficulty == "Hard"


def test_random_scene_is_deterministic():
    a, b = random_scene(7, shape_hw=(120, 160)), random_scene(7, shape_hw=(120, 160))
    assert a.scene_id == "drawn_7" and a.supports == b.supports and a.objects == b.objects
    va, vb = a.views[0], b.views[0]
    assert (va.instance_map == vb.instance_map).all() and (va.rgb == vb.rgb).all()
    assert (va.depth == vb.depth).all()
    assert any((random_scene(s, shape_hw=(120, 160)).views[0].instance_map != va.instance_map).any()
               for s in (8, 9))


def test_random_scene_structure():
    for seed in range(10):
        scene = random_scene(seed, n_objects=(3, 8), shape_hw=(120, 160), n_views=2)
        assert len(scene.views) == 2 and [v.view_id for v in scene.views] == [0, 1]
        view = scene.views[0]
        assert 3 <= len(view.objects) <= 8
        for o in view.objects.values():
            assert o.category and o.colour and o.shape
        for upper, lower in scene.supports:
            # the upper object rests on the lower: nearer, and its silhouette overlaps
            assert view.objects[upper].depth_crop.min() < view.objects[lower].depth_crop.min()
            both = view.objects[upper].amodal_mask(view.shape) & view.objects[lower].amodal_mask(view.shape)
            assert both.any()
        assert not compute_graph(view).has_cycle


def test_random_scenes_include_hard_queries():
    levels = set()
    for seed in range(30):
        view = random_scene(seed, shape_hw=(120, 160)).views[0]
        g = compute_graph(view)
        levels.update(target_query(g, t).difficulty for t in g.nodes)
    assert levels == {"No-Occ", "Easy", "Medium", "Hard"}


def test_random_scene_round_trips_through_native_format(tmp_path):
    scene = random_scene(3, n_objects=5, shape_hw=(60, 80))
    back = load_scene(save_scene(scene, tmp_path / "s"))
    v0, v1 = scene.views[0], back.views[0]
    assert (v0.instance_map == v1.instance_map).all() and back.supports == scene.supports
    assert compute_graph(v0).edges.keys() == compute_graph(v1).edges.keys()
