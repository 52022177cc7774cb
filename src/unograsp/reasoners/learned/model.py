"""The learned reasoner's model file: boosted trees, a calibration map and thresholds, as plain JSON.

A model file is an input a user may get from anyone, so it is data, never
code: JSON with the trees as arrays (feature, threshold, children, leaf
value per node), the calibration map (isotonic breakpoints or Platt's two
numbers) and the decision thresholds, plus how it was made (the training
command, the data seed, the bench). Loading it runs nothing; prediction is
numpy over those arrays, so inference needs no scikit-learn. A SHA-256 of
the canonical JSON of everything but the hash itself is stored and checked on
load, so a damaged file is refused rather than half-read. Anyone can
recompute that hash, so every value is checked as data too: the file's size
before it is read, the trees' count, size and depth (no cycles), every number
finite and in its range, feature indices in range, calibration maps monotone
with probabilities in [0, 1], thresholds in [0, 1].

The tree arrays are scikit-learn's own (``GradientBoostingClassifier``'s
``estimators_[i, 0].tree_``, or ``HistGradientBoostingClassifier``'s
predictor nodes), and a sample goes left when its feature, as
rounded to float32, is ``<=`` the threshold, exactly as scikit-learn decides; the test
suite checks the two agree.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "unograsp-learned-reasoner/1"
DEFAULT_MODEL = Path(__file__).with_name("default_model.json")

# Bounds of a model file, far above what training makes (200 trees of depth 4 are 0.6 MB), so that a
# hostile file cannot make loading or prediction take minutes or gigabytes.
MAX_FILE_BYTES = 64 << 20
MAX_TREES = 10_000
MAX_DEPTH = 32
MAX_CELLS = 4_000_000   # trees x nodes per tree
MAX_BREAKPOINTS = 100_000


class ModelFileError(ValueError):
    """A model file that cannot be used (unreadable, another format, damaged, or features that do not match)."""


def _number(value: Any, what: str, low: float = -np.inf, high: float = np.inf) -> float:
    """``value`` as a finite float in [low, high]; a ModelFileError naming ``what`` otherwise (bools too)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelFileError(f"{what} is not a number ({type(value).__name__})")
    v = float(value)
    if not np.isfinite(v) or not low <= v <= high:
        raise ModelFileError(f"{what} {v!r} is not a finite number in [{low}, {high}]")
    return v


