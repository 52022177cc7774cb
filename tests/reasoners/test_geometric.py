"""The geometric reasoner: right on simple stacks, parseable always, blind to amodal masks and GT."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from unograsp.obstruction import compute_graph
from unograsp.query import target_query
from unograsp.reasoners import make
from unograsp.reasoners.base import Request
from unograsp.reasoners.failures import FailedOutput
from unograsp.unobench.marks import label_points
from unograsp.reasoners.geometric import GeometricParams, analyze
from unograsp.testing.drawn import Shape, random_scene, stack_two, view_from_shapes
from unograsp.traces import NLP_SYSTEM_PROMPT, parse_nlp, parse_som, question, som_system_prompt

from support import gl_ok


def _request(view, target: int, setting: str = "som", names=None, **extra) -> Request:
    text = f"object {target}" if setting == "som" else names[target][0]
    prompt = som_system_prompt("ratio_point") if setting == "som" else NLP_SYSTEM_PROMPT
    return Request(image_id=extra.pop("image_id", 1), image_path="", question=question(text, 0), target_text=text,
                   setting=setting, system_prompt=prompt, depth=view.depth, instance_map=view.instance_map,
                   names=names, **extra)


def _names(view):
    # unique per image, as the benchmark's names are (the id stands in for a spatial word)
    return {i: (f"{o.colour} {o.category} number {i}", label_points(view.instance_map, [i])[i])
            for i, o in view.objects.items() if (view.instance_map == i).any()}


def _tops(view, target):
    return sorted(target_query(compute_graph(view).obstructed_by_map(), target).tops)


# (view, target, expected answer, expected paths)
STACKS = [
    # the docstring case: red box 1 under blue book 2 on the right
    (stack_two(), 1, [2], [[2, 1]]),
    # the upper object is free: it answers itself
    (stack_two(), 2, [2], [[2]]),
    # ids swapped: the lower object has the larger id
    (stack_two(lower_id=7, upper_id=3), 7, [3], [[3, 7]]),
    # vertical overlap instead of horizontal
    (stack_two((60, 40), lower_box=(5, 5, 30, 35), upper_box=(10, 25, 35, 55)), 1, [2], [[2, 1]]),
    # a small upper object fully inside the lower one (its hole cuts no outline)
    (view_from_shapes((50, 50), [Shape(1, (5, 5, 45, 45), depth=0.9), Shape(2, (18, 18, 32, 32), depth=0.85)]),
     1, [2], [[2, 1]]),
    # a thin upper object, 1 cm above: the smallest gap the defaults see
    (stack_two(upper_depth=0.89), 1, [2], [[2, 1]]),
    # a chain of three, each lying across the corner of the one below: 1 under 2 under 3
    (view_from_shapes((65, 65), [Shape(1, (5, 5, 30, 30), depth=0.9), Shape(2, (20, 20, 45, 45), depth=0.85),
                                 Shape(3, (35, 35, 60, 60), depth=0.8)]), 1, [3], [[3, 2, 1]]),
    # two separate objects: nothing is obstructed
    (view_from_shapes((40, 80), [Shape(1, (5, 5, 30, 30), depth=0.9), Shape(2, (45, 5, 75, 30), depth=0.8)]),
     1, [1], [[1]]),
]


@pytest.mark.parametrize("view,target,answer,paths", STACKS)
def test_simple_stacks_som(view, target, answer, paths):
    out = make("geometric").reason([_request(view, target)])[0]
    parsed = parse_som(out, target, protocol="strict")
    assert parsed.ok and parsed.answer == answer and parsed.paths == paths
    assert answer == _tops(view, target)  # the drawn ground truth agrees


@pytest.mark.parametrize("view,target,answer,paths", STACKS)
def test_simple_stacks_nlp(view, target, answer, paths):
    names = _names(view)
    out = make("geometric").reason([_request(view, target, "nlp", names=names)])[0]
    parsed = parse_nlp(out, target, view.instance_map, protocol="strict")
    assert parsed.ok and parsed.answer == answer and parsed.paths == paths


def test_ratio_and_point_are_estimated():
    # stack_two: 200 of the lower box's 750 pixels hidden (4/15); the visible L-shape's convex hull
    # sees only part of the hidden corner, so the estimate is a lower bound; the point lies in the overlap
    rel = analyze(stack_two().depth, stack_two().instance_map).relations[(1, 2)]
    assert 0.1 <= rel.ratio <= 4 / 15
    x, y = rel.point
    assert 25 <= x < 35 and 10 <= y < 30


@pytest.mark.parametrize("style", ["none", "ratio_only", "degree_only", "point_only", "ratio_point"])
def test_style_follows_the_system_prompt(style):
    # style=auto reads the style off the prompt and writes it (e.g. a ratio only when asked for)
    req = _request(stack_two(), 1)
    req.system_prompt = som_system_prompt(style)
    out = make("geometric").reason([req])[0]
    assert parse_som(out, 1, protocol="strict").answer == [2]
    assert ("%" in out) == (style in ("ratio_only", "ratio_point"))
    assert ("contact point" in out) == (style in ("point_only", "ratio_point"))


def test_never_reads_amodal_masks_or_the_answer():
    # Two piles that look the same from the camera but differ underneath: the lower box of B runs
    # further under the upper one, so the GT ratios differ; the reasoner's output must not.
    a = view_from_shapes((40, 70), [Shape(1, (5, 5, 35, 30), depth=0.9), Shape(2, (25, 5, 60, 35), depth=0.8)])
    b = view_from_shapes((40, 70), [Shape(1, (5, 5, 50, 30), depth=0.9), Shape(2, (25, 5, 60, 35), depth=0.8)])
    assert np.array_equal(a.instance_map, b.instance_map) and np.array_equal(a.depth, b.depth)
    assert compute_graph(a).edges[(1, 2)].ratio != compute_graph(b).edges[(1, 2)].ratio
    full = _request(a, 1, rgb=a.rgb, query_object=1)
    bare = _request(b, 1, image_id=2)  # nothing but depth and the visible map; no query_object
    lying = _request(a, 1, image_id=3, query_object=2)  # a wrong recorded answer id changes nothing
    r = make("geometric")
    outs = r.reason([full, bare, lying])
    assert outs[0] == outs[1] == outs[2]
    assert r.inputs <= {"depth", "instance_map", "names", "rgb", "intrinsics"}


def test_cache_follows_the_image_content():
    # a robot loop sends each new frame under the same id and path: the answer must follow the pixels
    r = make("geometric")
    stacked, apart = stack_two(), view_from_shapes((40, 60), [Shape(1, (5, 5, 20, 30), depth=0.9),
                                                              Shape(2, (35, 10, 55, 35), depth=0.8)])
    first = parse_som(r.reason([_request(stacked, 1, image_id=0)])[0], 1).answer
    second = parse_som(r.reason([_request(apart, 1, image_id=0)])[0], 1).answer
    assert (first, second) == ([2], [1])


@pytest.mark.parametrize("request_edit,needle", [
    # SoM text without an object id
    (lambda q: setattr(q, "target_text", "the red thing"), "object N"),
    # an NLP name that is in no name table
    (lambda q: (setattr(q, "setting", "nlp"), setattr(q, "names", {1: ("red box", (10, 10))}),
                setattr(q, "target_text", "purple elephant")), "matches no name"),
])
def test_unanswerable_requests_fail_softly(request_edit, needle):
    req = _request(stack_two(), 1)
    request_edit(req)
    out = make("geometric").reason([req])[0]
    assert isinstance(out, FailedOutput) and needle in out.error


def test_unknown_setting_is_a_usage_error():
    from unograsp.errors import UsageError

    with pytest.raises(UsageError, match="min_gapp"):
        make("geometric", min_gapp=0.1)


@pytest.mark.parametrize("seed", range(8))
def test_random_piles_parse_in_both_settings(seed):
    # every query of a random drawn pile gets an answer that parses strictly, and it names real ids
    view = random_scene(seed, n_objects=(3, 10), shape_hw=(120, 160)).views[0]
    names = _names(view)
    r = make("geometric")
    for t in names:
        som = parse_som(r.reason([_request(view, t)])[0], t, protocol="strict")
        nlp = parse_nlp(r.reason([_request(view, t, "nlp", names=names, image_id=99)])[0], t,
                        view.instance_map, protocol="strict")
        assert som.ok and nlp.ok and som.answer and set(som.answer) <= set(names)
        assert nlp.answer == som.answer  # the two settings share one analysis


def test_random_piles_mostly_right():
    # on 30 random drawn piles, the answers match the drawn ground truth for most queries. Flat
    # axis-aligned boxes are a hard case for the hull rule (a box covering a full side of another
    # cuts no corner, which looks like a taller neighbour), so the bar is below the MuJoCo figure.
    r = make("geometric")
    right = total = 0
    for seed in range(30):
        view = random_scene(seed, n_objects=(3, 8), shape_hw=(120, 160)).views[0]
        for t in _names(view):
            total += 1
            got = parse_som(r.reason([_request(view, t, image_id=seed)])[0], t).answer
            right += got == _tops(view, t)
    assert right / total >= 0.8, (right, total)


@pytest.mark.parametrize("params,edge", [
    # the defaults see the 10 cm step
    ({}, True),
    # a boundary gap above the step: the hull rule (A inside B's hull, nearer) still finds it
    ({"min_gap": 0.2}, True),
    # both gaps above the step: no edge
    ({"min_gap": 0.2, "hull_min_gap": 0.2}, False),
    # an edge needs more of A inside B's hull than the 100 pixels there are
    ({"min_hull_pixels": 500, "hull_min_frac": 0}, False),
    # a hidden-ratio floor above the estimate drops it
    ({"min_ratio": 0.5}, False),
])
def test_params_change_the_decision(params, edge):
    view = stack_two()
    assert ((1, 2) in analyze(view.depth, view.instance_map, GeometricParams(**params)).relations) == edge


@pytest.mark.sim
@pytest.mark.skipif(not gl_ok(), reason="needs MuJoCo and a working headless GL")
def test_generated_mujoco_stacks(tmp_path):
    # a few rendered bins: where every true relation is clear (>= 8 % hidden) the inferred graph is exact
    from unograsp.scene import iter_scene_dirs, load_scene

    gen = subprocess.run([sys.executable, "-m", "unograsp.cli", "generate", "--out", str(tmp_path), "--scenes", "8",
                          "--objects", "4-6", "--size", "320x240", "--views", "top", "--seed", "3", "--quiet",
                          "--assets", "primitives"], capture_output=True, text=True, timeout=600)
    assert gen.returncode == 0, gen.stderr
    clear = 0
    for d in iter_scene_dirs(tmp_path):
        for view in load_scene(d).views:
            gt = compute_graph(view)
            if any(e.ratio < 0.08 for e in gt.edges.values()):
                continue  # a faint relation: not a simple stack
            got = analyze(view.depth, view.instance_map).relations
            assert set(got) == set(gt.edges), (d.name, set(got), set(gt.edges))
            clear += bool(gt.edges)
            for t in gt.nodes:  # the SoM answers parse and match
                out = make("geometric").reason([_request(view, t)])[0]
                assert parse_som(out, t, protocol="strict").answer == _tops(view, t)
    assert clear >= 1  # at least one real stack among them


@pytest.mark.parametrize("seed, scale, offset", [
    (0, 1, 1023),        # just at the renumbering threshold
    (1, 7919, 60001),    # ids of 60001 and up: (max id + 1)^2 pair tables would need 27 GiB
    (2, 1, 2**31 - 64),  # near the top of int32
])
def test_huge_instance_ids_give_the_same_analysis(seed, scale, offset):
    from unograsp.reasoners.geometric import analyze
    from unograsp.testing.drawn import random_scene

    view = random_scene(seed, n_objects=(4, 8), shape_hw=(120, 160)).views[0]
    small = analyze(view.depth, view.instance_map)
    ids = view.instance_map.astype(np.int64)
    big = analyze(view.depth, np.where(ids > 0, ids * scale + offset, 0))

    def up(i):
        return int(i) * scale + offset

    assert big.nodes == [up(n) for n in small.nodes]
    assert {k: (r.obstructed, r.obstructor, r.ratio, r.point) for k, r in big.relations.items()} == {
        (up(b), up(a)): (up(b), up(a), r.ratio, r.point) for (b, a), r in small.relations.items()}
    assert big.label_points == {up(k): p for k, p in small.label_points.items()}
