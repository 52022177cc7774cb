"""What `generate` writes stays what it was (the sim/ move of issue 10), on any x86-64 processor.

Golden values: ``tests/golden/generate_seed7.json`` holds what ``_CMD`` wrote
(4 scenes, seed 7, primitives, 160x120, 3-8 objects, MuJoCo 4.0.1, Mesa
llvmpipe). Regenerate it on purpose, saying why in the commit, with

    .venv/bin/python tests/sim/test_generate_golden_output.py --regenerate

What is exact and why:
- RGB, depth, instance and per-object npz files are compared by SHA-256. They
  were byte-equal on an Intel Xeon and an AMD EPYC: rendering quantises to
  pixels and to the depth PNG's 0.1 mm steps, so float noise below that never
  shows.
- ``scene.json`` is compared field by field. Ids, assets, shapes, colours,
  sizes, masses, the config, label points, contacts and supports are exact
  (sampled from the seeded RNG and rounded, or integers). Camera poses and
  intrinsics come from trigonometry that numpy may run with other SIMD kernels
  on another processor: they get 1e-12 (relative), i.e. the last bits.
- What physics decides is chaotic in the last bits, and MuJoCo's arithmetic
  differs between processors (the same sphere's quaternion and final speed
  differed between the Xeon and the EPYC): positions to 0.05 mm, final speeds to
  1e-3, orientations to 1e-4 (quaternions after sign normalisation). Only the
  orientation that can be seen is compared: none for a sphere, the axis of a
  cylinder or capsule (its spin about that axis is invisible and rolls freely),
  the whole rotation otherwise.

Repeatability on one machine is exact: the same command twice gives the same
bytes, every file included (``test_generate_twice_gives_identical_bytes``).
Rendering happens in a child process (tests/conftest.py explains why).
"""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

_CMD = ["generate", "--scenes", "4", "--seed", "7", "--assets", "primitives", "--size", "160x120",
        "--objects", "3-8", "--quiet"]
_MUJOCO = "4.0.1"  # the version the golden values were made with; physics differs across MuJoCo versions
_GOLDEN = Path(__file__).parent / "golden" / "generate_seed7.json"

_POSITION_M = 5e-5     # 0.05 mm
_SPEED = 1e-3          # m/s and rad/s
_ORIENTATION = 1e-4    # quaternion components (or axis components) after sign normalisation
_TRIG_REL = 1e-12      # camera poses and intrinsics: the last bits of numpy's trigonometry


def _mujoco_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("mujoco")
    except Exception:  # noqa: BLE001 - not installed
        return None