def _array(value: Any, what: str, dtype: type, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """A finite numeric array of ``dtype`` from a JSON list; ModelFileError when ragged, non-numeric or not finite."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ModelFileError(f"{what}: not an array of numbers") from None
    if a.dtype == object or not np.all(np.isfinite(a)):
        raise ModelFileError(f"{what}: holds a value that is not a finite number")
    if shape is not None and a.shape != shape:
        raise ModelFileError(f"{what}: shape {a.shape}, expected {shape}")
    if dtype is np.int32:
        if np.any(a != np.round(a)) or np.any(np.abs(a) > 2**31 - 1):
            raise ModelFileError(f"{what}: holds a value that is not an index")
    return a.astype(dtype)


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

    @cached_property
    def _flat(self) -> tuple[np.ndarray, ...]:
        """The node arrays flattened, with each tree's first flat index: one 1-D gather a level is about
        twice as fast as indexing (T, N) arrays by (tree, node) pairs."""
        t, n = self.feature.shape
        return (np.arange(t, dtype=np.intp) * n, np.maximum(self.feature, 0).ravel().astype(np.intp),
                self.threshold.ravel(), self.left.ravel().astype(np.intp), self.right.ravel().astype(np.intp),
                self.value.ravel())

    def raw(self, x: np.ndarray) -> np.ndarray:
        """Log-odds of each row of ``x`` (k x features)."""
        x = np.asarray(x, dtype=np.float32).astype(np.float64)  # scikit-learn fits trees on float32 values
        k = len(x)
        if k == 0:
            return np.zeros(0)
        base, feature, threshold, left, right, value = self._flat
        row = (np.arange(k, dtype=np.intp) * x.shape[1])[:, None]
        xs = x.ravel()
        at = np.repeat(base[None, :], k, axis=0)  # (k, T): each row's flat node in each tree
        for _ in range(self.depth):
            go_left = xs[row + feature[at]] <= threshold[at]
            at = base + np.where(go_left, left[at], right[at])
        return self.init + self.rate * value[at].sum(axis=1)

    def to_json(self) -> dict[str, Any]:
        return {"init": self.init, "rate": self.rate, "depth": self.depth,
                "feature": self.feature.tolist(), "threshold": [[float(v) for v in r] for r in self.threshold],
                "left": self.left.tolist(), "right": self.right.tolist(),
                "value": [[round(float(v), 9) for v in r] for r in self.value]}

    @classmethod
    def from_json(cls, d: dict[str, Any], n_features: int | None = None) -> "Trees":
        """Trees from their JSON, checked as data: sizes bounded, numbers finite, indices in range, no cycles.

        ``n_features`` is how many features a row has (default: the code's list).

        Raises:
            ModelFileError: naming the first thing out of bounds.
        """
        if not isinstance(d, dict):
            raise ModelFileError("trees: not an object")
        feature = d.get("feature")
        if not isinstance(feature, list) or not feature or not isinstance(feature[0], list):
            raise ModelFileError("trees.feature: not a list of trees")
        shape = (len(feature), len(feature[0]))
        if shape[0] > MAX_TREES or shape[0] * shape[1] > MAX_CELLS or shape[1] < 1:
            raise ModelFileError(f"trees: {shape[0]} trees of {shape[1]} nodes is beyond the bounds "
                                 f"({MAX_TREES} trees, {MAX_CELLS} nodes in all)")
        depth = d.get("depth")
        if isinstance(depth, bool) or not isinstance(depth, int) or not 1 <= depth <= MAX_DEPTH:
            raise ModelFileError(f"trees.depth {depth!r}: must be a whole number from 1 to {MAX_DEPTH}")
        t = cls(_number(d.get("init"), "trees.init", -1e6, 1e6), _number(d.get("rate"), "trees.rate", 1e-9, 10.0),
                _array(feature, "trees.feature", np.int32, shape),
                _array(d.get("threshold"), "trees.threshold", np.float64, shape),
                _array(d.get("left"), "trees.left", np.int32, shape), _array(d.get("right"), "trees.right", np.int32, shape),
                _array(d.get("value"), "trees.value", np.float64, shape), depth)
        if n_features is None:
            from unograsp.reasoners.learned.features import FEATURES

            n_features = len(FEATURES)
        n = shape[1]
        if t.feature.min() < -1 or t.feature.max() >= n_features:
            raise ModelFileError(f"trees.feature: an index outside -1 (a leaf) .. {n_features - 1}")
        nodes = np.arange(n)[None, :]
        leaf = t.feature == -1
        # A leaf points to itself; an inner node to later nodes only (scikit-learn numbers children after
        # their parent), which rules out cycles and bounds the walk.
        if np.any(leaf & ((t.left != nodes) | (t.right != nodes))):
            raise ModelFileError("trees: a leaf whose children are not itself")
        if np.any(~leaf & ((t.left <= nodes) | (t.right <= nodes) | (t.left >= n) | (t.right >= n))):
            raise ModelFileError("trees: a child index out of range (children come after their parent)")
        if np.any(np.abs(t.value) > 1e6) or np.any(np.abs(t.threshold) > 1e30):
            raise ModelFileError("trees: a leaf value or threshold beyond any fitted one")
        level = np.zeros(shape, dtype=np.int64)
        rows = np.arange(shape[0])
        for i in range(n):  # children come later, so one pass in node order gives every node its level
            inner = ~leaf[:, i]
            if inner.any():
                r = rows[inner]
                level[r, t.left[r, i]] = level[r, i] + 1
                level[r, t.right[r, i]] = level[r, i] + 1
        if level.max() > depth:
            raise ModelFileError(f"trees.depth {depth}: the trees are {int(level.max())} deep")
        return t

    @classmethod
    def from_sklearn(cls, gb: Any) -> "Trees":
        """From a fitted binary ``GradientBoostingClassifier`` or ``HistGradientBoostingClassifier`` (log-loss)."""
        if hasattr(gb, "_predictors"):
            return cls._from_hist(gb)
        trees = [e[0].tree_ for e in gb.estimators_]
        init = float(gb._raw_predict_init(np.zeros((1, gb.n_features_in_)))[0, 0])
        return cls._padded(init, float(gb.learning_rate),
                           [(t.children_left == -1, t.feature, t.threshold, t.children_left, t.children_right,
                             t.value[:, 0, 0]) for t in trees],
                           int(max(t.max_depth for t in trees)))

    @classmethod
    def _from_hist(cls, gb: Any) -> "Trees":
        """From a fitted binary ``HistGradientBoostingClassifier``: its predictors' node arrays.

        Its nodes are numbered depth first (children after their parent), a sample goes left when its value
        is ``<=`` the node's real-valued threshold, and its leaf values already carry the learning rate (so
        the rate here is 1). Features are never missing (NaN) here, so the missing-value branch is not kept;
        categorical splits are not used by training.
        """
        nodes = [p[0].nodes for p in gb._predictors]
        if any(bool(nd["is_categorical"].any()) for nd in nodes):
            raise ValueError("categorical splits cannot be exported")
        per_tree = []
        for nd in nodes:
            leaf = nd["is_leaf"].astype(bool)
            per_tree.append((leaf, nd["feature_idx"], np.where(leaf, 0.0, nd["num_threshold"]), nd["left"],
                             nd["right"], np.where(leaf, nd["value"], 0.0)))
        init = float(np.ravel(gb._baseline_prediction)[0])
        return cls._padded(init, 1.0, per_tree, int(max(nd["depth"].max() for nd in nodes)))

    @classmethod
    def _padded(cls, init: float, rate: float, per_tree: list[tuple], depth: int) -> "Trees":
        """Trees from each tree's node arrays (leaf mask, feature, threshold, left, right, value), padded to
        one node count: leaves and padding get feature -1 and point to themselves.

        A bench too small for one split gives single-leaf trees (depth 0): depth 1 still walks them.
        """
        n = max(len(tree[0]) for tree in per_tree)
        T = len(per_tree)
        feature = np.full((T, n), -1, np.int32)
        threshold = np.zeros((T, n))
        left = np.tile(np.arange(n, dtype=np.int32), (T, 1))
        right = left.copy()
        value = np.zeros((T, n))
        for i, (leaf, feat, thr, lo, hi, val) in enumerate(per_tree):
            m = len(leaf)
            feature[i, :m] = np.where(leaf, -1, feat)
            threshold[i, :m] = thr
            left[i, :m] = np.where(leaf, np.arange(m), lo)
            right[i, :m] = np.where(leaf, np.arange(m), hi)
            value[i, :m] = val
        return cls(init, rate, feature, threshold, left, right, value, max(1, depth))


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
    def from_json(cls, d: dict[str, Any], what: str = "calibration") -> "Calibration":
        """A calibration map from its JSON: numbers finite, isotonic maps monotone with probabilities in [0, 1].

        Raises:
            ModelFileError: naming ``what`` and the first thing wrong.
        """
        if not isinstance(d, dict):
            raise ModelFileError(f"{what}: not an object")
        kind = d.get("kind", "platt")
        if kind not in ("platt", "isotonic"):
            raise ModelFileError(f"{what}: unknown calibration {kind!r}")
        xs, ys = d.get("x", []), d.get("y", [])
        if not isinstance(xs, list) or not isinstance(ys, list) or max(len(xs), len(ys)) > MAX_BREAKPOINTS:
            raise ModelFileError(f"{what}: breakpoints must be two lists of at most {MAX_BREAKPOINTS} numbers")
        c = cls(kind, _number(d.get("a", 1.0), f"{what}.a", -1e6, 1e6), _number(d.get("b", 0.0), f"{what}.b", -1e6, 1e6),
                [_number(v, f"{what}.x", -1e30, 1e30) for v in xs], [_number(v, f"{what}.y", 0.0, 1.0) for v in ys])
        if c.kind == "isotonic":
            if len(c.x) != len(c.y) or not c.x:
                raise ModelFileError(f"{what}: isotonic breakpoints must be non-empty and paired")
            if np.any(np.diff(c.x) < 0) or np.any(np.diff(c.y) < 0):
                raise ModelFileError(f"{what}: an isotonic map must rise (x and y both non-decreasing)")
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
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:  # refused before it is read: a model file is small
            raise ModelFileError(f"{p}: {size} bytes is larger than a model file can be ({MAX_FILE_BYTES} bytes)")
        d = json.loads(p.read_text(encoding="utf-8"))
    except ModelFileError:
        raise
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
        provenance = d.get("provenance") or {}
        if not isinstance(provenance, dict):
            raise ModelFileError("provenance: not an object")
        return LearnedModel(list(d["features"]), Trees.from_json(d["trees"], len(FEATURES)),
                            Calibration.from_json(d["edge_calibration"], "edge_calibration"),
                            Calibration.from_json(d["answer_calibration"], "answer_calibration"),
                            _number(d.get("edge_threshold"), "edge_threshold", 0.0, 1.0),
                            _number(d.get("ask_below"), "ask_below", 0.0, 1.0),
                            _number(d.get("other_probability", 0.0), "other_probability", 0.0, 1.0), provenance)
    except ModelFileError as exc:
        raise ModelFileError(f"{p}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{p}: malformed model ({type(exc).__name__}: {str(exc)[:120]})") from None
