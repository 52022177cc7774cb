"""Pick a robot suite from generated scenes: (scene, target, prompt) by the target's difficulty at the start.

The default is a suite like the paper's: 30 scenarios, 10 each Easy, Medium
and Hard, from the top camera. Targets and their difficulty come from the
builder itself (:func:`unograsp.builder.build.process_view`, the benchmark's
filters included), and the prompt uses the builder's name of the target:
"grasp the red box". Each scene gives at most one scenario per level, so a
suite spreads over scenes.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

from unograsp.difficulty import LEVELS as ALL_LEVELS
from unograsp.errors import UsageError

SUITE_FORMAT = "unograsp-robot-suite/1"
LEVELS = ALL_LEVELS[1:]  # a scenario's target is obstructed: Easy, Medium, Hard
MAX_MODELS = 25  # the paper's 25 objects: at most this many distinct object models in a suite


def _top_view(scene):
    for v in scene.views:
        if v.meta.get("camera") == "top":
            return v
    return scene.views[0]


def candidates(scene_dir: Path, seed: int) -> list[dict]:
    """Every Easy/Medium/Hard target of one scene's top view, as scenario rows."""
    from unograsp.builder.build import BuildConfig, process_view
    from unograsp.scene import load_scene

    # No RGB and no image files: the targets and levels come from the masks and depth alone.
    scene = load_scene(scene_dir, with_rgb=False)
    view = _top_view(scene)
    res = process_view(view, BuildConfig(scenes="", out="", seed=seed, images=False))
    if not res.kept:
        return []
    assets = {int(o["id"]): o["asset"] for o in scene.objects}
    out = []
    for q in res.queries:
        if q.difficulty not in LEVELS:
            continue
        out.append({"id": "", "scene": scene_dir.name, "target": int(q.target),
                    "prompt": f"grasp the {res.names[q.target][0]}", "difficulty": q.difficulty,
                    "k_min": int(q.k_min), "k_max": int(q.k_max), "num_objects": len(scene.objects),
                    "camera": view.meta.get("camera", "top"), "models": sorted(set(assets.values()))})
    return out


def check_robot_ready(dirs: list[Path], scenes: Path) -> None:
    """Refuse scene folders that `robot run` would refuse: every one must be made with ``generate --robot-ready``.

    Raises:
        UsageError: naming how many are not, and the first one.
    """
    from unograsp.scene import SceneFormatError, not_robot_ready

    try:
        not_ready = not_robot_ready(dirs)
    except SceneFormatError as exc:
        raise UsageError(f"--scenes {scenes}: {exc}") from None
    if not_ready:
        raise UsageError(f"--scenes {scenes}: {len(not_ready)} of {len(dirs)} scenes were not made with "
                         f"`generate --robot-ready` (first: {not_ready[0]}); `robot run` needs graspable scenes")