def _generate(out: Path, cache: Path) -> None:
    import os

    env = {**os.environ, "UNOGRASP_CACHE": str(cache)}
    proc = subprocess.run([sys.executable, "-m", "unograsp.cli", *_CMD, "--out", str(out)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr


def _scene_files(out: Path) -> list[Path]:
    """Every file of every scene folder except DONE (empty); the run's config/summary hold timings and paths."""
    return [p for p in sorted(out.rglob("*")) if p.is_file() and p.parent != out and p.name != "DONE"]


def _snapshot(out: Path) -> dict:
    """The golden record of a generate run: hashes of the rendered files, scene.json contents."""
    files, scenes = {}, {}
    for p in _scene_files(out):
        key = str(p.relative_to(out))
        if p.name == "scene.json":
            scenes[key] = json.loads(p.read_text())
        else:
            files[key] = hashlib.sha256(p.read_bytes()).hexdigest()[:16]
    return {"command": ["unograsp", *_CMD], "mujoco": _mujoco_version(), "files": files, "scenes": scenes}


# ------------------------------------------------------------------ field-by-field comparison of scene.json

def _rotate(q: list[float], v: tuple[float, float, float]) -> list[float]:
    """v rotated by the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 (q_vec x v); v' = v + w t + q_vec x t
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return [vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx)]


def _orientation_diff(shape: str, want: list[float], got: list[float]) -> float:
    """The largest difference in the orientation that can be seen (see the module docstring)."""
    if shape == "sphere":
        return 0.0
    if shape in ("cylinder", "capsule"):  # the symmetry axis is local z; its sign is seen (the ends differ not)
        a, b = _rotate(want, (0, 0, 1)), _rotate(got, (0, 0, 1))
        return min(max(abs(p - q) for p, q in zip(a, b)), max(abs(p + q) for p, q in zip(a, b)))
    return min(max(abs(p - q) for p, q in zip(want, got)), max(abs(p + q) for p, q in zip(want, got)))


def _close(want, got, where: str, rel: float, diffs: list[str]) -> None:
    """Exact comparison of JSON values, floats within ``rel`` (relative)."""
    if isinstance(want, dict) and isinstance(got, dict):
        for k in sorted(want.keys() | got.keys()):
            if k not in want or k not in got:
                diffs.append(f"{where}.{k}: only in {'golden' if k in want else 'output'}")
            else:
                _close(want[k], got[k], f"{where}.{k}", rel, diffs)
    elif isinstance(want, list) and isinstance(got, list) and len(want) == len(got):
        for i, (a, b) in enumerate(zip(want, got)):
            _close(a, b, f"{where}[{i}]", rel, diffs)
    elif isinstance(want, float) and isinstance(got, (int, float)) and not isinstance(got, bool):
        if not math.isclose(want, got, rel_tol=rel, abs_tol=0.0):
            diffs.append(f"{where}: {got!r} != {want!r}")
    elif want != got or type(want) is not type(got):
        diffs.append(f"{where}: {got!r} != {want!r}")


def _within(want: list[float], got: list[float], tol: float) -> bool:
    return len(want) == len(got) and all(abs(a - b) <= tol for a, b in zip(want, got))


def scene_diffs(want: dict, got: dict, where: str = "") -> list[str]:
    """What differs between two scene.json contents beyond the tolerances of the module docstring."""
    want, got = json.loads(json.dumps(want)), json.loads(json.dumps(got))  # copies we may pop from
    diffs: list[str] = []
    wobj, gobj = want.pop("objects", []), got.pop("objects", [])
    if [o.get("id") for o in wobj] != [o.get("id") for o in gobj]:
        diffs.append(f"{where}objects: ids {[o.get('id') for o in gobj]} != {[o.get('id') for o in wobj]}")
    else:
        for w, g in zip(wobj, gobj):
            at = f"{where}objects[id={w['id']}]"
            wpos, gpos, wq, gq = w.pop("position"), g.pop("position", None), w.pop("quaternion"), g.pop("quaternion", None)
            if gpos is None or not _within(wpos, gpos, _POSITION_M):
                diffs.append(f"{at}.position: {gpos} != {wpos} (tolerance {_POSITION_M} m)")
            if gq is None or len(gq) != 4 or _orientation_diff(w.get("shape", ""), wq, gq) > _ORIENTATION:
                diffs.append(f"{at}.quaternion: {gq} != {wq} (tolerance {_ORIENTATION} on what can be seen)")
            _close(w, g, at, 0.0, diffs)
    wspeed = want.get("meta", {}).pop("final_speed", {})
    gspeed = got.get("meta", {}).pop("final_speed", {})
    if sorted(wspeed) != sorted(gspeed) or not _within([wspeed[k] for k in sorted(wspeed)],
                                                      [gspeed[k] for k in sorted(wspeed)], _SPEED):
        diffs.append(f"{where}meta.final_speed: {gspeed} != {wspeed} (tolerance {_SPEED})")
    wviews, gviews = want.pop("views", []), got.pop("views", [])
    if len(wviews) != len(gviews):
        diffs.append(f"{where}views: {len(gviews)} != {len(wviews)}")
    for i, (w, g) in enumerate(zip(wviews, gviews)):
        for k in ("camera_pose", "intrinsics"):
            _close(w.pop(k, None), g.pop(k, None), f"{where}views[{i}].{k}", _TRIG_REL, diffs)
        _close(w, g, f"{where}views[{i}]", 0.0, diffs)
    _close(want, got, where.rstrip(".") or "scene", 0.0, diffs)
    return diffs


# One hand-made case per rule of scene_diffs (the generated run checks the whole of it).
_BASE = {"objects": [{"id": 1, "shape": "box", "mass": 0.2, "position": [0.01, 0.02, 0.03],
                      "quaternion": [1.0, 0.0, 0.0, 0.0]},
                     {"id": 2, "shape": "sphere", "mass": 0.1, "position": [0.0, 0.0, 0.02],
                      "quaternion": [1.0, 0.0, 0.0, 0.0]},
                     {"id": 3, "shape": "cylinder", "mass": 0.1, "position": [0.0, 0.1, 0.02],
                      "quaternion": [1.0, 0.0, 0.0, 0.0]}],
         "meta": {"final_speed": {"angular": 0.1, "linear": 0.01}, "sim_time_s": 0.36},
         "views": [{"camera_pose": [[1.0, 0.0], [0.0, 1.0]], "intrinsics": {"fx": 144.6}, "objects": {}}]}


def _edit(path: str, value):
    scene = json.loads(json.dumps(_BASE))
    *head, last = path.split("/")
    node = scene
    for k in head:
        node = node[int(k)] if k.isdigit() else node[k]
    node[int(last) if last.isdigit() else last] = value
    return scene


@pytest.mark.parametrize("edited, differs", [
    (_edit("objects/0/position", [0.01 + 4e-5, 0.02, 0.03]), False),   # 0.04 mm: physics noise
    (_edit("objects/0/position", [0.01 + 2e-4, 0.02, 0.03]), True),    # 0.2 mm: a real move
    (_edit("objects/0/quaternion", [-1.0, 0.0, 0.0, 5e-5]), False),    # the same rotation, other sign
    (_edit("objects/0/quaternion", [0.9995, 0.0, 0.0, 0.0316]), True),  # a box turned by 3.6 degrees
    (_edit("objects/1/quaternion", [0.0, 1.0, 0.0, 0.0]), False),      # a sphere's rotation cannot be seen
    (_edit("objects/2/quaternion", [0.7071068, 0.0, 0.0, 0.7071068]), False),  # a cylinder spun about its axis
    (_edit("objects/2/quaternion", [0.7071068, 0.7071068, 0.0, 0.0]), True),   # a cylinder tipped over
    (_edit("objects/0/mass", 0.200001), True),                          # masses are exact
    (_edit("objects/0/id", 7), True),                                   # ids are exact
    (_edit("meta/final_speed", {"angular": 0.1009, "linear": 0.01}), False),  # speeds to 1e-3
    (_edit("meta/final_speed", {"angular": 0.12, "linear": 0.01}), True),
    (_edit("meta/sim_time_s", 0.4), True),                              # settling time is exact
    (_edit("views/0/intrinsics", {"fx": 144.6 * (1 + 1e-14)}), False),  # last bits of trigonometry
    (_edit("views/0/intrinsics", {"fx": 144.7}), True),
])
def test_scene_diffs_rules(edited, differs):
    assert bool(scene_diffs(_BASE, edited)) is differs, scene_diffs(_BASE, edited)


# ------------------------------------------------------------------ the generated runs

def _needs_sim():
    from support import gl_problem

    problem = gl_problem()
    if problem is not None:
        pytest.skip(f"needs MuJoCo and a headless GL ({problem})")


@pytest.mark.sim
@pytest.mark.skipif(_mujoco_version() != _MUJOCO, reason=f"golden values were made with MuJoCo {_MUJOCO}")
def test_generate_output_unchanged_by_the_sim_move(tmp_path):
    _needs_sim()
    out = tmp_path / "scenes"
    _generate(out, tmp_path / "cache")
    golden, got = json.loads(_GOLDEN.read_text()), _snapshot(out)
    # Compared file by file so that a failure names what changed.
    changed = sorted(k for k in golden["files"].keys() | got["files"].keys()
                     if golden["files"].get(k) != got["files"].get(k))
    assert not changed, f"files whose bytes changed: {changed}"
    assert sorted(got["scenes"]) == sorted(golden["scenes"])
    diffs = [d for k in sorted(golden["scenes"]) for d in scene_diffs(golden["scenes"][k], got["scenes"][k], f"{k}: ")]
    assert not diffs, "\n".join(diffs)


@pytest.mark.sim
def test_generate_twice_gives_identical_bytes(tmp_path):
    """Repeatability on one machine is exact: every scene file, scene.json included, byte for byte."""
    _needs_sim()
    a, b = tmp_path / "a", tmp_path / "b"
    _generate(a, tmp_path / "cache")
    _generate(b, tmp_path / "cache")
    files_a, files_b = _scene_files(a), _scene_files(b)
    assert [p.relative_to(a) for p in files_a] == [p.relative_to(b) for p in files_b]
    differ = [str(p.relative_to(a)) for p, q in zip(files_a, files_b) if p.read_bytes() != q.read_bytes()]
    assert not differ, f"files that differ between two identical runs: {differ}"


if __name__ == "__main__":
    import argparse
    import tempfile

    parser = argparse.ArgumentParser(description="Regenerate tests/golden/generate_seed7.json from this checkout.")
    parser.add_argument("--regenerate", action="store_true", help="run generate and rewrite the golden file")
    if not parser.parse_args().regenerate:
        parser.error("say --regenerate to rewrite the golden file")
    with tempfile.TemporaryDirectory() as tmp:
        _generate(Path(tmp) / "scenes", Path(tmp) / "cache")
        snap = _snapshot(Path(tmp) / "scenes")
    _GOLDEN.parent.mkdir(exist_ok=True)
    _GOLDEN.write_text(json.dumps(snap, indent=1, sort_keys=True) + "\n")
    print(f"wrote {_GOLDEN} ({len(snap['files'])} file hashes, {len(snap['scenes'])} scene.json)")
