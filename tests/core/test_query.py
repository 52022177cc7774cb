"""Target queries: ancestors, tops, paths, k values and difficulty (spec §2)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from unograsp.obstruction import compute_graph
from unograsp.query import DIFFICULTIES, ViewQueries, all_target_queries, difficulty, target_query
from unograsp.testing.drawn import Shape, view_from_shapes


@pytest.mark.parametrize("k_min, num_paths, level", [
    (0, 1, "No-Occ"),   # unobstructed
    (1, 1, "Easy"),     # one direct obstructor
    (1, 2, "Medium"),   # k_min 1 with several paths
    (1, 7, "Medium"),
    (2, 1, "Medium"),   # k_min 2, |P| <= 2
    (2, 2, "Medium"),
    (2, 3, "Hard"),     # k_min 2, |P| > 2
    (3, 1, "Hard"),     # k_min >= 3
    (6, 4, "Hard"),
])
def test_difficulty_table(k_min, num_paths, level):
    assert difficulty(k_min, num_paths) == level
    assert level in DIFFICULTIES


@pytest.mark.parametrize("k_min, num_paths", [(-1, 1), (1, 0)])
def test_difficulty_rejects_impossible_values(k_min, num_paths):
    with pytest.raises(ValueError):
        difficulty(k_min, num_paths)


QUERY_CASES = [
    # light bulb o1, unobstructed (spec §2)
    ({1: [], 2: [1]}, 1, (), (1,), ((1,),), 0, 0, "No-Occ"),
    # stapler o2 under propeller o4 under toy gun o5 (spec §2)
    ({2: [4], 4: [5], 5: []}, 2, (4, 5), (5,), ((5, 4, 2),), 2, 2, "Medium"),
    # brown box o3 under soap pouch o6 and blue can o7, both free (spec §2)
    ({3: [7, 6], 6: [], 7: []}, 3, (6, 7), (6, 7), ((6, 3), (7, 3)), 1, 1, "Medium"),
    # one direct obstructor
    ({1: [2]}, 1, (2,), (2,), ((2, 1),), 1, 1, "Easy"),
    # a diamond: two paths of two edges to one top
    ({1: [2, 3], 2: [4], 3: [4]}, 1, (2, 3, 4), (4,), ((4, 2, 1), (4, 3, 1)), 2, 2, "Medium"),
    # a free obstructor and a chain: tops {2, 4}, mixed lengths
    ({1: [3, 2], 3: [4]}, 1, (2, 3, 4), (2, 4), ((2, 1), (4, 3, 1)), 1, 2, "Medium"),
    # a shortcut: 1 -> 2 -> 3 and 1 -> 3 directly; three levels, k_min 1
    ({1: [2, 3], 2: [3]}, 1, (2, 3), (3,), ((3, 1), (3, 2, 1)), 1, 2, "Medium"),
    # k_min 2 with three paths: Hard
    ({1: [2, 3, 4], 2: [5], 3: [5], 4: [5]}, 1, (2, 3, 4, 5), (5,),
     ((5, 2, 1), (5, 3, 1), (5, 4, 1)), 2, 2, "Hard"),
    # a chain of four edges
    ({1: [2], 2: [3], 3: [4], 4: [5]}, 1, (2, 3, 4, 5), (5,), ((5, 4, 3, 2, 1),), 4, 4, "Hard"),
    # a target missing from the mapping is unobstructed
    ({2: [3]}, 9, (), (9,), ((9,),), 0, 0, "No-Occ"),
    # a cycle elsewhere in the view does not matter
    ({1: [2], 5: [6], 6: [5]}, 1, (2,), (2,), ((2, 1),), 1, 1, "Easy"),
]


@pytest.mark.parametrize("graph, target, ancestors, tops, paths, k_min, k_max, level", QUERY_CASES)
def test_target_query_cases(graph, target, ancestors, tops, paths, k_min, k_max, level):
    q = target_query(graph, target)
    assert (q.target, q.ancestors, q.tops, q.paths) == (target, ancestors, tops, paths)
    assert (q.k_min, q.k_max, q.num_paths, q.difficulty, q.capped) == (k_min, k_max, len(paths), level, False)
    assert q.depends_on == tuple(sorted(graph.get(target, ())))


def test_scene4616_from_drawn_masks():
    # scene4616 view 3: target 4 (1000 px) hidden 4% by object 1 and 7% by object 3 (spec §2)
    view = view_from_shapes((60, 80), [
        Shape(4, (10, 10, 60, 30), depth=0.9),   # 50 x 20 = 1000 px
        Shape(1, (6, 10, 12, 30), depth=0.8),    # x 10..11 x 20 rows = 40 px = 4%
        Shape(3, (53, 10, 70, 20), depth=0.8),   # x 53..59 x 10 rows = 70 px = 7%
    ])
    g = compute_graph(view)
    q = target_query(g, 4)
    assert q.paths == ((1, 4), (3, 4)) and q.tops == (1, 3) and q.k_min == 1
    assert q.num_paths == 2 and q.difficulty == "Medium"
    assert g.edges[(4, 1)].ratio == pytest.approx(0.04) and g.edges[(4, 3)].ratio == pytest.approx(0.07)
    row = q.to_gt_row(123, "scene4616", 3)
    assert row == {"image_id": 123, "scene_id": "scene4616", "view_id": 3, "query_object": 4,
                   "occlusion_paths": [[1, 4], [3, 4]], "top_objects": [1, 3], "depends_on": [1, 3],
                   "k_min": 1, "k_max": 1, "num_paths": 2, "new_difficulty": "Medium"}


def test_cycle_in_target_subgraph_raises():
    with pytest.raises(ValueError, match="cycle"):
        target_query({1: [2], 2: [3], 3: [2]}, 1)
    with pytest.raises(ValueError, match="cycle"):
        target_query({1: [1]}, 1)


def ladder(n):
    """Target 0, n rungs of two nodes (2**n paths of n+1 edges to top 100), plus a 3-edge path via 200."""
    g = {0: [1, 2]}
    for k in range(n):
        a, b = 2 * k + 1, 2 * k + 2
        nxt = [2 * k + 3, 2 * k + 4] if k < n - 1 else [100]
        g[a], g[b] = list(nxt), list(nxt)
    g[0].append(200)  # the shortest route goes through the largest ids, last in id order
    g[200] = [201]
    g[201] = [100]
    return g


def test_capped_enumeration():
    g = ladder(12)  # 4096 ladder paths + 1 via 200
    q = target_query(g, 0, max_paths=50)
    assert q.capped and len(q.paths) == 50
    assert q.num_paths == 4097 and q.k_min == 3 and q.k_max == 13 and q.difficulty == "Hard"
    # the shortest path is kept although it is found last in id order
    assert (100, 201, 200, 0) in q.paths
    assert list(q.paths) == sorted(q.paths) and len(set(q.paths)) == 50
    full = target_query(g, 0)
    assert not full.capped and len(full.paths) == 4097 and set(q.paths) <= set(full.paths)


def test_input_forms_agree():
    view = view_from_shapes((30, 40), [Shape(1, (0, 0, 20, 20), depth=0.9),
                                       Shape(2, (10, 0, 30, 20), depth=0.8),
                                       Shape(3, (15, 5, 35, 15), depth=0.7)])
    g = compute_graph(view)
    assert target_query(g, 1) == target_query(g.obstructed_by_map(), 1)
    # unsorted, repeated obstructor lists give the same answer
    assert target_query({1: [3, 2, 3], 2: [3]}, 1) == target_query({1: [2, 3], 2: [3]}, 1)
    with pytest.raises(ValueError):
        target_query(g, 1, max_paths=0)


# ViewQueries: every target of a view at once, the same values as target_query.

@pytest.mark.parametrize("graph, target, ancestors, tops, paths, k_min, k_max, level", QUERY_CASES)
def test_view_queries_match_the_worked_cases(graph, target, ancestors, tops, paths, k_min, k_max, level):
    vq = ViewQueries(graph)
    q = vq.query(target)
    assert q == target_query(graph, target)
    assert (q.ancestors, q.tops, q.paths, q.k_min, q.k_max) == (ancestors, tops, paths, k_min, k_max)
    assert vq.ancestors(target) == ancestors and vq.query(target) is q  # memoised


@pytest.mark.parametrize("graph, cap, order", [
    # the ladder, capped: each target keeps target_query's first max_paths, then sorted
    (ladder(8), 7, [0, 1, 2, 3, 200]),
    # the same, the shared nodes queried before the target that reuses them
    (ladder(8), 7, [16, 14, 3, 1, 0]),
    # uncapped ladder: 256 + 1 paths of target 0 from its obstructors' lists
    (ladder(8), 10_000, [5, 0, 2]),
    # a cap of one path keeps the shortest
    (ladder(6), 1, [0, 1, 200]),
    # diamond chain: every node's count is a power of two
    ({1: [2, 3], 2: [4], 3: [4], 4: [5, 6], 5: [7], 6: [7]}, 3, [1, 4, 2, 7]),
])
def test_view_queries_match_target_query(graph, cap, order):
    vq = ViewQueries(graph, max_paths=cap)
    for t in order:
        q = vq.query(t)
        assert q == target_query(graph, t, max_paths=cap)
        assert q.capped == (q.num_paths > cap) and len(q.paths) == min(q.num_paths, cap)
        assert any(len(p) - 1 == q.k_min for p in q.paths)  # the shortest is always kept


@pytest.mark.parametrize("graph, target, message", [
    # a 2-cycle above the target
    ({1: [2], 2: [3], 3: [2]}, 1, "cycle"),
    # a self-loop on the target
    ({1: [1]}, 1, "cycle"),
])
def test_view_queries_raise_on_a_cycle_like_target_query(graph, target, message):
    vq = ViewQueries(graph)
    for ask in (vq.query, vq.ancestors):
        with pytest.raises(ValueError, match=message) as got:
            ask(target)
        with pytest.raises(ValueError) as want:
            target_query(graph, target)
        assert str(got.value) == str(want.value)


def test_view_queries_input_forms_and_bad_cap():
    view = view_from_shapes((30, 40), [Shape(1, (0, 0, 20, 20), depth=0.9),
                                       Shape(2, (10, 0, 30, 20), depth=0.8),
                                       Shape(3, (15, 5, 35, 15), depth=0.7)])
    g = compute_graph(view)
    for t in g.nodes:  # a graph, its map, and numpy ids all give target_query's answer
        assert ViewQueries(g).query(t) == ViewQueries(g.obstructed_by_map()).query(np.int64(t)) == target_query(g, t)
    with pytest.raises(ValueError):
        ViewQueries(g, max_paths=0)


@st.composite
def graphs(draw):
    """Small obstructed-by maps: mostly DAGs (edges to higher ids), some back edges make cycles."""
    n = draw(st.integers(1, 9))
    adj = {}
    for i in range(n):
        if draw(st.booleans()) or i == 0:
            up = draw(st.lists(st.integers(i + 1, i + 4), max_size=3)) if i < n - 1 else []
            back = draw(st.lists(st.integers(0, i), max_size=1)) if draw(st.integers(0, 5)) == 0 else []
            adj[i] = [m for m in up if m < n] + back
    return adj


@settings(max_examples=300, deadline=None)
@given(graphs(), st.sampled_from([1, 2, 3, 10_000]), st.randoms(use_true_random=False))
def test_view_queries_equal_target_query_on_random_graphs(adj, cap, rnd):
    targets = list(range(10))
    rnd.shuffle(targets)  # the order targets are asked in must not matter
    vq = ViewQueries(adj, max_paths=cap)
    for t in targets:
        answers = []
        for ask in (lambda: target_query(adj, t, max_paths=cap), lambda: vq.query(t), lambda: vq.ancestors(t)):
            try:
                answers.append(ask())
            except ValueError as exc:
                answers.append(str(exc))
        want, got, ancestors = answers
        assert got == want
        assert ancestors == (want if isinstance(want, str) else want.ancestors)


@pytest.mark.parametrize("graph, cap, nodes", [
    # spec §2 stapler chain: every node, the free one included
    ({2: [4], 4: [5], 5: []}, 10_000, [2, 4, 5]),
    # an obstructor missing from the keys is still a node
    ({1: [3, 2]}, 10_000, [1, 2, 3]),
    # a 2-cycle: the nodes on and below it are left out, the rest answered
    ({1: [2], 2: [3], 3: [2], 4: [5]}, 10_000, [4, 5]),
    # capped queries stay marked
    (ladder(5), 4, sorted(set(ladder(5)) | {100})),
])
def test_all_target_queries(graph, cap, nodes):
    got = all_target_queries(graph, max_paths=cap)
    assert list(got) == nodes
    assert all(got[t] == target_query(graph, t, max_paths=cap) for t in nodes)


# The writers share a per-path-list plan between calls; sentences must stay per call.

def test_writers_cache_plans_not_sentences():
    from unograsp.traces import write_nlp, write_som

    paths = ((3, 2, 1), (4, 1))
    a = {(1, 2): (0.5, (1, 2)), (2, 3): (0.05, (3, 4)), (1, 4): (0.2, (5, 6))}
    b = {(1, 2): (0.9, (7, 8)), (2, 3): (0.75, (9, 9)), (1, 4): None}
    first = write_som(paths, a, style="ratio_point")
    assert first == ("<think>Path1: Object 1 is occluded by object 2 at the contact point (1, 2) with the occlusion "
                     "ratio of 50%. Object 2 is occluded by object 3 at the contact point (3, 4) with the occlusion "
                     "ratio of 5%. Object 3 is not occluded. Path2: Object 1 is occluded by object 4 at the contact "
                     "point (5, 6) with the occlusion ratio of 20%. Object 4 is not occluded.</think>\n"
                     "<answer>[3, 4]</answer>")
    # the same ids with other relations: new sentences, same layout
    assert write_som(paths, b, style="ratio_point") == (
        "<think>Path1: Object 1 is occluded by object 2 at the contact point (7, 8) with the occlusion ratio of 90%. "
        "Object 2 is occluded by object 3 at the contact point (9, 9) with the occlusion ratio of 75%. Object 3 is "
        "not occluded. Path2: Object 1 is occluded by object 4. Object 4 is not occluded.</think>\n"
        "<answer>[3, 4]</answer>")
    # lists and numpy ids give the text of the tuples
    assert write_som([list(p) for p in paths], a, style="ratio_point") == first
    assert write_som([np.array(p) for p in paths], a, style="ratio_point") == first
    names = {1: ("cup", (1, 1)), 2: ("box", (2, 2)), 3: ("can", (3, 3)), 4: ("pen {0}", (4, 4))}
    assert write_nlp(((4, 1),), a, names) == (
        "<think>cup at (1, 1) is occluded by pen {0} at (4, 4) with the occlusion ratio of 20%. pen {0} at (4, 4) "
        "is not occluded.</think>\n<answer>[<points 4 4>pen {0}</points>]</answer>")  # braces in a name stay literal
    with pytest.raises(ValueError):
        write_som((), a)
    with pytest.raises(ValueError):
        write_som(((),), a)
