"""Scenes -> the released UnoBench layout (spec §1-4).

Per view (in a worker): the obstruction graph from the masks, the filters of
spec §1 (light edges dropped, cyclic views dropped, too-hidden targets
skipped), label points, names, target queries and the encoded image files.
Then (in the main process): scene-level splits, image ids, VQA records of
every setting and style, GT, metadata, statistics and the build config.
Every filter is counted in the build summary. With ``truth="extraction"``
the labels come from each robot-ready scene's extraction graph instead of
the masks (:mod:`unograsp.builder.extraction`).
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from unograsp.builder import naming, splits, stats
from unograsp.builder.som import draw_marks
from unograsp.difficulty import NO_OCC
from unograsp.errors import UsageError
from unograsp.obstruction import compute_graph
from unograsp.query import DIFFICULTIES, ViewQueries
from unograsp.scene import SceneFormatError, View, encode_png
from unograsp.traces import STYLES
from unograsp.unobench import layout, records
from unograsp.unobench.marks import label_points
from unograsp.unobench.writer import BenchWriter, depth_mm, encode_instance_map, write_json
from unograsp.versions import versions

BUILD_FORMAT = "unograsp-bench/1"


@dataclass
class BuildConfig:
    """Everything that decides a build's output (written to build_config.json)."""

    scenes: str
    out: str
    source: str = "native"
    style: str = "ratio_only"
    seed: int = 0
    split: tuple[float, float, float] = (7.0, 1.0, 2.0)
    no_occ_test: int | None = None
    min_edge_ratio: float = 0.01
    min_visible: float = 0.05
    keep_cycles: bool = False
    max_paths: int = 10_000
    images: bool = True
    backend: str = "local"
    workers: int = 1
    hf_export: bool = False
    truth: str = "image"  # what labels the GT: "image" (the masks) or "extraction" (builder/extraction.py)


@dataclass
class ViewResult:
    """What one view contributes; plain values so it pickles cheaply between processes."""

    scene_id: str
    view_id: int
    kept: bool
    graph: Any = None
    names: dict[int, tuple[str, tuple[int, int]]] = field(default_factory=dict)
    queries: list = field(default_factory=list)
    counts: Counter = field(default_factory=Counter)
    files: dict[str, bytes] = field(default_factory=dict)
    camera: dict | None = None
    error: str | None = None  # set on the one result of a unit that could not be read
    cycle: list[int] | None = None  # one cycle of the view's graph, when it has one
    perception: dict | None = None  # {"perception": name[, "segments": {...}]} of an observed view
    agreement: Counter | None = None  # --truth extraction: the view's image/extraction agreement counts
    extraction: dict | None = None  # --truth extraction, on a scene's first view: its mutual set, probes, seconds


def encode_files(view: View, points: dict[int, tuple[int, int]]) -> dict[str, bytes]:
    """The four per-image files of spec §4 (those the view has data for)."""
    files: dict[str, bytes] = {}
    if view.rgb is not None:
        files[layout.IMAGES] = encode_png(view.rgb)
        files[layout.IMAGES_SOM] = encode_png(draw_marks(view.rgb, points))
    files[layout.ANNOTATIONS] = encode_instance_map(view.instance_map)
    if view.depth is not None:
        files[layout.DEPTH] = encode_png(depth_mm(view.depth))
    # The observation a reasoner reads (labels above stay ideal): only for views that have one.
    if getattr(view, "observed_instances", None) is not None:
        files[layout.OBSERVED_ANNOTATIONS] = encode_instance_map(view.observed_instances)
    if getattr(view, "observed_depth", None) is not None:
        files[layout.OBSERVED_DEPTH] = encode_png(depth_mm(view.observed_depth))
    return files


