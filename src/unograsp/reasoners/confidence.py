"""Confidences of perception reasoners: per-edge probabilities, the graph they imply, and the answer's confidence.

A reasoner that knows how sure it is returns a :class:`ScoredOutput`: the
trace text (a ``str``, so every caller that wants only the text is
unchanged) with the answer's confidence and the probability of each pair
it considered. ``unograsp infer`` writes both beside the text.

From independent edge probabilities, :func:`acyclic_graph` keeps the edges
at or above a threshold and breaks each cycle at its least probable edge (a
pile has no cycles), a greedy stand-in for the most probable acyclic graph.
:class:`GraphSampler` draws graphs from the same probabilities and says,
per target, how often a drawn graph gives the same objects to remove first
as the answer does: the raw answer confidence a calibration then maps to a
probability.
"""

from __future__ import annotations

from typing import Iterable, Mapping

import numpy as np

from unograsp.obstruction import find_cycle


class ScoredOutput(str):
    """A trace text with the answer's confidence and its edge probabilities.

    Attributes:
        confidence: P(the named objects are the correct next removals), or None when unknown.
        edges: ``"A over B"`` (A lies over B: B is obstructed by A) -> probability, for every pair the
            reasoner considered (:func:`edge_key`).
        other: the probability of an edge between a pair not listed (measured on held-out views).
    """

    confidence: float | None
    edges: dict[str, float]
    other: float

    def __new__(cls, text: str, confidence: float | None, edges: Mapping[tuple[int, int], float],
                other: float = 0.0) -> "ScoredOutput":
        obj = super().__new__(cls, text)
        obj.other = float(other)
        obj.confidence = None if confidence is None else float(confidence)
        obj.edges = {edge_key(b, a): round(float(p), 4) for (b, a), p in sorted(edges.items())}
        return obj

    def fields(self) -> dict:
        """What a prediction record carries beside the text."""
        out: dict = {"edge_probs": self.edges, "edge_prob_other": round(self.other, 6)}
        if self.confidence is not None:
            out["confidence"] = round(self.confidence, 4)
        return out


def edge_key(b: int, a: int) -> str:
    """The written name of the edge "B is obstructed by A": ``"A over B"``, in the order of
    ``obs_information.json`` (``obj1`` over ``obj2``) and of the drawn arrows (from B up to A)."""
    return f"{int(a)} over {int(b)}"


def parse_edge_key(key: str) -> tuple[int, int] | None:
    """``"A over B"`` -> (B, A), the internal (obstructed, obstructor) pair; None for anything else.

    The older key ``"B>A"`` (B obstructed by A), written before the one notation, is read too.
    """
    text = str(key)
    a, sep, b = text.partition(" over ")
    if not sep:
        b, sep, a = text.partition(">")
    if not sep or not b.strip().isdigit() or not a.strip().isdigit():
        return None
    return int(b), int(a)


def acyclic_graph(probs: Mapping[tuple[int, int], float], threshold: float) -> dict[tuple[int, int], float]:
    """Edges ``(b, a)`` with probability >= threshold, each cycle broken at its least probable edge."""
    edges = {k: float(p) for k, p in probs.items() if p >= threshold and k[0] != k[1]}
    while True:
        adj: dict[int, list[int]] = {}
        for b, a in edges:
            adj.setdefault(b, []).append(a)
        cycle = find_cycle(adj)
        if cycle is None:
            return edges
        ring = [(cycle[i], cycle[(i + 1) % len(cycle)]) for i in range(len(cycle))]
        del edges[min(ring, key=lambda k: (edges[k], k))]


class GraphSampler:
    """Graphs drawn from independent edge probabilities, and each target's top set in every draw.

    Args:
        nodes: the view's ids.
        probs: ``(b, a)`` -> P(B obstructed by A); pairs not given never occur.
        samples: graphs drawn.
        seed: the draw's seed (the same inputs give the same confidences).
    """

    def __init__(self, nodes: Iterable[int], probs: Mapping[tuple[int, int], float], samples: int = 256,
                 seed: int = 0) -> None:
        self.nodes = sorted(int(n) for n in nodes)
        self.index = {n: i for i, n in enumerate(self.nodes)}
        n = len(self.nodes)
        keys = [(b, a) for (b, a) in probs if b in self.index and a in self.index and b != a]
        p = np.array([probs[k] for k in keys], dtype=np.float64)
        rng = np.random.default_rng(seed)
        on = rng.random((samples, len(keys))) < p[None, :]
        adj = np.zeros((samples, n, n), dtype=bool)
        if keys:
            bi = np.array([self.index[b] for b, _ in keys])
            ai = np.array([self.index[a] for _, a in keys])
            adj[:, bi, ai] = on
        reach = adj | np.eye(n, dtype=bool)[None]
        for _ in range(max(1, int(np.ceil(np.log2(max(n, 2)))) + 1)):  # transitive closure by squaring
            nxt = reach | (np.matmul(reach.astype(np.float32), reach.astype(np.float32)) > 0)
            if np.array_equal(nxt, reach):
                break
            reach = nxt
        self._tops = reach & ~adj.any(axis=2)[:, None, :]  # (sample, target, node): reachable and unobstructed

    def agreement(self, target: int, tops: Iterable[int]) -> float:
        """The share of drawn graphs whose top set for ``target`` is exactly ``tops``."""
        if target not in self.index:
            return 0.0
        want = np.zeros(len(self.nodes), dtype=bool)
        for t in tops:
            if t not in self.index:
                return 0.0
            want[self.index[t]] = True
        return float((self._tops[:, self.index[target], :] == want[None]).all(axis=1).mean())