def make_suite(scenes: Path, n: int = 30, seed: int = 0, physics: bool = True,
               min_overlap: float | None = None) -> dict:
    """The suite: about n/3 scenarios per level (fewer when the scenes hold fewer), drawn with the seed.

    ``min_overlap``: the image truth's least overlap for the image/physics agreement (None: the spec's,
    :data:`unograsp.robot.observe.MIN_EDGE_RATIO`).

    Raises:
        UsageError: no scene folders, or no Easy/Medium/Hard target in any of them.
    """
    from unograsp.scene import iter_scene_dirs

    if not scenes.is_dir():
        raise UsageError(f"--scenes {scenes}: not a folder")
    dirs = iter_scene_dirs(scenes)
    if not dirs:
        raise UsageError(f"--scenes {scenes}: no complete scene folders (scene.json + DONE)")
    check_robot_ready(dirs, scenes)
    rng = random.Random(f"robot-suite|{seed}")
    per_level = {lvl: [] for lvl in LEVELS}
    from unograsp.scene import SceneFormatError

    for d in dirs:
        try:
            rows = candidates(d, seed)
        except SceneFormatError as exc:  # a scene that cannot be read is named, never a traceback
            raise UsageError(f"--scenes {scenes}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise UsageError(f"--scenes {scenes}: {d.name}/scene.json: malformed scene "
                             f"({type(exc).__name__}: {str(exc)[:80]})") from None
        for row in rows:
            per_level[row["difficulty"]].append(row)
    if not any(per_level.values()):
        raise UsageError(f"--scenes {scenes}: no Easy, Medium or Hard target in any top view")
    want = {lvl: n // 3 + (1 if k < n % 3 else 0) for k, lvl in enumerate(LEVELS)}
    chosen, models = [], set()
    for lvl in LEVELS:
        pool = per_level[lvl]
        rng.shuffle(pool)
        used_scenes = set()
        for row in pool:
            if sum(r["difficulty"] == lvl for r in chosen) >= want[lvl]:
                break
            if row["scene"] in used_scenes or len(models | set(row["models"])) > MAX_MODELS:
                continue
            used_scenes.add(row["scene"])
            models |= set(row["models"])
            chosen.append(row)
    for k, row in enumerate(chosen):
        row["id"] = f"{k:03d}_{row['difficulty'].lower()}_{row['scene']}_t{row['target']}"
        row.pop("models")
    counts = {lvl: sum(r["difficulty"] == lvl for r in chosen) for lvl in LEVELS}
    suite = {"format": SUITE_FORMAT, "seed": seed, "scenes": str(scenes.resolve()), "requested": n,
             "counts": counts, "distinct_models": len(models), "scenarios": chosen}
    if physics and chosen:
        from unograsp.robot.observe import MIN_EDGE_RATIO

        suite["agreement"] = agreement(scenes, chosen, MIN_EDGE_RATIO if min_overlap is None else min_overlap)
    return suite


def agreement(scenes: Path, chosen: list[dict], min_overlap: float) -> dict:
    """Image truth against physics truth on the suite's scenes (their first state); fills each row's ``removals``.

    Per suite: image edges (A hides at least ``min_overlap`` of B) that physics does not confirm (A neither
    rests on B nor moves when B is lifted alone), and supports (A rests on B) that the image misses; per
    scenario: the removals the target needs under each truth and the levels they give.
    """
    from unograsp.robot.observe import current_graph, physics_truth, removal_level, truth
    from unograsp.robot.sim import SimRobot
    from unograsp.scene import load_scene

    tot = {"scenes": 0, "image_edges": 0, "image_edges_unconfirmed": 0, "supports": 0, "supports_missed": 0,
           "physics_edges": 0}
    per_scene: dict[str, tuple] = {}
    for row in chosen:
        name = row["scene"]
        if name not in per_scene:
            d = scenes / name
            graph, cut = current_graph(_top_view(load_scene(d)), min_overlap)
            phys = SimRobot(d, executor="lift").physics_obstructions()
            image_edges = set(graph.edges)  # (B, A): B is obstructed by A, as the graph keys them
            phys_edges = {(b, a) for b, why in phys.items() for a in why}
            supports = {(b, a) for b, why in phys.items() for a, w in why.items() if "rests" in w}
            tot["scenes"] += 1
            tot["image_edges"] += len(image_edges)
            tot["image_edges_unconfirmed"] += len(image_edges - phys_edges)
            tot["supports"] += len(supports)
            tot["supports_missed"] += len(supports - image_edges)
            tot["physics_edges"] += len(phys_edges)
            per_scene[name] = (graph, cut, phys)
        graph, cut, phys = per_scene[name]
        t_img = truth(graph, row["target"], cut)
        t_phys = physics_truth(phys, row["target"])
        row["removals"] = {"image": len(t_img.ancestors), "physics": len(t_phys.ancestors)}
        row["levels"] = {k: removal_level(v) for k, v in row["removals"].items()}
    tot["min_overlap"] = min_overlap
    tot["levels"] = {k: {lvl: sum(r["levels"][k] == lvl for r in chosen) for lvl in ALL_LEVELS}
                     for k in ("image", "physics")}
    tot["levels_differ"] = sum(r["levels"]["image"] != r["levels"]["physics"] for r in chosen)
    tot["removals_over_k_max"] = sum(r["removals"]["image"] > r["k_max"] for r in chosen)
    return tot


MAX_POSITION_M = 5.0  # no object of a bin lies farther than this from the world origin
RECOMPUTED = ("difficulty", "k_min", "k_max", "num_objects")  # what a scene says of its target


def load_suite(path: Path, need_scenes: bool = True) -> dict:
    """A suite file, checked on its own: its shape, safe unique ids, scene folders inside its scenes root.

    With ``need_scenes`` False (a robot adapter's real bin) the scene folders are not looked for.

    Raises:
        UsageError: missing or malformed suite, an id that cannot be a file
            name or comes twice, or a scene folder that is missing or lies
            outside the suite's scenes folder.
    """
    from unograsp.errors import check_file
    from unograsp.runs import inside, safe_name

    check_file(path, "--suite")
    try:
        suite = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, RecursionError):  # not JSON, not UTF-8, nested beyond reason
        suite = None
    if (not isinstance(suite, dict) or not isinstance(suite.get("scenes"), str)
            or not isinstance(suite.get("scenarios"), list)
            or not all(isinstance(s, dict) for s in suite["scenarios"])):
        raise UsageError(f"--suite {path}: not a robot suite (make one with `unograsp robot scenarios`)")
    root = Path(suite["scenes"])
    if need_scenes and not root.is_dir():
        raise UsageError(f"--suite {path}: its scenes folder {root} is missing")
    seen: set[str] = set()
    for n, s in enumerate(suite["scenarios"]):
        where = f"--suite {path}: scenario {n}"
        sid = safe_name(s.get("id"), f"{where}: id")
        if sid in seen:
            raise UsageError(f"{where}: id {sid!r} comes twice")
        seen.add(sid)
        where = f"--suite {path}: scenario {sid}"
        d = inside(root, safe_name(s.get("scene"), f"{where}: scene"), f"{where}: scene")
        if need_scenes and not (d / "scene.json").is_file():
            raise UsageError(f"{where}: scene folder {d} is missing")
        target = s.get("target")
        if isinstance(target, bool) or not isinstance(target, int):
            raise UsageError(f"{where}: target {target!r} is not an object id")
        if not isinstance(s.get("prompt"), str) or not s["prompt"].strip():
            raise UsageError(f"{where}: prompt is missing or not text")
        if not isinstance(s.setdefault("camera", "top"), str):
            raise UsageError(f"{where}: camera {s['camera']!r} is not a camera name")
    return suite