def process_view(view: View | None, cfg: BuildConfig, graph=None, scene_id: str | None = None,
                 view_id: int | None = None, truth=None) -> ViewResult:
    """Graph, filters, names and queries of one view.

    Args:
        view: the pixels and masks; None for a view known only by its graph
            (MetaGraspNet order files), which then has no names or files.
        cfg: the build configuration.
        graph: a given graph (order files) instead of one computed from the masks.
        truth: the scene's :class:`~unograsp.robot.labels.SceneTruth` (``--truth extraction``): the
            view is labelled by its extraction graph, and its agreement with the image graph is counted.
    """
    sid = view.scene_id if view is not None else scene_id
    vid = view.view_id if view is not None else view_id
    res = ViewResult(sid, vid, kept=False)
    if graph is None:
        full = compute_graph(view, min_edge_ratio=0.0)
        graph = full.filtered(cfg.min_edge_ratio)
        res.counts["edges_dropped"] = len(full.edges) - len(graph.edges)
    image_graph = graph
    if truth is not None:  # the labels come from the extraction graph; the image's filters are not its own
        import numpy as np

        from unograsp.builder.extraction import label_graph

        res.counts.pop("edges_dropped", None)  # no light edge is dropped from it
        graph, probed = label_graph(image_graph, set(np.unique(view.instance_map).tolist()) - {0}, truth)
    res.counts["edges_kept"] = len(graph.edges)
    res.cycle = graph.find_cycle()
    if res.cycle is not None:
        res.counts["views_cyclic"] = 1
        if not cfg.keep_cycles:
            res.counts["views_dropped_cycle"] = 1
            return res
    res.kept, res.graph = True, graph
    if view is not None and "perception" in view.meta:
        res.perception = {k: view.meta[k] for k in ("perception", "segments") if k in view.meta}
    points: dict[int, tuple[int, int]] = {}
    if view is not None:
        points = label_points(view.instance_map, view.object_ids)
        words = {i: (o.category, o.colour, o.shape) for i, o in view.objects.items()}
        names = naming.assign_names(words, points)
        res.names = {i: (names[i], points[i]) for i in sorted(names)}
        if view.intrinsics is not None:
            res.camera = view.intrinsics.to_dict()
    # One ViewQueries per view: targets share the paths above them (same results as target_query).
    view_queries = ViewQueries(graph.obstructed_by_map(), max_paths=cfg.max_paths)
    for t in graph.nodes:
        if view is not None and t not in points:
            res.counts["targets_skipped_invisible"] += 1
            continue
        if graph.visible_fraction.get(t, 1.0) < cfg.min_visible:
            res.counts["targets_skipped_too_hidden"] += 1
            continue
        try:
            ancestors = view_queries.ancestors(t)
        except ValueError:  # a kept cycle reaches this target
            res.counts["targets_skipped_cycle"] += 1
            continue
        if view is not None and any(a not in points for a in ancestors):
            # An obstructor with no visible pixel can be neither marked nor named.
            # Checked before the query, so a skipped target's paths are never enumerated.
            res.counts["targets_skipped_hidden_obstructor"] += 1
            continue
        q = view_queries.query(t)
        res.counts["queries_capped"] += int(q.capped)
        res.queries.append(q)
    if truth is not None:
        from unograsp.builder.extraction import agreement

        res.agreement = agreement(image_graph, graph, probed, res.queries)
    if view is not None and cfg.images:
        res.files = encode_files(view, points)
    return res


def _check_scene_files(d: Path) -> None:
    """Refuse, before any work, a scene.json whose files lead out of its folder (they would enter the bench)."""
    from unograsp.scene import SceneFileOutside, SceneFormatError, read_scene_info

    try:
        read_scene_info(d)
    except SceneFileOutside as exc:
        raise UsageError(f"--scenes: {exc}") from None
    except SceneFormatError:
        return  # malformed: the scene's own load reports it, counted like any unreadable scene


def _load_units(cfg: BuildConfig) -> list[tuple[str, Any]]:
    """The work units: one per native scene folder, one per MetaGraspNet view."""
    root = Path(cfg.scenes)
    if not root.is_dir():
        raise UsageError(f"--scenes {root}: not a folder")
    if cfg.source == "native":
        from unograsp.scene import iter_scene_dirs

        dirs = iter_scene_dirs(root)
        if not dirs:
            raise UsageError(f"--scenes {root}: no complete native scene folders (scene.json + DONE)")
        for d in dirs:
            _check_scene_files(d)
        if cfg.truth == "extraction":
            from unograsp.builder.extraction import check_scenes

            check_scenes(dirs, root)
        return [("native", str(d)) for d in dirs]
    if cfg.source == "metagraspnet":
        if cfg.truth != "image":
            raise UsageError(f"--truth {cfg.truth}: MetaGraspNet scenes cannot be rebuilt in the simulator; "
                             f"the extraction truth needs native scenes made with `generate --robot-ready`")
        from unograsp.sources import metagraspnet

        try:
            units = [("metagraspnet", (str(sd), v)) for sd in metagraspnet.scene_dirs(root)
                     for v in metagraspnet.view_ids(sd)]
        except SceneFormatError as exc:
            raise UsageError(str(exc)) from None
        if not units:
            raise UsageError(f"--scenes {root}: no MetaGraspNet scene folders (sceneN/ with N_order.csv or N.npz)")
        return units
    raise UsageError(f"--source {cfg.source!r}: expected native or metagraspnet")


