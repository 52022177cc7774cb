"""Pick a robot suite from generated scenes: (scene, target, prompt) by the target's difficulty at the start.

The default is a suite like the paper's: 30 scenarios, 10 each Easy, Medium
and Hard, from the top camera. Targets and their difficulty come from the
builder itself (:func:`unograsp.bench.build.process_view`, the benchmark's
filters included), and the prompt uses the builder's name of the target:
"grasp the red box". Each scene gives at most one scenario per level, so a
suite spreads over scenes.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

from unograsp.errors import UsageError

SUITE_FORMAT = "unograsp-robot-suite/1"
LEVELS = ("Easy", "Medium", "Hard")
MAX_MODELS = 25  # the paper's 25 objects: at most this many distinct object models in a suite


def _top_view(scene):
    for v in scene.views:
        if v.meta.get("camera") == "top":
            return v
    return scene.views[0]


def candidates(scene_dir: Path, seed: int) -> list[dict]:
    """Every Easy/Medium/Hard target of one scene's top view, as scenario rows."""
    from unograsp.bench.build import BuildConfig, process_view
    from unograsp.scene import load_scene

    scene = load_scene(scene_dir)
    view = _top_view(scene)
    res = process_view(view, BuildConfig(scenes="", out="", seed=seed))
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


def make_suite(scenes: Path, n: int = 30, seed: int = 0) -> dict:
    """The suite: about n/3 scenarios per level (fewer when the scenes hold fewer), drawn with the seed.

    Raises:
        UsageError: no scene folders, or no Easy/Medium/Hard target in any of them.
    """
    from unograsp.scene import iter_scene_dirs

    if not scenes.is_dir():
        raise UsageError(f"--scenes {scenes}: not a folder")
    dirs = iter_scene_dirs(scenes)
    if not dirs:
        raise UsageError(f"--scenes {scenes}: no complete scene folders (scene.json + DONE)")
    rng = random.Random(f"robot-suite|{seed}")
    per_level = {lvl: [] for lvl in LEVELS}
    for d in dirs:
        for row in candidates(d, seed):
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
    return {"format": SUITE_FORMAT, "seed": seed, "scenes": str(scenes.resolve()), "requested": n,
            "counts": counts, "distinct_models": len(models), "scenarios": chosen}


def load_suite(path: Path, need_scenes: bool = True) -> dict:
    """A suite file, checked: its scene folders must exist (unless ``need_scenes`` is False: a real robot's bin).

    Raises:
        UsageError: missing or malformed suite, or a missing scene folder.
    """
    if not path.is_file():
        raise UsageError(f"--suite {path}: no such file")
    try:
        suite = json.loads(path.read_text())
        scenarios = suite["scenarios"]
        root = Path(suite["scenes"])
    except (ValueError, KeyError, TypeError):
        raise UsageError(f"--suite {path}: not a robot suite (make one with `unograsp robot scenarios`)") from None
    for s in scenarios if need_scenes else ():
        d = root / s["scene"]
        if not (d / "scene.json").is_file():
            raise UsageError(f"--suite {path}: scene folder {d} of scenario {s['id']} is missing")
    return suite


def write_replay_suite(suite: dict, record_dir: Path) -> Path:
    """``record_dir/suite.json``: the suite's scenarios with each one's recorded episode folder as its scene.

    ``robot run --robot replay --suite`` that file plays the recording back.
    """
    scenarios = [{**s, "scene": s["id"]} for s in suite["scenarios"] if (record_dir / s["id"] / "scene.json").is_file()]
    out = {**{k: v for k, v in suite.items() if k != "scenarios"}, "scenes": str(record_dir.resolve()),
           "recorded_from": suite.get("scenes"), "scenarios": scenarios}
    path = record_dir / "suite.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    return path
