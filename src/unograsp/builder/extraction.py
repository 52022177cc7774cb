"""A bench labelled by the extraction truth (``build --truth extraction``, spec §7.2).

The image truth (the paper's, the default) labels a view from its amodal
masks. The extraction truth labels it from what the ``lift`` executor must
clear: the scene's stored state is rebuilt in the simulator, and each
object is extracted from a scratch copy of it by the very truth ``robot run
--truth extraction`` validates its steps by (one function: a bench target's
level is the robot's first-step level). That is
:class:`unograsp.robot.labels.SceneTruth`, which ``build``'s command hands
to :func:`unograsp.builder.build.build` (the builder imports nothing of the
robot, which reads the builder's own rules).

Which objects are probed: every object visible in the view (so the edge
table, which ``train learned`` reads as pair labels, is whole for every
visible pair), then upward, everything one of them needs. Each probe is
made once per scene: the views of a scene share its state. Objects not
visible in the view follow the builder's rules for the image truth: such a
target is skipped, and so is a target with an obstructor that has no
visible pixel (it can be neither marked nor named).

An extraction edge keeps the image's occlusion ratio and contact point
where the image also has the edge (at least ``min_edge_ratio``), and has
none otherwise (a support from below, a bridge the masks do not show): the
trace then names the obstruction without a ratio. The extraction graph is
acyclic (mutual obstruction is resolved by the truth's documented rule),
so an image cycle drops no view here; it is counted in the agreement.

The agreement of the two truths is counted per view (:func:`agreement`):
image edges the extraction confirms, image edges it does not, extraction
edges the image misses (over the probed objects that the view shows), and
the bench's queries whose level differs under the image truth.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from unograsp.errors import UsageError
from unograsp.obstruction import Edge, ObstructionGraph

TRUTHS = ("image", "extraction")
#: meta_data file of an extraction bench: which truth labels it, how, and its agreement with the image truth.
TRUTH_FILE = "truth.json"


def check_scenes(dirs: list[Path], root: Path) -> None:
    """Refuse scenes the simulator cannot rebuild as a robot bin: all must be made with ``generate --robot-ready``.

    Raises:
        UsageError: naming how many are not, and the first one.
    """
    from unograsp.scene import not_robot_ready

    # a malformed scene is left to its own load, which counts it like any unreadable scene
    not_ready = not_robot_ready(dirs, skip_malformed=True)
    if not_ready:
        raise UsageError(f"--truth extraction: {len(not_ready)} of {len(dirs)} scenes in --scenes {root} were not "
                         f"made with `generate --robot-ready` (first: {not_ready[0]}); the extraction truth "
                         f"rebuilds each scene in the simulator, use --truth image for these")


def label_graph(image: ObstructionGraph, visible: set[int], truth) -> tuple[ObstructionGraph, set[int]]:
    """The view's extraction graph (every visible object's extraction, then upward) and the objects it probed
    (those whose obstructors it lists; the others are not known).

    Args:
        image: the view's image graph at ``min_edge_ratio`` (its nodes, visible fractions, ratios and points).
        visible: the objects with a visible pixel in the view (the label points').
        truth: the scene's extraction truth (:class:`unograsp.robot.labels.SceneTruth`).
    """
    adj: dict[int, list[int]] = {}
    for oid in sorted(visible):
        if oid in truth.present and oid not in adj:
            adj.update(truth.adjacency(oid))
    edges = {}
    for b, obstructors in sorted(adj.items()):
        for a in sorted(obstructors):
            e = image.edges.get((b, a))
            edges[(b, a)] = Edge(b, a, e.ratio if e is not None else None, e.point if e is not None else None)
    return ObstructionGraph(sorted(set(image.nodes) | set(adj)), edges, dict(image.visible_fraction)), set(adj)


def agreement(image: ObstructionGraph, extraction: ObstructionGraph, probed: set[int], queries) -> Counter:
    """The image/extraction agreement of one view (counts that add up over views).

    Args:
        image: the view's image graph at ``min_edge_ratio``.
        extraction: its extraction graph (:func:`label_graph`).
        probed: the objects whose extraction is known (their obstructors are the graph's).
        queries: the bench's queries of the view (under the extraction truth).
    """
    from unograsp.query import ViewQueries

    c: Counter = Counter()
    compared = sorted(set(probed) & set(image.nodes))
    for b in compared:
        img, ext = set(image.obstructors(b)), set(extraction.obstructors(b))
        c["edges_confirmed"] += len(img & ext)
        c["image_edges_not_confirmed"] += len(img - ext)
        c["extraction_edges_image_misses"] += len(ext - img)
    c["objects_compared"] += len(compared)
    c["image_cyclic_views"] += int(image.find_cycle() is not None)
    image_queries = ViewQueries(image.obstructed_by_map())
    for q in queries:
        c["queries_compared"] += 1
        try:
            level = image_queries.query(q.target).difficulty
        except ValueError:  # an image cycle reaches the target: it has no image level
            level = "cyclic"
        if level != q.difficulty:
            c["levels_differ"] += 1
            c[f"level {level} -> {q.difficulty}"] += 1
    return c


def summarize(counts: Counter, mutual: list[dict], probes: int) -> dict:
    """The build's agreement block (build_config.json's summary, meta_data/truth.json): totals, level changes,
    the scenes the mutual-obstruction rule resolved and the probes made (no timings: the files stay the same
    from run to run)."""
    keys = ("objects_compared", "edges_confirmed", "image_edges_not_confirmed", "extraction_edges_image_misses",
            "queries_compared", "levels_differ", "image_cyclic_views")
    out = {k: int(counts.get(k, 0)) for k in keys}
    out["level_changes"] = {k[len("level "):]: int(v) for k, v in sorted(counts.items()) if k.startswith("level ")}
    out["mutual_obstruction"] = mutual
    out["probes"] = int(probes)
    return out


def truth_block(views: list[tuple[str, Counter | None, dict | None]], truth: str) -> dict:
    """meta_data/truth.json: ``views`` holds (scene id, the view's agreement counts, the scene's probe record on
    its first view or None) for every view read, kept or not."""
    counts: Counter = Counter()
    for _, c, _ in views:
        counts.update(c or {})
    firsts = sorted(((sid, x) for sid, _, x in views if x is not None), key=lambda v: v[0])
    mutual = [{"scene_id": sid, "objects": [int(i) for i in x["mutual"]]} for sid, x in firsts if x["mutual"]]
    how = firsts[0][1] if firsts else {}
    return {"truth": truth, "executor": how.get("executor"), "move_mm": how.get("move_mm"),
            "agreement": summarize(counts, mutual, sum(x["probes"] for _, x in firsts))}


def earlier_truth(marks: list[tuple[Path, str | None]]) -> str | None:
    """The truth of an earlier build, from the first of its files that exists (``(path, key of its settings)``:
    build_config.json, then a stopped build's mark); None when there is none or it cannot be read."""
    import json

    for path, key in marks:
        if not path.is_file():
            continue
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
            d = d[key] if key else d
            return str(d.get("truth", "image"))  # builds from before the choice are image builds
        except (OSError, ValueError, TypeError, KeyError, AttributeError):
            return None
    return None


def describe(a: dict, seconds: float) -> str:
    """One line of the agreement, as ``build`` prints it (``seconds``: the probes' time, summed over workers)."""
    img = a["edges_confirmed"] + a["image_edges_not_confirmed"]
    return (f"image vs extraction truth: {a['edges_confirmed']} of {img} image edges confirmed, "
            f"{a['image_edges_not_confirmed']} not confirmed, {a['extraction_edges_image_misses']} extraction "
            f"edges the image misses (over {a['objects_compared']} objects); level differs on "
            f"{a['levels_differ']} of {a['queries_compared']} queries; mutual obstruction resolved in "
            f"{len(a['mutual_obstruction'])} scene(s); {a['probes']} probes in {seconds:.1f} s")