def run_unit(unit: tuple[str, Any], cfg: BuildConfig, scene_truth=None) -> list[ViewResult]:
    """Process one work unit (a native scene, or one MetaGraspNet view).

    An unreadable unit gives one result with `error` set, so a broken file costs
    its own views only and is counted and reported, not a whole build. ``scene_truth``: the extraction
    truth's class (``--truth extraction``; see :func:`build`).
    """
    try:
        return _run_unit(unit, cfg, scene_truth)
    except SceneFormatError as exc:
        kind, arg = unit
        where = arg if kind == "native" else f"{arg[0]} view {arg[1]}"
        name = Path(arg if kind == "native" else arg[0]).name
        msg = str(exc) if str(where) in str(exc) else f"{where}: {exc}"
        return [ViewResult(name, -1, kept=False, error=msg)]


def _run_unit(unit: tuple[str, Any], cfg: BuildConfig, scene_truth=None) -> list[ViewResult]:
    kind, arg = unit
    if kind == "native":
        from unograsp.scene import load_scene

        scene = load_scene(arg, with_rgb=cfg.images)
        if cfg.truth != "extraction":
            return [process_view(v, cfg) for v in scene.views]
        truth = scene_truth(arg)  # one state for all the scene's views: each object is probed once
        out = [process_view(v, cfg, truth=truth) for v in scene.views]
        if out:
            out[0].extraction = {"mutual": truth.mutual, "probes": truth.probes, "seconds": truth.seconds,
                                 "executor": truth.executor, "move_mm": truth.move_mm}
        return out
    from unograsp.sources import metagraspnet

    mv = metagraspnet.load_view(arg[0], arg[1])
    graph = None
    if mv.needs_order_graph:
        full = mv.order_graph()
        graph = full  # order files give no ratios, so no light edge can be dropped
    return [process_view(mv.view, cfg, graph=graph, scene_id=mv.scene_id, view_id=mv.view_id)]


def _run_all(units, cfg: BuildConfig, progress, scene_truth=None) -> list[ViewResult]:
    """Every unit's results, in unit order whatever order the workers finish in (so the build's bytes are)."""
    from unograsp.workers import run_units

    out: list[list[ViewResult]] = [[] for _ in units]

    def collect(numbered: tuple[int, tuple[str, Any]], results: list[ViewResult]) -> None:
        out[numbered[0]] = results
        progress()

    run_units(partial(_run_numbered, cfg=cfg, scene_truth=scene_truth), enumerate(units), backend=cfg.backend,
              workers=cfg.workers, on_result=collect, on_crash=_crashed)
    return [r for results in out for r in results]


def _run_numbered(numbered: tuple[int, tuple[str, Any]], cfg: BuildConfig, scene_truth=None) -> list[ViewResult]:
    return run_unit(numbered[1], cfg, scene_truth)


def _crashed(numbered: tuple[int, tuple[str, Any]]) -> list[ViewResult]:
    """The one result of a unit that killed its worker process (also when run alone): counted as unreadable."""
    kind, arg = numbered[1]
    where = arg if kind == "native" else f"{arg[0]} view {arg[1]}"
    return [ViewResult(Path(arg if kind == "native" else arg[0]).name, -1, kept=False,
                       error=f"{where}: the worker process crashed on it (also when run alone)")]


# The packages whose versions can change a build's bytes.
VERSIONED = ("unograsp", "numpy", "opencv-python-headless", "scipy")


