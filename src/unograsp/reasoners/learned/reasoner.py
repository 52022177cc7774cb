"""``--reasoner learned``: boosted trees over depth-and-mask pair features, calibrated, on the CPU.

Perception only, like the geometric reasoner: depth, the visible instance
map and (in NLP) the names the user speaks. Per view it scores every
candidate pair with the model (P(B obstructed by A), calibrated on held-out
scenes), keeps the most probable acyclic graph (:func:`acyclic_graph` at
the model's validated threshold), answers each target from that graph with
the traces writer the data uses, and says how sure it is: the share of
graphs drawn from the edge probabilities that give the same objects to
remove, mapped to a probability by the model's answer calibration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from unograsp.errors import UsageError
from unograsp.reasoners import register
from unograsp.reasoners.base import BaseReasoner, Request, ViewCache
from unograsp.reasoners.confidence import GraphSampler, ScoredOutput, acyclic_graph
from unograsp.reasoners.failures import FailedOutput
from unograsp.reasoners.geometric import ImageAnalysis, Relation, _nearest_to_centroid, answer
from unograsp.reasoners.learned.features import PairFeatures, pair_features
from unograsp.reasoners.learned.model import LearnedModel, ModelFileError, load_model
from unograsp.reasoners.questions import request_target, style_from_prompt


@dataclass
class LearnedAnalysis:
    """One view, analysed once for all its queries.

    Attributes:
        graph: the answer graph as the geometric reasoner's analysis (relations with ratios and points).
        probs: ``(b, a)`` -> calibrated P(B obstructed by A), every candidate pair.
        sampler: graphs drawn from ``probs`` (the answer confidence).
        feats: the view's pair features (the points of edges are found from them when a trace prints one).
    """

    graph: ImageAnalysis
    probs: dict[tuple[int, int], float]
    sampler: GraphSampler
    feats: PairFeatures
    pointed: set = field(default_factory=set)

    def with_points(self, edges) -> None:
        """Give each of ``edges`` its point (once): only answers in a point style print them."""
        for key in edges:
            if key not in self.pointed:
                self.graph.relations[key].point = _point(self.feats, *key)
                self.pointed.add(key)


def _point(feats: PairFeatures, b: int, a: int) -> tuple[int, int]:
    """Where the trace says B is obstructed: A's pixels inside B's box, nearest their centre (else A's centre)."""
    inst = feats.instance_map
    x0, y0, x1, y1 = feats.boxes[b]
    ys, xs = np.nonzero(inst[y0:y1, x0:x1] == a)
    if len(ys):
        return _nearest_to_centroid(ys + y0, xs + x0)
    ax0, ay0, ax1, ay1 = feats.boxes[a]
    ys, xs = np.nonzero(inst[ay0:ay1, ax0:ax1] == a)
    return _nearest_to_centroid(ys + ay0, xs + ax0)


def analyse(depth: np.ndarray, inst: np.ndarray, model: LearnedModel, samples: int = 256) -> LearnedAnalysis:
    """Edge probabilities, the answer graph and the graph sampler of one view."""
    feats = pair_features(depth, inst)
    p = model.edge_probability(feats.x) if len(feats.pairs) else np.zeros(0)
    probs = {(int(b), int(a)): float(q) for (b, a), q in zip(feats.pairs.tolist(), p.tolist())}
    hidden = {(int(b), int(a)): float(h) for (b, a), h in zip(feats.pairs.tolist(), feats.hidden.tolist())}
    kept = acyclic_graph(probs, model.edge_threshold)
    total: dict[int, float] = {}
    for b, a in kept:
        total[b] = total.get(b, 0.0) + hidden[(b, a)]
    relations = {}
    for (b, a), q in kept.items():
        ratio = hidden[(b, a)] / max(feats.area[b] + total[b], 1.0)
        relations[(b, a)] = Relation(b, a, float(ratio), (0, 0), q, q)
    graph = ImageAnalysis(nodes=feats.nodes, relations=relations, instance_map=feats.instance_map)
    return LearnedAnalysis(graph, probs, GraphSampler(feats.nodes, probs, samples=samples), feats)


def _by(result: LearnedAnalysis) -> dict[int, list[int]]:
    """Each node's obstructors in the answer graph (``target_query``'s input)."""
    return result.graph.obstructed_by()


@dataclass(frozen=True)
class LearnedSettings:
    """The learned reasoner's settings.

    Attributes:
        model: a model file of ``unograsp train learned`` (default: the one shipped in the package).
        style: SoM reasoning style; ``auto`` reads it off the system prompt.
        samples: graphs drawn per view for the answer confidence.
        cache_size: analysed views kept for later queries on the same image.
    """

    model: str = ""
    style: str = "auto"
    samples: int = 256
    cache_size: int = 64


@register("learned")
class LearnedReasoner(BaseReasoner):
    """Calibrated boosted trees over pair features of depth and visible masks; CPU, milliseconds per view.

    Args:
        **settings: fields of :class:`LearnedSettings`.
    """

    name = "learned"
    inputs = frozenset({"depth", "instance_map", "names"})
    reads_image_file = False  # image_path only keys its cache
    Settings = LearnedSettings

    def __init__(self, **settings: Any) -> None:
        c = self.configure({k: str(v) if k == "model" else v for k, v in settings.items()})
        if c.samples < 1:
            raise UsageError(f"samples {c.samples}: must be 1 or more")
        try:
            self.model = load_model(c.model or None)
        except ModelFileError as exc:
            raise UsageError(f"--model: {exc}") from None
        self._cache = ViewCache(c.cache_size)
        self.ask_below = self.model.ask_below  # plan: under this confidence it would rather ask

    def recorded(self) -> dict[str, Any]:
        prov = self.model.provenance
        return {"model_sha256": self.model.to_json()["sha256"], "model_command": prov.get("command"),
                "model_data_seed": prov.get("data_seed"), "edge_threshold": self.model.edge_threshold}

    def analysis(self, req: Request) -> LearnedAnalysis:
        if req.depth is None or req.instance_map is None:
            raise ValueError("learned needs depth and the instance map in the request")
        return self._cache.get(req, lambda: analyse(req.depth, req.instance_map, self.model,
                                                     samples=self.config.samples))

    def confidence(self, result: LearnedAnalysis, target: int, tops: list[int]) -> float:
        """P(``tops`` are the right next removals for ``target``), calibrated."""
        raw = result.sampler.agreement(target, tops)
        return float(np.clip(self.model.answer_calibration(np.array([raw]))[0], 0.0, 1.0))

    def _one(self, req: Request) -> str:
        from unograsp.query import target_query

        result = self.analysis(req)
        target = request_target(req)
        if isinstance(target, FailedOutput):
            return target
        if req.setting == "som":
            style = style_from_prompt(req.system_prompt) if self.config.style == "auto" else self.config.style
            if "point" in style:
                above = set(target_query(_by(result), target, max_paths=1).ancestors) | {target}
                result.with_points([k for k in result.graph.relations if k[0] in above])
            text = answer(result.graph, target, "som", style=style)
        else:
            text = answer(result.graph, target, "nlp", names=req.names or {})
        tops = list(target_query(_by(result), target, max_paths=1).tops)
        return ScoredOutput(text, self.confidence(result, target, tops), result.probs, self.model.other_probability)

    def reason(self, requests: list[Request]) -> list[str]:
        return [self._one(r) for r in requests]
