"""Fit, calibrate and set thresholds of the learned reasoner (``unograsp train learned --bench BENCH --out MODEL``).

1. Fit: every candidate pair of the train split's views (features from depth
   and the visible map, :mod:`unograsp.reasoners.learned.features`), labelled
   by the bench's edge table, trains scikit-learn's boosted trees (seeded):
   ``--booster hist`` (the default) is ``HistGradientBoostingClassifier``
   (splits on 255 bins a feature, all rows a round, every core: about 30
   times faster on 300,000 pairs, with a lower val NLL), ``--booster exact``
   is ``GradientBoostingClassifier`` (exact splits, 80 % of the rows a round,
   one core). Both export to the same tree arrays (:func:`exported`).
2. Calibrate edges on the val split: Platt scaling and isotonic regression of
   the raw score, each fitted on one half of val's views and scored (NLL) on
   the other, both ways; the better one is refitted on all of val.
3. Threshold: the edge probability at which an edge enters the answer graph,
   chosen on val by Balanced SR-F1 of the answers (grid 0.20-0.80).
4. Answer calibration: per val query the share of sampled graphs agreeing with
   the answer, mapped by isotonic regression to how often such answers were right.

With ``--perception ideal,stereo+ragged,...`` every train and val view is
seen once through each listed perception model (depth and instance map
degraded offline, :class:`~unograsp.unobench.perceived.PerceivedBench`;
labels from the bench's edge table mapped onto the segments), so steps 1-4
learn and calibrate on the mix. With ``--perception-per-view`` as well, each
view is seen once, through the one listed model its seed draws
(:func:`perception_of_view`): the same mix in expectation, at the cost of a
single copy.

Several ``--bench`` folders (say default scenes and robot-ready ones) are
pooled: each one's train split is fitted on and each one's val split
calibrates, every view keyed by its bench so image ids never collide.

The model file records the command, the benches, the seeds of the scenes they
were built from, the sizes and the val figures (:mod:`unograsp.reasoners.learned.model`).
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.errors import UsageError, install_hint

BOOSTERS = ("hist", "exact")
THRESHOLDS = tuple(round(0.2 + 0.05 * i, 2) for i in range(13))
_P_CLIP = (1e-4, 1 - 1e-4)  # calibrated probabilities never claim certainty
_ANSWER_CLIP = (0.005, 0.995)


@dataclass(frozen=True)
class TrainOptions:
    """What one training of the learned reasoner is given (the flags of ``unograsp train learned``).

    Attributes:
        bench: benchmark folder(s) built by ``unograsp build``; several are pooled (their train splits
            fit, their val splits calibrate).
        out: model file to write (JSON).
        seed: seed of the tree fitting and the graph draws.
        train_split, val_split: the split the trees are fitted on, and the one for calibration and thresholds.
        trees, depth, rate: boosting rounds, tree depth and learning rate.
        booster: ``hist`` (``HistGradientBoostingClassifier``) or ``exact`` (``GradientBoostingClassifier``).
        max_views: use at most this many views of each split (None: all).
        perception: perception model names; every view is used once through each.
        perception_per_view: use every view once, through the one of ``perception`` its seed draws.
        note: free text recorded in the model file.
        quiet: no progress lines.
    """

    bench: str | tuple[str, ...]
    out: str
    seed: int = 0
    train_split: str = "train"
    val_split: str = "val"
    trees: int = 200
    depth: int = 4
    rate: float = 0.1
    booster: str = "hist"
    max_views: int | None = None
    perception: tuple[str, ...] = ("ideal",)
    perception_per_view: bool = False
    note: str | None = None
    quiet: bool = False

    @property
    def benches(self) -> tuple[str, ...]:
        """The bench folders, in the order given."""
        return (self.bench,) if isinstance(self.bench, str) else tuple(self.bench)


def split_views(bench: Any, split: str) -> tuple[list[int], list[dict]]:
    """The image ids with queries in ``split`` (ascending) and the split's GT rows."""
    rows = bench.gt(split)
    return sorted({int(r["image_id"]) for r in rows}), rows


def perception_of_view(bench: Any, image_id: int, perceptions: tuple[str, ...]) -> str:
    """The one of ``perceptions`` an image is seen through under ``--perception-per-view``.

    Drawn from the image's scene and view (:func:`unograsp.sim.perception.view_seed`, salted so the draw
    is independent of the noise the perception then adds): the same on every machine and in every run,
    whatever else the bench holds.
    """
    from unograsp.sim.perception import perception_seed, view_seed

    scene, view = bench.mapping[int(image_id)]
    return perceptions[perception_seed(view_seed(scene, view), "training perception") % len(perceptions)]