def validate_against_scenes(suite: dict, path: Path) -> None:
    """Check every scenario against its scene before any work; fill in what the scene decides.

    The scene must be robot-ready, hold objects at finite, plausible poses,
    the target and the camera; the target must be an Easy, Medium or Hard
    target of that view. Its difficulty, k_min, k_max and object count are
    recomputed from the scene: a suite value that differs is refused, a
    missing one is filled in.

    Raises:
        UsageError: naming the scenario and what is wrong.
    """
    import math

    root = Path(suite["scenes"])
    metas: dict[str, dict] = {}
    rows: dict[str, list[dict]] = {}
    for s in suite["scenarios"]:
        where = f"--suite {path}: scenario {s['id']}"
        d = root / s["scene"]
        if s["scene"] not in metas:
            from unograsp.scene import SceneFormatError, read_scene_info

            try:  # the one scene.json reader: its objects, views and config, file paths kept inside
                scene_info = read_scene_info(d)
                robot_ready = bool((scene_info.config or {}).get("robot_ready"))
                cameras = [(v.get("meta") or {}).get("camera") for v in scene_info.views]
            except SceneFormatError as exc:
                raise UsageError(f"{where}: {exc}") from None
            except AttributeError:  # a config or view meta that is no object
                raise UsageError(f"{where}: {d / 'scene.json'} is unreadable (a config or view meta is no object)") from None
            poses = [(o.id, list(o.position), list(o.quaternion)) for o in scene_info.objects]
            if not robot_ready:
                raise UsageError(f"{where}: scene {s['scene']} was not made with `generate --robot-ready`")
            if not poses:
                raise UsageError(f"{where}: scene {s['scene']} holds no objects")
            for oid, pos, quat in poses:
                if (len(pos) != 3 or len(quat) != 4 or not all(math.isfinite(x) for x in pos + quat)
                        or max(abs(x) for x in pos) > MAX_POSITION_M or not 0.5 < sum(q * q for q in quat) < 2):
                    raise UsageError(f"{where}: object {oid} of scene {s['scene']} has an impossible pose "
                                     f"(position {pos}, quaternion {quat})")
            metas[s["scene"]] = {"ids": {oid for oid, _, _ in poses}, "cameras": cameras}
        info = metas[s["scene"]]
        if s["camera"] not in info["cameras"]:
            raise UsageError(f"{where}: camera {s['camera']!r} is not a view of scene {s['scene']} "
                             f"(it has {', '.join(map(str, info['cameras']))})")
        if s["target"] not in info["ids"]:
            raise UsageError(f"{where}: target {s['target']} is not an object of scene {s['scene']}")
        if s["scene"] not in rows:
            from unograsp.scene import SceneFormatError

            seed = suite.get("seed") if isinstance(suite.get("seed"), int) else 0
            try:
                rows[s["scene"]] = candidates(d, seed)
            except SceneFormatError as exc:
                raise UsageError(f"{where}: {exc}") from None
        row = next((r for r in rows[s["scene"]] if r["target"] == s["target"] and r["camera"] == s["camera"]), None)
        if row is None:
            raise UsageError(f"{where}: object {s['target']} is not an Easy, Medium or Hard target of the "
                             f"{s['camera']} view of scene {s['scene']} (free, hidden or filtered out)")
        for key in RECOMPUTED:
            if key in s and s[key] != row[key]:
                raise UsageError(f"{where}: {key} {s[key]!r} differs from the scene's {row[key]!r}")
            s[key] = row[key]


def write_replay_suite(suite: dict, record_dir: Path) -> Path:
    """``record_dir/suite.json``: the suite's scenarios with each one's recorded episode folder as its scene.

    ``robot run --robot replay --suite`` that file plays the recording back.
    """
    scenarios = [{**s, "scene": s["id"]} for s in suite["scenarios"] if (record_dir / s["id"] / "scene.json").is_file()]
    out = {**{k: v for k, v in suite.items() if k != "scenarios"}, "scenes": str(record_dir.resolve()),
           "recorded_from": suite.get("scenes"), "scenarios": scenarios}
    path = record_dir / "suite.json"
    from unograsp.runs import write_json_atomic

    write_json_atomic(path, out)
    return path
