"""Target-centric graph and the answer to one query (spec §2).

For a target t, G_t is everything reachable from t along obstructed-by
edges. Its ancestors are G_t without t, its top set the ancestors that
nothing obstructs (free to grasp now), and its paths every simple path from
t to a top, written top first and target last. Difficulty follows the
paper's table from k_min (the shortest path's edge count) and the number of
paths.

``target_query`` answers one target; ``ViewQueries`` answers every target of
a view with the same values, sharing the paths above each object (the builder's
fast path).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

from unograsp.difficulty import LEVELS as DIFFICULTIES, NO_OCC, difficulty  # noqa: F401 (re-exported)
from unograsp.obstruction import ObstructionGraph, find_cycle

DEFAULT_MAX_PATHS = 10_000


@dataclass(frozen=True)
class TargetQuery:
    """The answer to "what must be removed first to grasp target?".

    Attributes:
        target: the target id.
        ancestors: every object the target transitively depends on, sorted.
        tops: the ancestors nothing obstructs, sorted; (target,) when unobstructed.
        paths: top first, target last, sorted; ((target,),) when unobstructed.
            At most max_paths of them when ``capped``.
        depends_on: the target's direct obstructors, sorted.
        k_min, k_max: fewest and most edges on a path.
        num_paths: the number of paths, exact even when ``paths`` is capped.
        difficulty: one of DIFFICULTIES, from k_min and num_paths.
        capped: True when there are more than max_paths paths.
    """

    target: int
    ancestors: tuple[int, ...]
    tops: tuple[int, ...]
    paths: tuple[tuple[int, ...], ...]
    depends_on: tuple[int, ...]
    k_min: int
    k_max: int
    num_paths: int
    difficulty: str
    capped: bool = False

    def to_gt_row(self, image_id: int, scene_id: str, view_id: int) -> dict:
        """The spec §4 GT row."""
        return {
            "image_id": image_id, "scene_id": scene_id, "view_id": view_id,
            "query_object": self.target,
            "occlusion_paths": [list(p) for p in self.paths],
            "top_objects": list(self.tops),
            "depends_on": list(self.depends_on),
            "k_min": self.k_min, "k_max": self.k_max, "num_paths": self.num_paths,
            "new_difficulty": self.difficulty,
        }


def _reachable(adj: Mapping[int, tuple[int, ...]], target: int) -> list[int]:
    seen, stack = {target}, [target]
    while stack:
        for nxt in adj.get(stack.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return sorted(seen)


def target_query(obstructed_by: Mapping[int, Iterable[int]] | ObstructionGraph, target: int,
                 max_paths: int = DEFAULT_MAX_PATHS) -> TargetQuery:
    """Ancestors, tops, paths and difficulty of one target.

    Args:
        obstructed_by: node -> its direct obstructors, or a graph. A node
            missing from the mapping has no obstructors.
        target: the queried object.
        max_paths: keep at most this many paths (the shortest is always
            kept); more marks the query ``capped``. Counts and k values are
            exact regardless, by dynamic programming over the DAG.

    Raises:
        ValueError: the target's subgraph has a cycle, or max_paths < 1.
    """
    if max_paths < 1:
        raise ValueError(f"max_paths must be at least 1, got {max_paths}")
    if isinstance(obstructed_by, ObstructionGraph):
        obstructed_by = obstructed_by.obstructed_by_map()
    adj = {int(k): tuple(sorted(set(int(a) for a in v))) for k, v in obstructed_by.items()}
    sub = _reachable(adj, target)
    sub_adj = {n: adj.get(n, ()) for n in sub}
    cycle = find_cycle(sub_adj)
    if cycle is not None:
        raise ValueError(f"target {target}: obstruction cycle {cycle}")
    if not sub_adj[target]:
        return TargetQuery(target, (), (target,), ((target,),), (), 0, 0, 1, NO_OCC, False)

    # Per node: fewest and most edges to a top, and the number of paths to tops,
    # filled sinks first (a reverse topological order of the DAG).
    shortest: dict[int, int] = {}
    longest: dict[int, int] = {}
    count: dict[int, int] = {}
    for node in _postorder(sub_adj, target):
        nxt = sub_adj[node]
        if not nxt:
            shortest[node], longest[node], count[node] = 0, 0, 1
        else:
            shortest[node] = 1 + min(shortest[m] for m in nxt)
            longest[node] = 1 + max(longest[m] for m in nxt)
            count[node] = sum(count[m] for m in nxt)
    paths = _enumerate(sub_adj, target, shortest, max_paths)
    ancestors = tuple(n for n in sub if n != target)
    tops = tuple(n for n in ancestors if not sub_adj[n])
    k_min, num = shortest[target], count[target]
    return TargetQuery(target, ancestors, tops, tuple(sorted(paths)), sub_adj[target], k_min,
                       longest[target], num, difficulty(k_min, num), num > max_paths)


def _postorder(adj: Mapping[int, tuple[int, ...]], root: int, skip: Mapping | set = frozenset()) -> list[int]:
    """Nodes reachable from root and not in skip, each after everything it reaches (iterative DFS)."""
    order, seen = [], {root}
    stack = [(root, iter(adj.get(root, ())))]
    while stack:
        node, it = stack[-1]
        nxt = next(it, None)
        if nxt is None:
            order.append(node)
            stack.pop()
        elif nxt not in seen and nxt not in skip:
            seen.add(nxt)
            stack.append((nxt, iter(adj.get(nxt, ()))))
    return order


def _enumerate(adj: Mapping[int, tuple[int, ...]], target: int, shortest: Mapping[int, int],
               max_paths: int) -> list[tuple[int, ...]]:
    """Up to max_paths target-to-top paths, returned top first.

    Neighbours are tried nearest-top first, so the first path found is a
    shortest one and a capped list still shows k_min. In a DAG every path
    is simple and every maximal path ends at a top.
    """
    order = {n: sorted(v, key=lambda m: (shortest[m], m)) for n, v in adj.items()}
    out: list[tuple[int, ...]] = []
    path = [target]
    stack = [iter(order[target])]
    while stack and len(out) < max_paths:
        nxt = next(stack[-1], None)
        if nxt is None:
            stack.pop()
            path.pop()
            continue
        path.append(nxt)
        if order[nxt]:
            stack.append(iter(order[nxt]))
        else:
            out.append(tuple(reversed(path)))
            path.pop()
    return out


class ViewQueries:
    """Every target query of one view, sharing the work between targets.

    ``target_query`` walks each target's paths afresh, so in a dense pile the
    paths above an object are enumerated once per object below it. Here the
    per-node values (fewest and most edges to a top, path count, ancestors
    and the sorted paths) are filled once per node and reused: a node's paths
    are its obstructors' paths with the node appended. ``query(t)`` returns
    exactly what ``target_query(obstructed_by, t, max_paths)`` does, errors
    included.

    A capped target (more than max_paths paths) takes ``target_query``'s own
    search, which stops after max_paths paths; every obstructor of an
    uncapped target is uncapped, so a shared list never exceeds max_paths.

    Args:
        obstructed_by: node -> its direct obstructors, or a graph (as for ``target_query``).
        max_paths: the path cap of every query (as for ``target_query``).

    Raises:
        ValueError: max_paths < 1.
    """

    def __init__(self, obstructed_by: Mapping[int, Iterable[int]] | ObstructionGraph,
                 max_paths: int = DEFAULT_MAX_PATHS):
        if max_paths < 1:
            raise ValueError(f"max_paths must be at least 1, got {max_paths}")
        if isinstance(obstructed_by, ObstructionGraph):
            obstructed_by = obstructed_by.obstructed_by_map()
        self.max_paths = max_paths
        self._adj = {int(k): tuple(sorted(set(int(a) for a in v))) for k, v in obstructed_by.items()}
        # One check for the whole view: only a cyclic view needs the per-target check.
        self._acyclic = find_cycle(self._adj) is None
        self._shortest: dict[int, int] = {}
        self._longest: dict[int, int] = {}
        self._count: dict[int, int] = {}
        self._above: dict[int, frozenset[int]] = {}  # the node's ancestors
        self._paths: dict[int, list[tuple[int, ...]]] = {}  # sorted, uncapped nodes only
        self._queries: dict[int, TargetQuery] = {}

    def query(self, target: int) -> TargetQuery:
        """The query of one target (memoised).

        Raises:
            ValueError: the target's subgraph has a cycle.
        """
        target = int(target)
        q = self._queries.get(target)
        if q is not None:
            return q
        adj = self._adj
        self._check(target)
        direct = adj.get(target, ())
        if not direct:
            q = TargetQuery(target, (), (target,), ((target,),), (), 0, 0, 1, NO_OCC, False)
        else:
            self._fill(target)
            k_min, num = self._shortest[target], self._count[target]
            if num > self.max_paths:
                # Rare (a huge pile): target_query's own search, which stops after max_paths.
                sub_adj = {n: adj.get(n, ()) for n in _reachable(adj, target)}
                paths = tuple(sorted(_enumerate(sub_adj, target, self._shortest, self.max_paths)))
            else:
                paths = tuple(self._sorted_paths(target))
            ancestors = tuple(sorted(self._above[target]))
            tops = tuple(n for n in ancestors if not adj.get(n))
            q = TargetQuery(target, ancestors, tops, paths, direct, k_min, self._longest[target], num,
                            difficulty(k_min, num), num > self.max_paths)
        self._queries[target] = q
        return q

    def ancestors(self, target: int) -> tuple[int, ...]:
        """The query's ``ancestors`` without enumerating its paths (cheap, for filters).

        Raises:
            ValueError: the target's subgraph has a cycle (as ``query``).
        """
        target = int(target)
        self._check(target)
        self._fill(target)
        return tuple(sorted(self._above[target]))

    def _check(self, target: int) -> None:
        """Raise target_query's ValueError when the target reaches a cycle."""
        if self._acyclic or target in self._count:  # a filled node reaches no cycle
            return
        sub = _reachable(self._adj, target)
        cycle = find_cycle({n: self._adj.get(n, ()) for n in sub})
        if cycle is not None:
            raise ValueError(f"target {target}: obstruction cycle {cycle}")

    def _fill(self, root: int) -> None:
        """Edges to a top (fewest, most), path count and ancestors of root and all it reaches."""
        if root in self._count:
            return
        shortest, longest, count, above = self._shortest, self._longest, self._count, self._above
        for n in _postorder(self._adj, root, count):
            obs = self._adj.get(n, ())
            if not obs:
                shortest[n], longest[n], count[n], above[n] = 0, 0, 1, frozenset()
                continue
            shortest[n] = 1 + min(shortest[m] for m in obs)
            longest[n] = 1 + max(longest[m] for m in obs)
            count[n] = sum(count[m] for m in obs)
            above[n] = frozenset(obs).union(*(above[m] for m in obs))

    def _sorted_paths(self, root: int) -> list[tuple[int, ...]]:
        """Every path of an uncapped root, sorted (the obstructors' sorted paths, extended)."""
        paths = self._paths
        if root in paths:  # filled as another target's ancestor
            return paths[root]
        for n in _postorder(self._adj, root, paths):
            obs = self._adj.get(n, ())
            if not obs:
                paths[n] = [(n,)]
                continue
            tail = (n,)
            # Each obstructor's list is sorted and stays sorted when extended, so this
            # sort only merges those runs.
            paths[n] = sorted([p + tail for m in obs for p in paths[m]])
        return paths[root]


def all_target_queries(obstructed_by: Mapping[int, Iterable[int]] | ObstructionGraph,
                       max_paths: int = DEFAULT_MAX_PATHS) -> dict[int, TargetQuery]:
    """``target_query`` of every node of a view, by one shared ``ViewQueries``.

    Args:
        obstructed_by: node -> its direct obstructors, or a graph; the nodes are
            the graph's nodes, or the mapping's keys and every obstructor id.
        max_paths: the path cap of every query.

    Returns:
        node -> its query, in id order; a node whose subgraph has a cycle (for
        which ``target_query`` raises) is left out.

    Raises:
        ValueError: max_paths < 1.
    """
    if isinstance(obstructed_by, ObstructionGraph):
        obstructed_by = obstructed_by.obstructed_by_map()
    view = ViewQueries(obstructed_by, max_paths)
    nodes = {int(k) for k in obstructed_by} | {int(a) for v in obstructed_by.values() for a in v}
    out: dict[int, TargetQuery] = {}
    for t in sorted(nodes):
        try:
            out[t] = view.query(t)
        except ValueError:  # reaches a cycle
            continue
    return out