def assemble(results: list[ViewResult], cfg: BuildConfig, out: Path) -> dict[str, Any]:
    """Write everything but the per-view results' image files; return the summary."""
    summary: Counter = Counter()
    unreadable = [r.error for r in results if r.error is not None]
    results = [r for r in results if r.error is None]
    summary["units_unreadable"] = len(unreadable)
    for r in results:
        summary.update(r.counts)
        summary["views_in"] += 1
    kept = [r for r in results if r.kept]
    summary["views_out"] = len(kept)
    by_scene: dict[str, list[ViewResult]] = {}
    for r in sorted(kept, key=lambda r: (r.scene_id, r.view_id)):
        by_scene.setdefault(r.scene_id, []).append(r)
    split_of = splits.split_scenes(list(by_scene), cfg.split, cfg.seed)
    writer = BenchWriter(out)
    mapping, cameras, names_all, obs_rows, perceived = [], {}, {}, [], {}
    image_id = 0
    per_split: dict[str, list[tuple[int, ViewResult]]] = {s: [] for s in layout.SPLITS}
    for split in layout.SPLITS:
        for sid in split_of[split]:
            for r in by_scene[sid]:
                per_split[split].append((image_id, r))
                # Exactly the released keys; the split of each scene goes to meta_data/splits.json.
                mapping.append({"image_id": image_id, "scene_id": r.scene_id, "view_id": r.view_id})
                if r.camera is not None:
                    cameras[str(image_id)] = r.camera
                if r.perception is not None:
                    perceived[str(image_id)] = r.perception
                if r.names:
                    names_all[layout.names_key(r.scene_id, r.view_id)] = {
                        str(o): {"name": n, "som_x": int(p[0]), "som_y": int(p[1])} for o, (n, p) in r.names.items()}
                obs_rows.extend(r.graph.to_rows(r.scene_id, r.view_id))
                for folder, data in r.files.items():
                    writer.image_file(folder, image_id, data)
                image_id += 1
    all_stats: dict[str, dict[str, dict[str, int]]] = {}
    queries_per_level: Counter = Counter()
    for split in layout.SPLITS:
        gt, files = [], {name: [] for name in layout.record_names(split, STYLES)}
        answer = split != "test"
        items = [(iid, r, q) for iid, r in per_split[split] for q in r.queries]
        if split == "test" and cfg.no_occ_test is not None:
            no_occ = [(iid, q.target) for iid, _, q in items if q.difficulty == NO_OCC]
            keep = splits.sample_no_occ(no_occ, cfg.no_occ_test, cfg.seed)
            summary["no_occ_test_dropped"] += len(no_occ) - len(keep)
            items = [it for it in items if it[2].difficulty != NO_OCC or (it[0], it[2].target) in keep]
        som, nlp = (lambda style=None: layout.records_name(split, "som", style),
                    lambda style=None: layout.records_name(split, "nlp", style))
        for iid, r, q in items:
            gt.append(q.to_gt_row(iid, r.scene_id, r.view_id))
            queries_per_level[q.difficulty] += 1
            t = records.template_index(cfg.seed, r.scene_id, r.view_id, q.target)
            rel = r.graph.edges
            for s in STYLES:
                files[som(s)].append(records.som_record(iid, q, t, rel, s, answer))
            # The main SoM file is the chosen style's file; the record is shared, not written twice.
            files[som()].append(files[som(cfg.style)][-1])
            files[som(layout.ANSWER_ONLY)].append(records.som_record(iid, q, t, rel, cfg.style, answer, think=False))
            if r.names:
                files[nlp()].append(records.nlp_record(iid, q, t, rel, r.names, answer))
                files[nlp(layout.ANSWER_ONLY)].append(records.nlp_record(iid, q, t, rel, r.names, answer, think=False))
            else:
                summary["nlp_skipped_no_masks"] += 1
        writer.gt(split, gt)
        for name, rows in files.items():
            writer.records(name, rows)
        all_stats[split] = {"som": stats.count(files[som()], gt), "nlp": stats.count(files[nlp()], gt)}
        summary[f"queries_{split}"] = len(gt)
    writer.meta(layout.EDGES_FILE, obs_rows)
    writer.meta(layout.NAMES_FILE, names_all)
    writer.meta(layout.MAPPING_FILE, {"mapping": mapping})
    writer.meta(layout.CAMERAS_FILE, cameras)
    writer.meta(layout.SPLITS_FILE, {s: split_of[s] for s in layout.SPLITS})
    truth = None
    if cfg.truth != "image":  # only an extraction bench has the file; an image bench stays as it was
        from unograsp.builder.extraction import TRUTH_FILE, truth_block

        truth = truth_block([(r.scene_id, r.agreement, r.extraction) for r in results], cfg.truth)
        writer.meta(TRUTH_FILE, truth)
    if perceived:  # only benches built from observed views have the file (infer's identity reads it)
        writer.meta(layout.PERCEPTION_FILE, {"perception": sorted({p["perception"] for p in perceived.values()}),
                                             "images": perceived})
    stats.write(all_stats, out)
    result = {k: int(v) for k, v in sorted(summary.items())}
    result["queries_per_difficulty"] = {d: int(queries_per_level[d]) for d in DIFFICULTIES}
    result["scenes_per_split"] = {s: len(split_of[s]) for s in layout.SPLITS}
    result["unreadable"] = unreadable
    # Flagged by name, so a dropped view can be looked at (kept ones too, with --keep-cycles).
    result["cyclic_views"] = [{"scene_id": r.scene_id, "view_id": r.view_id, "cycle": [int(n) for n in r.cycle]}
                              for r in sorted(results, key=lambda r: (r.scene_id, r.view_id)) if r.cycle is not None]
    done = {"summary": result, "stats": all_stats}
    if truth is not None:
        result["truth_agreement"] = truth["agreement"]
        done["probe_seconds"] = sum(r.extraction["seconds"] for r in results if r.extraction is not None)
    return done