def mixed_views(bench: Any, image_ids: list[int], perceptions: tuple[str, ...], per_view: bool) -> list:
    """:func:`view_data` of every image through each perception, or through the one it draws (``per_view``)."""
    if not per_view:
        return [v for p in perceptions for v in view_data(bench, image_ids, p)]
    drawn = {p: [] for p in perceptions}
    for i in image_ids:
        drawn[perception_of_view(bench, i, perceptions)].append(i)
    return [v for p in perceptions for v in view_data(bench, drawn[p], p)]


def view_data(bench: Any, image_ids: list[int], perception: str = "ideal") -> list[tuple[Any, Any, np.ndarray]]:
    """Per view (key, its pair features, 0/1 labels: the pair is an edge of the bench's table).

    The key is the image id, or ``(perception, image id)`` when the view is seen through a perception
    model other than ``ideal`` (the bench's edges mapped onto its segments,
    :func:`~unograsp.unobench.perceived.segment_edges`). Each features object also gets ``missed``: the
    view's edges between visible objects that are no candidate.
    """
    from unograsp.reasoners.learned.features import pair_features
    from unograsp.unobench.perceived import PerceivedBench, segment_edges

    seen = bench if perception == "ideal" else PerceivedBench(bench, perception, cache=1)
    out = []
    for i in image_ids:
        depth = seen.depth(i)
        if depth is None:
            raise UsageError(f"image {i} of the bench has no depth; the learned reasoner needs depth")
        feats = pair_features(depth, seen.instance_map(i))
        edges = {(int(r["obj2"]), int(r["obj1"])) for r in bench.edges(i)}
        if seen is not bench:
            edges = segment_edges(edges, seen.segments(i))
            i = (perception, i)
        y = np.array([(int(b), int(a)) in edges for b, a in feats.pairs.tolist()], dtype=np.int8)
        visible = set(feats.nodes)
        feats.missed = len({e for e in edges if e[0] in visible and e[1] in visible} - set(map(tuple, feats.pairs.tolist())))
        out.append((i, feats, y))
    return out


def _stack(views) -> tuple[np.ndarray, np.ndarray]:
    from unograsp.reasoners.learned.features import FEATURES

    xs = [f.x for _, f, _ in views if len(f.x)]
    ys = [y for _, f, y in views if len(f.x)]
    if not xs:
        return np.zeros((0, len(FEATURES)), np.float32), np.zeros(0, np.int8)
    return np.concatenate(xs), np.concatenate(ys)


def exported(gb: Any, x: np.ndarray, rows: int = 4096):
    """The fitted booster's trees as the model file holds them, checked against scikit-learn's own scores.

    The histogram booster's trees sit in attributes scikit-learn does not document, so every export is
    checked on up to ``rows`` of the training rows: a scikit-learn that keeps them otherwise is refused
    with one line instead of writing a model that scores differently.
    """
    from unograsp.reasoners.learned.model import Trees

    try:
        trees = Trees.from_sklearn(gb)
    except (AttributeError, KeyError, IndexError, TypeError, ValueError) as exc:
        trees, why = None, f"{type(exc).__name__}: {exc}"
    if trees is not None:
        sample = x[np.linspace(0, len(x) - 1, min(rows, len(x))).astype(np.int64)]
        err = float(np.max(np.abs(trees.raw(sample) - gb.decision_function(sample)))) if len(sample) else 0.0
        if err <= 1e-6:
            return trees
        why = f"exported trees differ from its scores by {err:.3g}"
    import sklearn

    raise UsageError(f"cannot export the {type(gb).__name__} of scikit-learn {sklearn.__version__} ({why}); "
                     "train with --booster exact") from None


def fit_calibration(raw: np.ndarray, y: np.ndarray, kind: str):
    """A :class:`Calibration` of ``kind`` fitted on raw scores and outcomes."""
    from sklearn.isotonic import IsotonicRegression
    from sklearn.linear_model import LogisticRegression

    from unograsp.reasoners.learned.model import Calibration

    if kind == "isotonic":
        iso = IsotonicRegression(y_min=_P_CLIP[0], y_max=_P_CLIP[1], out_of_bounds="clip").fit(raw, y)
        return Calibration("isotonic", x=[float(v) for v in iso.X_thresholds_],
                           y=[float(v) for v in iso.y_thresholds_])
    if len(set(y.tolist())) < 2:  # one class only: the prior, as a constant
        prior = float(np.clip(y.mean() if len(y) else 0.5, *_P_CLIP))
        return Calibration("platt", a=0.0, b=float(np.log(prior / (1 - prior))))
    lr = LogisticRegression(C=1e6).fit(raw.reshape(-1, 1), y)
    return Calibration("platt", a=float(lr.coef_[0, 0]), b=float(lr.intercept_[0]))


