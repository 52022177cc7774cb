"""The learned reasoner's model file: boosted trees, a calibration map and thresholds, as plain JSON.

A model file is an input a user may get from anyone, so it is data, never
code: JSON with the trees as arrays (feature, threshold, children, leaf
value per node), the calibration map (isotonic breakpoints or Platt's two
numbers) and the decision thresholds, plus how it was made (the training
command, the data seed, the bench). Loading it runs nothing; prediction is
numpy over those arrays, so inference needs no scikit-learn. A SHA-256 of
the canonical JSON of everything but the hash itself is stored and checked on
load, so a damaged or hand-edited file is refused rather than half-read.

The tree arrays are scikit-learn's own (``GradientBoostingClassifier``'s
``estimators_[i, 0].tree_``), and a sample goes left when its feature, as
rounded to float32, is ``<=`` the threshold, exactly as scikit-learn decides; the test
suite checks the two agree.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "unograsp-learned-reasoner/1"
DEFAULT_MODEL = Path(__file__).with_name("default_model.json")


class ModelFileError(ValueError):
    """A model file that cannot be used (unreadable, another format, damaged, or features that do not match)."""


@dataclass
class Trees:
    """A boosted ensemble: raw score = ``init + rate * sum(leaf values)``; all trees padded to one node count."""

    init: float
    rate: float
    feature: np.ndarray    # (T, N) int32; -1 at leaves
    threshold: np.ndarray  # (T, N) float64 (scikit-learn's own; float32 features compared against it)
    left: np.ndarray       # (T, N) int32; leaves point to themselves
    right: np.ndarray      # (T, N) int32
    value: np.ndarray      # (T, N) float64
    depth: int

    def raw(self, x: np.ndarray) -> np.ndarray:
        """Log-odds of each row of ``x`` (k x features)."""
        x = np.asarray(x, dtype=np.float32).astype(np.float64)  # scikit-learn fits trees on float32 values
        k, t = len(x), len(self.feature)
        if k == 0:
            return np.zeros(0)
        node = np.zeros((k, t), dtype=np.int64)
        trees = np.arange(t)[None, :]
        rows = np.arange(k)[:, None]
        for _ in range(self.depth):
            f = self.feature[trees, node]
            xv = x[rows, np.maximum(f, 0)]
            go_left = xv <= self.threshold[trees, node]
            node = np.where(go_left, self.left[trees, node], self.right[trees, node])
        return self.init + self.rate * self.value[trees, node].sum(axis=1)

    def to_json(self) -> dict[str, Any]:
        return {"init": self.init, "rate": self.rate, "depth": self.depth,
                "feature": self.feature.tolist(), "threshold": [[float(v) for v in r] for r in self.threshold],
                "left": self.left.tolist(), "right": self.right.tolist(),
                "value": [[round(float(v), 9) for v in r] for r in self.value]}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "Trees":
        t = cls(float(d["init"]), float(d["rate"]), np.asarray(d["feature"], dtype=np.int32),
                np.asarray(d["threshold"], dtype=np.float64), np.asarray(d["left"], dtype=np.int32),
                np.asarray(d["right"], dtype=np.int32), np.asarray(d["value"], dtype=np.float64), int(d["depth"]))
        shapes = {a.shape for a in (t.feature, t.threshold, t.left, t.right, t.value)}
        if len(shapes) != 1 or t.feature.ndim != 2:
            raise ModelFileError("tree arrays of different shapes")
        n = t.feature.shape[1]
        for a in (t.left, t.right):
            if a.size and (a.min() < 0 or a.max() >= n):
                raise ModelFileError("a tree child index out of range")
        return t

    @classmethod
    def from_sklearn(cls, gb: Any) -> "Trees":
        """From a fitted binary ``GradientBoostingClassifier`` (log-loss)."""
        trees = [e[0].tree_ for e in gb.estimators_]
        n = max(t.node_count for t in trees)
        T = len(trees)
        feature = np.full((T, n), -1, np.int32)
        threshold = np.zeros((T, n))
        left = np.tile(np.arange(n, dtype=np.int32), (T, 1))
        right = left.copy()
        value = np.zeros((T, n))
        for i, t in enumerate(trees):
            m = t.node_count
            leaf = t.children_left == -1
            feature[i, :m] = np.where(leaf, -1, t.feature)
            threshold[i, :m] = t.threshold
            left[i, :m] = np.where(leaf, np.arange(m), t.children_left)
            right[i, :m] = np.where(leaf, np.arange(m), t.children_right)
            value[i, :m] = t.value[:, 0, 0]
        init = float(gb._raw_predict_init(np.zeros((1, gb.n_features_in_)))[0, 0])
        return cls(init, float(gb.learning_rate), feature, threshold, left, right, value,
                   int(max(t.max_depth for t in trees)))


@dataclass
class Calibration:
    """Raw log-odds -> probability: ``platt`` (sigmoid of a * raw + b) or ``isotonic`` (breakpoints, interpolated)."""

    kind: str = "platt"
    a: float = 1.0
    b: float = 0.0
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        raw = np.asarray(raw, dtype=np.float64)
        if self.kind == "isotonic":
            return np.interp(raw, self.x, self.y)
        return 1.0 / (1.0 + np.exp(-(self.a * raw + self.b)))

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "a": self.a, "b": self.b, "x": list(self.x), "y": list(self.y)}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "Calibration":
        c = cls(str(d.get("kind", "platt")), float(d.get("a", 1.0)), float(d.get("b", 0.0)),
                [float(v) for v in d.get("x", [])], [float(v) for v in d.get("y", [])])
        if c.kind not in ("platt", "isotonic"):
            raise ModelFileError(f"unknown calibration {c.kind!r}")
        if c.kind == "isotonic" and (len(c.x) != len(c.y) or not c.x or np.any(np.diff(c.x) < 0)):
            raise ModelFileError("isotonic breakpoints must be non-empty, paired and ascending")
        return c


@dataclass
class LearnedModel:
    """Everything the reasoner needs: features named, trees, the edge and answer calibrations, thresholds.

    Attributes:
        features: the feature names the trees were fitted on (checked against the code's list on load).
        trees: the edge model.
        edge_calibration: raw edge score -> P(B obstructed by A).
        answer_calibration: sampled agreement of the answer -> P(answer correct), on the logit scale.
        edge_threshold: an edge is in the answer's graph when its probability is at least this.
        ask_below: an answer confidence under which ``plan`` says it would rather ask.
        other_probability: P(edge) of a pair that is no candidate (measured on val).
        provenance: how the model was made (command, data seed, bench, sizes, validation figures).
    """

    features: list[str]
    trees: Trees
    edge_calibration: Calibration
    answer_calibration: Calibration
    edge_threshold: float = 0.5
    ask_below: float = 0.5
    other_probability: float = 0.0
    provenance: dict[str, Any] = field(default_factory=dict)

    def edge_probability(self, x: np.ndarray) -> np.ndarray:
        return np.clip(self.edge_calibration(self.trees.raw(x)), 0.0, 1.0)

    def to_json(self) -> dict[str, Any]:
        body = {"format": FORMAT, "features": list(self.features), "trees": self.trees.to_json(),
                "edge_calibration": self.edge_calibration.to_json(),
                "answer_calibration": self.answer_calibration.to_json(),
                "edge_threshold": self.edge_threshold, "ask_below": self.ask_below,
                "other_probability": self.other_probability, "provenance": self.provenance}
        return {**body, "sha256": _digest(body)}

    def save(self, path: str | Path) -> None:
        """Write the model file whole or not at all: a full disk leaves the earlier file at ``path`` as it was."""
        from unograsp.runs import write_text_atomic

        write_text_atomic(path, json.dumps(self.to_json(), separators=(",", ":")) + "\n")


def _digest(body: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def load_model(path: str | Path | None = None) -> LearnedModel:
    """Read and check a model file (default: the one shipped in the package).

    Raises:
        ModelFileError: unreadable, not this format, hash mismatch, or features unlike the code's.
    """
    from unograsp.reasoners.learned.features import FEATURES

    p = Path(path) if path else DEFAULT_MODEL
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ModelFileError(f"{p}: cannot read a model ({type(exc).__name__}: {str(exc)[:120]})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ModelFileError(f"{p}: not a {FORMAT} model file")
    body = {k: v for k, v in d.items() if k != "sha256"}
    if d.get("sha256") != _digest(body):
        raise ModelFileError(f"{p}: content hash mismatch (damaged or edited file)")
    if list(d.get("features", [])) != list(FEATURES):
        raise ModelFileError(f"{p}: made for other features than this version computes; retrain it")
    try:
        return LearnedModel(list(d["features"]), Trees.from_json(d["trees"]),
                            Calibration.from_json(d["edge_calibration"]), Calibration.from_json(d["answer_calibration"]),
                            float(d["edge_threshold"]), float(d["ask_below"]), float(d.get("other_probability", 0.0)),
                            dict(d.get("provenance") or {}))
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ModelFileError):
            raise
        raise ModelFileError(f"{p}: malformed model ({type(exc).__name__}: {str(exc)[:120]})") from None