def command_for(cfg: BuildConfig) -> list[str]:
    """The `unograsp build` command line that reproduces this configuration."""
    cmd = ["unograsp", "build", "--scenes", cfg.scenes, "--out", cfg.out, "--source", cfg.source,
           "--style", cfg.style, "--seed", str(cfg.seed), "--split", ":".join(f"{v:g}" for v in cfg.split),
           "--min-edge-ratio", repr(cfg.min_edge_ratio), "--min-visible", repr(cfg.min_visible),
           "--max-paths", str(cfg.max_paths), "--backend", cfg.backend, "--workers", str(cfg.workers)]
    if cfg.no_occ_test is not None:
        cmd += ["--no-occ-test", str(cfg.no_occ_test)]
    if cfg.truth != "image":  # named only when not the default, so an image build's files stay as they were
        cmd += ["--truth", cfg.truth]
    cmd += [flag for flag, on in (("--keep-cycles", cfg.keep_cycles), ("--no-images", not cfg.images),
                                  ("--hf-export", cfg.hf_export)) if on]
    return cmd


#: Marks a folder a build is writing; removed last, after build_config.json and the export are written.
#: A build stopped half-way (a signal, a full disk) leaves it, so the same command can start over.
PARTIAL_MARK = ".unograsp-build-partial"


def _clear_previous(out: Path) -> None:
    """Remove the files an earlier build wrote (and nothing else), so no stale image survives."""
    import shutil

    for sub in (*layout.IMAGE_FOLDERS, *layout.OBSERVED_FOLDERS, layout.META, "hf"):
        if (out / sub).is_dir():
            shutil.rmtree(out / sub)
    for pattern in ("*_som*.jsonl", "*_nlp*.jsonl", "*_GT.json", "stats.json", "stats.md", "build_config.json"):
        for p in out.glob(pattern):
            p.unlink()


def build(cfg: BuildConfig, console=None, scene_truth=None) -> dict[str, Any]:
    """Build a benchmark; returns {'summary', 'stats', 'seconds'} (and 'probe_seconds' under the extraction truth).

    Args:
        scene_truth: with ``cfg.truth == "extraction"``, the class that gives a scene folder's extraction
            truth, :class:`unograsp.robot.labels.SceneTruth` (passed in: the builder imports nothing of the
            robot, which reads the builder's rules).

    Raises:
        UsageError: bad scenes folder, style, truth or output folder.
    """
    from unograsp.builder.extraction import TRUTHS

    if cfg.truth not in TRUTHS:
        raise UsageError(f"--truth {cfg.truth!r}: expected one of {', '.join(TRUTHS)}")
    if cfg.truth == "extraction" and scene_truth is None:
        raise ValueError("build(cfg) with truth 'extraction' needs scene_truth=unograsp.robot.labels.SceneTruth")
    if cfg.style not in STYLES:
        raise UsageError(f"--style {cfg.style!r}: expected one of {', '.join(STYLES)}")
    from unograsp.runs import LOCK_NAME, OutputLock

    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    with OutputLock(out):  # one build per folder: a second one is refused naming this one's pid
        if (out.is_dir() and any(p.name != LOCK_NAME for p in out.iterdir())
                and not (out / "build_config.json").is_file() and not (out / PARTIAL_MARK).is_file()):
            raise UsageError(f"--out {out}: folder is not empty and holds no earlier build; choose another")
        from unograsp.builder.extraction import earlier_truth

        earlier = earlier_truth([(out / "build_config.json", "config"), (out / PARTIAL_MARK, None)])
        if earlier is not None and earlier != cfg.truth:
            raise UsageError(f"--truth {cfg.truth}: --out {out} holds a build labelled by the {earlier} truth; "
                             f"build into another folder, or rerun with --truth {earlier}")
        return _build(cfg, console, out, scene_truth)