def choose_calibration(raw: np.ndarray, y: np.ndarray, view_of_row: np.ndarray) -> tuple[Any, dict[str, float]]:
    """Platt or isotonic, whichever has the lower NLL on held-out halves of the views; refitted on all."""
    from unograsp.evaluation.confidence import nll

    half = (view_of_row % 2) == 0
    held: dict[str, float] = {}
    for kind in ("platt", "isotonic"):
        losses = []
        for fit_on in (half, ~half):
            if fit_on.sum() == 0 or (~fit_on).sum() == 0:
                continue
            cal = fit_calibration(raw[fit_on], y[fit_on], kind)
            losses.append(nll(np.clip(cal(raw[~fit_on]), *_P_CLIP), y[~fit_on]))
        held[kind] = float(np.mean(losses)) if losses else None
    # Platt unless isotonic is measurably better (and always Platt when there was nothing to hold out).
    kind = "isotonic" if held["isotonic"] is not None and held["isotonic"] < held["platt"] else "platt"
    return fit_calibration(raw, y, kind), held


def _image_key(key) -> tuple[int, int]:
    """(bench index, image id) of a pooled view's key: ``(bench index, image id)`` or, for a degraded
    copy, ``(bench index, (perception, image id))``."""
    k, i = key
    return k, (i[1] if isinstance(i, tuple) else i)


def _answers(views, probs_of, rows_of: dict[tuple[int, int], list[dict]], threshold: float):
    """Per GT row of the given pooled views: (answer tops, GT tops, group, graph sampler's agreement).

    ``rows_of`` holds each image's GT rows under its (bench index, image id).
    """
    from unograsp.query import target_query
    from unograsp.reasoners.confidence import GraphSampler, acyclic_graph

    out = []
    for i, feats, _ in views:
        probs = probs_of[i]
        kept = acyclic_graph(probs, threshold)
        by: dict[int, list[int]] = {n: [] for n in feats.nodes}
        for b, a in kept:
            by[b].append(a)
        sampler = GraphSampler(feats.nodes, probs)
        for r in rows_of.get(_image_key(i), []):
            t = int(r["query_object"])
            by.setdefault(t, [])
            tops = list(target_query(by, t, max_paths=1).tops)
            out.append((tops, [int(v) for v in r["top_objects"]], r.get("new_difficulty"),
                        sampler.agreement(t, tops)))
    return out


def balanced_sr_f1(answers) -> float:
    """Balanced SR-F1 (official epsilon F1 per query, mean per group, mean of the four groups)."""
    from unograsp.evaluation.metrics import set_prf
    from unograsp.query import DIFFICULTIES

    per: dict[str, list[float]] = {g: [] for g in DIFFICULTIES}
    for tops, gt, group, _ in answers:
        if group in per:
            per[group].append(set_prf(tops, gt)[2])
    return float(np.mean([np.mean(v) if v else 0.0 for v in per.values()]))


