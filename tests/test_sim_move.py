"""The MuJoCo world moved from sources/synthetic/ to sim/ without changing a byte that `generate` writes.

The hashes below were recorded with the code as it was before the move
(4 scenes, seed 7, primitives, 160x120, 3-8 objects, MuJoCo 4.0.1 and this
machine's Mesa). A change that is MEANT to change scene bytes (for example
one label-point rule for scene.json's ``label_point``, see issue 10) updates
this table on purpose: regenerate with the command in ``_CMD`` and paste the
new hashes, saying why in the commit. Rendering happens in a child process
(tests/conftest.py explains why).
"""

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from support import gl_problem

_CMD = ["generate", "--scenes", "4", "--seed", "7", "--assets", "primitives", "--size", "160x120",
        "--objects", "3-8", "--quiet"]
_MUJOCO = "4.0.1"  # the version the hashes were made with; physics bytes differ across MuJoCo versions

# Every file of every scene folder except DONE (empty) and the run's config/summary (timings, paths).
GOLDEN = {
    "scene_000000/scene.json": "70e7d367c6fae1a5",
    "scene_000000/view_0_depth.png": "025ef677cbc6244e",
    "scene_000000/view_0_instances.png": "d1560d4ecddc4f61",
    "scene_000000/view_0_objects.npz": "aa5d5e4a29127f8c",
    "scene_000000/view_0_rgb.png": "34a7be2446f44e48",
    "scene_000000/view_1_depth.png": "b1269c093403feb0",
    "scene_000000/view_1_instances.png": "5b7fc3b04d8cb916",
    "scene_000000/view_1_objects.npz": "8fe8f917e7229b3f",
    "scene_000000/view_1_rgb.png": "1df24f75f9547763",
    "scene_000001/scene.json": "5242f38f5c42b8c3",
    "scene_000001/view_0_depth.png": "9989c2a3f4a9f642",
    "scene_000001/view_0_instances.png": "2a0f3fbb069f9a9a",
    "scene_000001/view_0_objects.npz": "ed2e97aaf6b89eaa",
    "scene_000001/view_0_rgb.png": "2376489446219155",
    "scene_000001/view_1_depth.png": "556ab04e43adc83f",
    "scene_000001/view_1_instances.png": "490e6d86068202f7",
    "scene_000001/view_1_objects.npz": "5baac84e292b9315",
    "scene_000001/view_1_rgb.png": "a3e0a775eaa10ec9",
    "scene_000002/scene.json": "b644d7fa816a2af9",
    "scene_000002/view_0_depth.png": "72d629972a587aaa",
    "scene_000002/view_0_instances.png": "2fe85d57b52721f3",
    "scene_000002/view_0_objects.npz": "b62c212ea601a537",
    "scene_000002/view_0_rgb.png": "a2917a2b0ba4c0ec",
    "scene_000002/view_1_depth.png": "8eb49cd161e0a38d",
    "scene_000002/view_1_instances.png": "9e98c6f00d562256",
    "scene_000002/view_1_objects.npz": "cb0d1661b2651abf",
    "scene_000002/view_1_rgb.png": "72b8a480e3365976",
    "scene_000003/scene.json": "8f920eefb3c49da2",
    "scene_000003/view_0_depth.png": "d64f6df5178b6900",
    "scene_000003/view_0_instances.png": "f9a26dbbf43211d1",
    "scene_000003/view_0_objects.npz": "f40020d11c627d1a",
    "scene_000003/view_0_rgb.png": "e408a0af00278f49",
    "scene_000003/view_1_depth.png": "7a0d8151cb9c6167",
    "scene_000003/view_1_instances.png": "6377b2a80d3f457e",
    "scene_000003/view_1_objects.npz": "79706bc679374974",
    "scene_000003/view_1_rgb.png": "cd0012705e3ffffb",
}


def _mujoco_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("mujoco")
    except Exception:  # noqa: BLE001 - not installed
        return None


@pytest.mark.skipif(gl_problem() is not None, reason=f"needs MuJoCo and a headless GL ({gl_problem()})")
@pytest.mark.skipif(_mujoco_version() != _MUJOCO, reason=f"golden hashes were made with MuJoCo {_MUJOCO}")
def test_generate_bytes_unchanged_by_the_sim_move(tmp_path, monkeypatch):
    monkeypatch.setenv("UNOGRASP_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "scenes"
    proc = subprocess.run([sys.executable, "-m", "unograsp.cli", *_CMD, "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()[:16]
           for p in sorted(out.rglob("*")) if p.is_file() and p.parent != out and p.name != "DONE"}
    # Compared file by file so that a failure names what changed.
    changed = sorted(k for k in GOLDEN.keys() | got.keys() if GOLDEN.get(k) != got.get(k))
    assert not changed, f"files whose bytes changed: {changed}"