# What a bench's users (a trained model's provenance) need to know of its scenes, read when the bench is built:
# the recorded folder may be relative to a directory nobody knows later.
_GENERATION_KEYS = ("seed", "scenes", "start", "robot_ready", "sensor", "segmenter", "objects", "views")


def scenes_generation(scenes: str | Path) -> dict[str, Any] | None:
    """How ``unograsp generate`` made ``scenes`` (from its run_config.json), or None where it does not say."""
    try:
        run = json.loads((Path(scenes) / "run_config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    gen = run.get("args") if isinstance(run, dict) else None
    if not isinstance(gen, dict):
        return None
    return {k: gen[k] for k in _GENERATION_KEYS if k in gen and isinstance(gen[k], (int, str, bool, type(None)))}


def _build(cfg: BuildConfig, console, out: Path, scene_truth=None) -> dict[str, Any]:
    units = _load_units(cfg)
    t0 = time.perf_counter()
    from unograsp.progress import progress_bar

    # A bar on a terminal, a line every few scenes in a log file.
    with progress_bar(len(units), disable=console is None, label="building",
                      stream=getattr(console, "file", None)) as advance:
        results = _run_all(units, cfg, advance, scene_truth)
    if results and all(r.error is not None for r in results):
        raise UsageError(f"--scenes {cfg.scenes}: no readable scene ({results[0].error})")
    # An earlier build is replaced only now, so a build that fails above leaves it whole.
    if (out / "build_config.json").is_file() or (out / PARTIAL_MARK).is_file():
        _clear_previous(out)  # an earlier build, or the part of one that was stopped
    out.mkdir(parents=True, exist_ok=True)
    mark = {"format": BUILD_FORMAT, "command": command_for(cfg)}
    settings = asdict(cfg)
    if cfg.truth == "image":  # the default is left unnamed, so an image build's files stay as they were
        del settings["truth"]
    else:
        mark["truth"] = cfg.truth
    write_json(out / PARTIAL_MARK, mark)
    done = assemble(results, cfg, out)
    done["seconds"] = round(time.perf_counter() - t0, 3)
    config = {"format": BUILD_FORMAT, "config": settings,
              "versions": versions(VERSIONED + (("mujoco",) if cfg.truth != "image" else ())),
              "command": command_for(cfg),
              "summary": done["summary"]}
    made = scenes_generation(cfg.scenes) if cfg.source == "native" else None
    if made:
        config["scenes_generation"] = made
    write_json(out / "build_config.json", config)  # before the export, which reads it (the scenes' folder)
    if cfg.hf_export:
        from unograsp.builder import export

        done["hf_export"] = str(export.export(out))
    (out / PARTIAL_MARK).unlink(missing_ok=True)  # last: a build stopped before this is a partial one
    return done


def print_summary(done: dict[str, Any], cfg: BuildConfig, console) -> None:
    """What ``unograsp build`` says at the end: the counts of :func:`build`'s summary, the table, the folder."""
    s = done["summary"]
    console.print(
        f"views in {s.get('views_in', 0)}, out {s.get('views_out', 0)}; cycles dropped "
        f"{s.get('views_dropped_cycle', 0)}; edges dropped {s.get('edges_dropped', 0)}; targets skipped "
        f"{sum(v for k, v in s.items() if k.startswith('targets_skipped'))}; queries {s['queries_per_difficulty']}"
        f" in {done['seconds']} s")
    if s["unreadable"]:
        console.print(f"[bold red]skipped {len(s['unreadable'])} unreadable unit(s)[/], listed in build_config.json; "
                      f"first: {s['unreadable'][0]}")
    if "truth_agreement" in s:
        from unograsp.builder.extraction import describe

        console.print(describe(s["truth_agreement"], done.get("probe_seconds", 0.0)), soft_wrap=True, markup=False)
    stats.print_table(done["stats"], console)
    console.print(f"wrote {cfg.out}", soft_wrap=True)
    if done.get("hf_export"):
        console.print(f"Hugging Face export: {done['hf_export']} (datasets.load_dataset(that folder, 'som'))",
                      soft_wrap=True, markup=False)