def _bench_provenance(bench_root: Path) -> dict[str, Any]:
    """A bench's folder, its build seed and how its scenes were made (seed of the scenes, robot-ready...)."""
    try:
        build = json.loads((bench_root / "build_config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        build = {}
    build = build if isinstance(build, dict) else {}
    conf = build.get("config") if isinstance(build.get("config"), dict) else {}
    made = build.get("scenes_generation")  # recorded by builds since it was added
    if not isinstance(made, dict) and isinstance(conf.get("scenes"), str):
        from unograsp.builder.build import scenes_generation

        # an older build: its scenes folder as recorded (relative ones only resolve from where it ran)
        made = scenes_generation(conf["scenes"])
    made = made if isinstance(made, dict) else {}
    out = {"bench": str(bench_root.resolve()), "build_seed": conf.get("seed"), "data_seed": made.get("seed")}
    if made:
        out["scenes_generation"] = made
    return out


def _provenance(bench_roots: list[Path], argv: list[str], opts: TrainOptions, **extra) -> dict[str, Any]:
    """The training command, the benches, and the seeds of the scenes each bench was built from.

    ``bench``, ``build_seed`` and ``data_seed`` are the first bench's (as one-bench models have always
    recorded them); ``benches`` lists every bench's when several were pooled.
    """
    from unograsp.versions import versions

    each = [_bench_provenance(r) for r in bench_roots]
    prov: dict[str, Any] = {"command": shlex.join(["unograsp", "train", "learned", *argv]), "seed": opts.seed,
                            **each[0]}
    if len(each) > 1:  # how each bench's scenes were made is said in its own entry
        prov.pop("scenes_generation", None)
        prov["benches"] = each
    prov["versions"] = versions(("unograsp", "numpy", "scikit-learn"))
    if opts.note:
        prov["note"] = opts.note
    prov.update(extra)
    return prov


def train(opts: TrainOptions, argv: list[str]) -> dict[str, Any]:
    """Fit, calibrate, set thresholds and write the model; returns the summary printed.

    Args:
        opts: what to train on and how.
        argv: the command's arguments, recorded in the model file's provenance.
    """
    roots = [Path(b) for b in opts.benches]  # checked first: a wrong flag is named whatever is installed
    if not roots:
        raise UsageError("--bench: give at least one benchmark folder")
    if len({r.resolve() for r in roots}) < len(roots):
        raise UsageError("--bench: the same folder is given twice (its views would count double)")
    if opts.booster not in BOOSTERS:
        raise UsageError(f"--booster {opts.booster!r}: choose {' or '.join(BOOSTERS)}")
    try:
        from sklearn.ensemble import GradientBoostingClassifier, HistGradientBoostingClassifier
    except ImportError:
        raise UsageError("training the learned reasoner needs scikit-learn: " + install_hint("learned")) from None
    from unograsp.evaluation.confidence import scores
    from unograsp.reasoners.learned.features import FEATURES
    from unograsp.reasoners.learned.model import Calibration, LearnedModel
    from unograsp.unobench import UnoBench

    t0 = time.perf_counter()
    benches = [UnoBench(r) for r in roots]
    for root, bench in zip(roots, benches):
        for s in (opts.train_split, opts.val_split):
            if s not in bench.splits:
                raise UsageError(f"--bench {root}: no {s} split (it has {', '.join(bench.splits) or 'none'})")

    def say(msg: str) -> None:
        if not opts.quiet:
            sys.stderr.write(f"train learned: {msg} ({time.perf_counter() - t0:.1f} s)\n")

    tr, va, rows_of = [], [], {}
    for k, bench in enumerate(benches):
        tr_ids, _ = split_views(bench, opts.train_split)
        va_ids, va_rows = split_views(bench, opts.val_split)
        if opts.max_views:
            tr_ids, va_ids = tr_ids[: opts.max_views], va_ids[: opts.max_views]
        for r in va_rows:
            rows_of.setdefault((k, int(r["image_id"])), []).append(r)
        tr += [((k, i), f, y) for i, f, y in mixed_views(bench, tr_ids, opts.perception, opts.perception_per_view)]
        va += [((k, i), f, y) for i, f, y in mixed_views(bench, va_ids, opts.perception, opts.perception_per_view)]
    x, y = _stack(tr)
    say(f"{len(tr)} train views, {len(x)} pairs ({int(y.sum())} edges); {len(va)} val views"
        f" (perception {', '.join(opts.perception)}{f'; {len(roots)} benches' if len(roots) > 1 else ''})")
    if len(set(y.tolist())) < 2:
        where = roots[0] if len(roots) == 1 else ", ".join(map(str, roots))
        raise UsageError(f"--bench {where}: the {opts.train_split} split needs pairs with and without edges")
    if opts.booster == "hist":
        # Depth-wise like the exact booster (no leaf cap), every round on all rows, no early stopping (which
        # would hold out rows by a random split): the fit depends on the seed and the data alone. Without the
        # exact booster's row subsampling, leaves of 5 pure rows got raw scores past +-700 (val NLL 0.099 on
        # the benches of the model shipped before); an L2 penalty and 20-row leaves keep them sane (0.0905, exact 0.0931).
        gb = HistGradientBoostingClassifier(max_iter=opts.trees, max_depth=opts.depth, max_leaf_nodes=None,
                                            learning_rate=opts.rate, min_samples_leaf=20, l2_regularization=1.0,
                                            early_stopping=False, random_state=opts.seed)
    else:
        gb = GradientBoostingClassifier(n_estimators=opts.trees, max_depth=opts.depth, learning_rate=opts.rate,
                                        subsample=0.8, min_samples_leaf=5, random_state=opts.seed)
    gb.fit(x, y)
    trees = exported(gb, x)
    say(f"fitted {opts.trees} trees of depth {opts.depth} ({opts.booster})")

    xv, yv = _stack(va)
    calibrated = bool(len(yv)) and len(set(yv.tolist())) == 2
    if not calibrated:  # said whatever --quiet says: a model without calibration reads as if it had one
        sys.stderr.write(f"train learned: warning: the {opts.val_split} split has {len(va)} views and "
                         f"{int(yv.sum()) if len(yv) else 0} edges: nothing to calibrate on, so the model's "
                         "probabilities are uncalibrated (recorded as calibrated: false in its provenance)\n")
    # Halves by image id: the copies of one image under several perceptions stay on one side.
    view_of_row = (np.concatenate([np.full(len(f.x), _image_key(i)[1]) for i, f, _ in va])
                   if va else np.zeros(0))
    raw_v = trees.raw(xv)
    before = scores(np.clip(1 / (1 + np.exp(-raw_v)), 0, 1), yv) if len(yv) else None
    if len(yv):
        edge_cal, held = choose_calibration(raw_v, yv.astype(float), view_of_row)
    else:
        edge_cal, held = Calibration("platt"), {}
    pv = np.clip(edge_cal(raw_v), *_P_CLIP)
    probs_of: dict[int, dict] = {}
    row = 0
    for i, f, _ in va:
        k = len(f.x)
        probs_of[i] = {(int(b), int(a)): float(p) for (b, a), p in zip(f.pairs.tolist(), pv[row:row + k])}
        row += k
    grid = {t: balanced_sr_f1(_answers(va, probs_of, rows_of, t)) for t in THRESHOLDS}
    best = max(grid.values()) if grid else 0.0
    threshold = min((t for t in grid if grid[t] >= best - 1e-12), key=lambda t: (abs(t - 0.5), t), default=0.5)
    say(f"calibration {edge_cal.kind} (held-out NLL {held}); threshold {threshold} (val Balanced SR-F1 {best:.4f})")

    ans = _answers(va, probs_of, rows_of, threshold)
    agree = np.array([a[3] for a in ans])
    right = np.array([float(set(a[0]) == set(a[1])) for a in ans])
    if len(ans) and len(set(right.tolist())) == 2:
        from sklearn.isotonic import IsotonicRegression

        iso = IsotonicRegression(y_min=_ANSWER_CLIP[0], y_max=_ANSWER_CLIP[1], out_of_bounds="clip").fit(agree, right)
        answer_cal = Calibration("isotonic", x=[float(v) for v in iso.X_thresholds_],
                                 y=[float(v) for v in iso.y_thresholds_])
    else:  # too little val data to learn the map: the raw agreement, clipped
        answer_cal = Calibration("isotonic", x=[0.0, 1.0], y=list(_ANSWER_CLIP))
    # Pairs that are no candidate: how often the bench has an edge there anyway (edges the features cannot see).
    missed = sum(f.missed for _, f, _ in va)
    others = sum(len(f.nodes) * (len(f.nodes) - 1) - len(f.pairs) for _, f, _ in va)
    other_p = float(missed / others) if others else 0.0
    model = LearnedModel(list(FEATURES), trees, edge_cal, answer_cal, float(threshold), 0.5, other_p)
    summary = {
        "train_views": len(tr), "train_pairs": int(len(x)), "train_edges": int(y.sum()),
        "val_views": len(va), "val_pairs": int(len(xv)), "val_queries": len(ans),
        "val_edges_uncalibrated": before, "val_edges_calibrated": scores(pv, yv) if len(yv) else None,
        "val_missed_edges": int(missed), "other_probability": other_p, "calibration": edge_cal.kind, "calibration_heldout_nll": held,
        "threshold_grid": {str(k): round(v, 4) for k, v in grid.items()}, "edge_threshold": threshold,
        "val_balanced_sr_f1": best, "calibrated": calibrated,
        "val_answers": scores(answer_cal(agree), right) if len(ans) else None,
        "trees": opts.trees, "depth": opts.depth, "rate": opts.rate, "booster": opts.booster, "perception": list(opts.perception),
        "perception_per_view": opts.perception_per_view,
        "views_per_perception": {p: sum(1 for (_, i), _, _ in tr + va
                                        if (i[0] if isinstance(i, tuple) else "ideal") == p)
                                 for p in opts.perception},
    }
    if len(benches) > 1:
        summary["views_per_bench"] = [sum(1 for (b, _), _, _ in tr + va if b == k) for k in range(len(benches))]
    model.provenance = _provenance(roots, argv, opts, **summary, seconds=round(time.perf_counter() - t0, 1))
    model.save(opts.out)
    say(f"wrote {opts.out}")
    return summary
