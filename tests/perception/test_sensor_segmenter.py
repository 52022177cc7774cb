"""Sensor and segmenter models: their statistics, their repeatability, the perception spec.

Scenes are drawn planes and boxes with known depths, so each statistic has a
value computed by hand from the model's documented parameters.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from unograsp.sim import segmenter as S
from unograsp.sim.perception import (degrade_view, is_identity, parse_perception,
                                     perception_seed)
from unograsp.sim.sensor import SENSORS, axial_noise_m, degrade_depth, step_edges
from unograsp.testing.drawn import Shape, view_from_shapes

F = 600.0  # focal length in pixels of the synthetic views


def _textured(h, w, seed=0):
    """A mid-grey RGB with strong random texture: no dark, shiny or plain surface, so no holes."""
    rng = np.random.default_rng(seed)
    return rng.integers(60, 200, size=(h, w, 3), dtype=np.uint8)


def _box_scene(z_front=0.6, z_back=1.0, h=60, w=120, box=(50, 10, 90, 50)):
    depth = np.full((h, w), z_back, np.float32)
    x0, y0, x1, y1 = box
    depth[y0:y1, x0:x1] = z_front
    return depth


# ------------------------------------------------------------------ depth noise

@pytest.mark.parametrize("name,z", [
    ("stereo", 0.5),             # near: sub-millimetre
    ("stereo", 1.0),             # σ_z grows with z² (×4 from 0.5 m)
    ("stereo", 2.0),             # ×16 from 0.5 m
    ("structured_light", 0.4),   # the 1.2 mm floor of Nguyen et al.
    ("structured_light", 1.2),   # + 1.9 mm · 0.64
    ("structured_light", 2.0),   # + 1.9 mm · 2.56, where the 1/8 px disparity grid adds its share
])
def test_noise_std_grows_with_depth_as_specified(name, z):
    model = SENSORS[name]
    depth = np.full((240, 240), z, np.float32)
    out = degrade_depth(name, depth, _textured(240, 240), F, F, 120, 120, seed=7)
    err = out[out > 0].astype(np.float64) - z
    # Expected: the model's axial σ plus the quantisation grids' uniform error (step² / 12).
    var = float(axial_noise_m(model, np.float64(z), F)) ** 2
    if model.disparity_step_px:
        var += (z * z * model.disparity_step_px / (F * model.baseline_m)) ** 2 / 12
    if model.depth_step_m:
        var += model.depth_step_m ** 2 / 12
    assert (out > 0).mean() > 0.95  # a textured plane is measured almost everywhere
    assert abs(err.mean()) < 0.1 * np.sqrt(var) + 2e-4
    assert err.std() == pytest.approx(np.sqrt(var), rel=0.12)


def test_stereo_noise_follows_the_disparity_formula():
    # σ_z = z²·σ_d/(f·b): at 1 m, f = 600 px, b = 0.12 m, σ_d = 0.3 px that is 4.17 mm.
    assert axial_noise_m(SENSORS["stereo"], np.float64(1.0), 600.0) == pytest.approx(1.0 * 0.3 / 72.0)
    # Nguyen et al. 2012 at 1 m: 1.2 mm + 1.9 mm · 0.36.
    assert axial_noise_m(SENSORS["structured_light"], np.float64(1.0), 600.0) == pytest.approx(0.0012 + 0.0019 * 0.36)


# ------------------------------------------------------------------ invalid pixels at steps

@pytest.mark.parametrize("name,z_front,z_back", [
    ("stereo", 0.6, 1.0),            # a 40 cm step: a band f·b·(1/0.6 − 1/1.0) = 48 px wide
    ("stereo", 0.8, 0.9),            # a 10 cm step: 10 px
    ("structured_light", 0.6, 1.0),  # projector 75 mm: 30 px
    ("structured_light", 0.7, 0.75),  # a 5 cm step: 4.3 px
])
def test_invalid_pixels_lie_on_the_shadow_side_of_a_step(name, z_front, z_back):
    box = (60, 10, 100, 50)
    depth = _box_scene(z_front, z_back, h=60, w=160, box=box)
    out = degrade_depth(name, depth, _textured(60, 160), F, F, 80, 30, seed=3)
    band = F * SENSORS[name].baseline_m * (1 / z_front - 1 / z_back)
    rows = slice(box[1] + 2, box[3] - 2)  # away from the top and bottom edges
    left = out[rows, : box[0] - 1] == 0   # background left of the box, the edge pixel excepted
    right = out[rows, box[2] + 1:] == 0
    widths = left.sum(axis=1) + 1  # the edge pixel left out above is invalid too
    # The band is on the left (the second camera or projector sits to the right), of the width
    # the baseline implies, and touches the box; the right side has no shadow at all.
    assert np.all(np.abs(widths - band) <= 1.5), (widths, band)
    assert left[:, -(int(round(band)) - 2):].all()  # contiguous, against the box
    assert not right.any()


def test_structured_light_removes_the_flying_pixels_of_every_edge():
    depth = _box_scene(0.7, 0.72)  # a 2 cm step: no shadow wider than a pixel, both edge sides mixed
    out = degrade_depth("structured_light", depth, _textured(*depth.shape), F, F, 60, 30, seed=1)
    edges = step_edges(depth.astype(np.float64), depth > 0)
    assert edges.sum() > 100
    assert (out[edges] == 0).all()  # every pixel next to the step is removed, as the firmware does
    assert (out[~edges] > 0).mean() > 0.97


@pytest.mark.parametrize("rgb_kind,expect_holes", [
    ("textured", False),   # a well-lit textured surface is measured
    ("dark", True),        # black surfaces: no pattern / no match
    ("saturated", True),   # a specular highlight (every channel saturated)
])
def test_holes_follow_the_surface(rgb_kind, expect_holes):
    h, w = 80, 80
    rgb = {"textured": _textured(h, w), "dark": np.full((h, w, 3), 5, np.uint8),
           "saturated": np.full((h, w, 3), 255, np.uint8)}[rgb_kind]
    for name in ("stereo", "structured_light"):
        out = degrade_depth(name, np.full((h, w), 0.8, np.float32), rgb, F, F, 40, 40, seed=5)
        lost = float((out == 0).mean())
        assert (lost > 0.02) == expect_holes, (name, lost)


def test_invalid_input_stays_invalid_and_ideal_is_identity():
    depth = _box_scene()
    depth[5, 5], depth[6, 6] = 0.0, np.nan
    ideal = degrade_depth("ideal", depth, None, F, F, 60, 30, seed=0)
    assert ideal[5, 5] == 0 and ideal[6, 6] == 0
    assert np.array_equal(ideal[depth > 0], depth[depth > 0])
    for name in ("stereo", "structured_light"):
        out = degrade_depth(name, depth, None, F, F, 60, 30, seed=0)
        assert out[5, 5] == 0 and out[6, 6] == 0 and out.dtype == np.float32


# ------------------------------------------------------------------ segmenters

def _touching_view(colours):
    """Objects 1 and 2 touch (side by side), 3 stands apart; colours per id."""
    return view_from_shapes((60, 120), [
        Shape(1, (5, 10, 35, 50), depth=0.8, rgb=colours[0]),
        Shape(2, (35, 10, 65, 50), depth=0.8, rgb=colours[1]),
        Shape(3, (85, 10, 115, 50), depth=0.8, rgb=colours[2]),
    ])


@pytest.mark.parametrize("colours,can_merge", [
    (((200, 40, 40),) * 3, True),                            # all the same red: only 1 and 2 touch
    (((200, 40, 40), (40, 40, 200), (200, 40, 40)), False),  # 1 and 2 differ in colour, 3 does not touch
])
def test_a_merge_only_joins_touching_objects_of_similar_colour(colours, can_merge):
    view = _touching_view(colours)
    merged = 0
    for seed in range(40):
        seg, mapping = S.degrade_instances("realistic", view.instance_map, view.rgb, view.depth, seed)
        for sid, ids in mapping.items():
            if len(ids) > 1:
                merged += 1
                assert ids == (1, 2)           # only the touching pair
                assert sid in ids              # it keeps one of its objects' ids
        assert set(mapping) == set(np.unique(seg).tolist()) - {0}
    assert (merged > 0) == can_merge


@pytest.mark.parametrize("area_px,visible,can_miss", [
    (64, 1.0, True),       # 8x8: small
    (1600, 0.1, True),     # large in the image but 90 % hidden
    (1600, 1.0, False),    # large and in plain view: never missed
    (1600, None, False),   # visible share unknown: only size can make it missed
])
def test_a_miss_only_removes_small_or_mostly_hidden_objects(area_px, visible, can_miss):
    side = int(np.sqrt(area_px))
    inst = np.zeros((80, 120), np.int32)
    inst[10:10 + side, 10:10 + side] = 4
    inst[10:50, 70:110] = 7  # a large visible neighbour, never missed
    fractions = None if visible is None else {4: visible, 7: 1.0}
    missed = 0
    for seed in range(40):
        seg, mapping = S.degrade_instances("realistic", inst, None, None, seed, fractions)
        assert 7 in mapping
        missed += 4 not in mapping
        if 4 not in mapping:
            assert not np.any(seg == 4)
    assert (missed > 0) == can_miss
    if can_miss:
        assert 8 <= missed <= 32  # MISS_P = 0.5 over 40 draws


def test_a_split_cuts_a_thin_object_and_gives_the_part_a_fresh_id():
    inst = np.zeros((60, 200), np.int32)
    inst[25:35, 10:190] = 3   # 180 x 10: thin
    inst[5:20, 10:40] = 9     # 30 x 15: not thin
    split = 0
    for seed in range(30):
        seg, mapping = S.degrade_instances("realistic", inst, None, None, seed, {3: 1.0, 9: 1.0, 12: 0.0})
        fresh = [s for s in mapping if s not in (3, 9)]
        for s in fresh:
            assert s > 12 and mapping[s] == (3,)  # above every object id, pointing at the thin one
        split += bool(fresh)
    assert 5 <= split <= 25


@pytest.mark.parametrize("name,changed_lo,changed_hi", [
    ("ideal", 0.0, 0.0),     # unchanged
    ("ragged", 0.4, 0.6),    # half of the boundary pixels: 25 % neighbour + 25 % background
])
def test_ragged_changes_only_boundary_pixels(name, changed_lo, changed_hi):
    view = _touching_view(((200, 40, 40), (40, 200, 40), (40, 40, 200)))
    seg, mapping = S.degrade_instances(name, view.instance_map, view.rgb, view.depth, seed=2)
    inst = view.instance_map
    boundary = (S.boundary_neighbour(inst, np.random.default_rng(0)) >= 0) & (inst != 0)
    assert not np.any(seg[~boundary & (inst != 0)] != inst[~boundary & (inst != 0)])
    share = float((seg[boundary] != inst[boundary]).mean())
    assert changed_lo <= share <= changed_hi
    assert is_identity(mapping)


@pytest.mark.parametrize("name", [
    "ideal",       # ids renumbered, pixels untouched
    "realistic",   # after merges, splits, misses and bleeding: the mapping says what each new id stands for
])
def test_relabelled_ids_are_fresh_and_map_back_to_the_same_segmentation(name):
    view = _touching_view(((200, 40, 40),) * 3)  # 1 and 2 may merge
    fractions = {1: 1.0, 2: 1.0, 3: 1.0}
    for seed in range(20):
        plain, pmap = S.degrade_instances(name, view.instance_map, view.rgb, view.depth, seed, fractions)
        seg, mapping = S.degrade_instances(name, view.instance_map, view.rgb, view.depth, seed, fractions,
                                           relabel=True)
        assert set(mapping) == set(np.unique(seg).tolist()) - {0}
        assert min(mapping) > 3                                  # no segment id is any object's id
        # The same pixels, each segment standing for the object its unrelabelled segment stands for.
        back = np.zeros_like(seg)
        for s, ids in mapping.items():
            back[seg == s] = S.stands_for(s, mapping)
        plain_back = np.zeros_like(plain)
        for s in pmap:
            plain_back[plain == s] = S.stands_for(s, pmap)
        assert np.array_equal(back, plain_back)
        assert sorted(sorted(ids) for ids in mapping.values()) == sorted(sorted(ids) for ids in pmap.values())


def test_relabelled_ids_change_with_the_seed_and_repeat_with_it():
    view = _touching_view(((200, 40, 40), (40, 200, 40), (40, 40, 200)))
    draws = [S.degrade_instances("realistic", view.instance_map, view.rgb, view.depth, seed, relabel=True)[1]
             for seed in (5, 5, 6, 7)]
    assert draws[0] == draws[1]                                   # the same frame key: the same ids
    own = [{S.stands_for(s, m): s for s in m} for m in draws]
    assert len({tuple(sorted(o.items())) for o in own}) > 1       # other keys: other ids for the same objects


# ------------------------------------------------------------------ repeatability and the spec

def test_same_seed_same_bytes_and_seeds_from_keys():
    view = _touching_view(((200, 40, 40),) * 3)
    p = parse_perception("stereo+realistic")
    a, ma = degrade_view(view, p, perception_seed(view.scene_id, view.view_id))
    b, mb = degrade_view(view, p, perception_seed(view.scene_id, view.view_id))
    c, _ = degrade_view(view, p, perception_seed(view.scene_id, view.view_id + 1))
    assert a.depth.tobytes() == b.depth.tobytes() and a.instance_map.tobytes() == b.instance_map.tobytes()
    assert ma == mb
    assert a.depth.tobytes() != c.depth.tobytes()
    # Labels stay: the amodal objects are the same objects; only the observation changed.
    assert a.objects is view.objects and a.meta["perception"] == "stereo+realistic"


def test_perception_seed_is_stable_across_processes():
    # Pinned: SHA-256 of "scene_7\x1f0" (first 8 bytes, big-endian). A change here breaks every
    # stored degraded bench's identity.
    assert perception_seed("scene_7", 0) == 0x6B1A57D3799AEAF4
    code = "from unograsp.sim.perception import perception_seed as p; print(p('scene_7', 0))"
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": str(h)}).stdout.strip() for h in (1, 2)}
    assert outs == {str(perception_seed("scene_7", 0))}


@pytest.mark.parametrize("text,sensor,segmenter,name", [
    ("ideal", "ideal", "ideal", "ideal"),                       # nothing degraded
    ("stereo", "stereo", "ideal", "stereo"),                    # a sensor alone
    ("ragged", "ideal", "ragged", "ragged"),                    # a segmenter alone
    ("stereo+ragged", "stereo", "ragged", "stereo+ragged"),     # both
    ("ragged+structured_light", "structured_light", "ragged", "structured_light+ragged"),  # any order
    ("ideal+realistic", "ideal", "realistic", "realistic"),     # an explicit ideal part
])
def test_parse_perception(text, sensor, segmenter, name):
    p = parse_perception(text)
    assert (p.sensor, p.segmenter, p.name) == (sensor, segmenter, name)
    assert parse_perception(p.name) == p


@pytest.mark.parametrize("text", [
    "lidar",            # unknown
    "stereo+stereo",    # two sensors
    "ragged+realistic",  # two segmenters
    "",                 # nothing named
    "stereo+",          # an empty part
])
def test_parse_perception_refuses(text):
    with pytest.raises(ValueError):
        parse_perception(text)
